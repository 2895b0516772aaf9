// `valet motion eval` (offline parking evaluation on generated bays) and `valet sim park|follow`
// (closed loop on the simulator with ground-truth localization).
#include <fmt/format.h>

#include <spdlog/spdlog.h>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <vector>

#include "avm_source.h"
#include "commands.h"
#include "valet/camera/rig.h"
#include "valet/common/error.h"
#include "valet/common/log.h"
#include "valet/motion/closed_loop.h"
#include "valet/motion/kinematic_vehicle.h"
#include "valet/motion/parking_routine.h"
#include "valet/motion/planner.h"
#include "valet/perception/slots.h"
#include "valet/perception/templates.h"
#include "valet/sim/camera_stream.h"
#include "valet/sim/scenario.h"
#include "valet/sim/sim_vehicle.h"
#include "valet/sim/simulation.h"
#include "valet/sim/world.h"
#include "valet/surround/views.h"

namespace valet::cli {
namespace {

namespace fs = std::filesystem;
using motion::Bay;
using motion::SE2;
using nlohmann::json;

double deg(double rad) { return rad * 180.0 / M_PI; }

void write_json(const std::string& path, const json& j) {
  if (path.empty()) {
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::ofstream f(path);
  if (!f) throw InputError(path + ": cannot write");
  f << j.dump(2) << "\n";
  if (!f) throw InputError(path + ": cannot write");
}

fs::path scenario_rig(const std::string& rig_opt, const sim::Scenario& s, const fs::path& file) {
  if (!rig_opt.empty()) return rig_opt;
  if (s.rig.empty()) throw InputError(file.string() + ": rig: missing (or pass --rig)");
  const fs::path beside = file.parent_path() / s.rig;
  return fs::exists(beside) ? beside : fs::path(s.rig);
}

motion::Method parse_method(const std::string& m) {
  if (m == "paper") return motion::Method::kPaper;
  if (m == "planner") return motion::Method::kPlanner;
  throw InputError("--method: expected paper or planner, got '" + m + "'");
}

json park_json(const motion::ParkResult& r) {
  return {{"success", r.success},
          {"method", r.method},
          {"plan_method", r.plan_method},
          {"failure", r.failure},
          {"lateral_error_m", r.lateral_error},
          {"longitudinal_error_m", r.longitudinal_error},
          {"heading_error_deg", deg(r.heading_error)},
          {"min_border_distance_m", r.margin},
          {"required_border_distance_m", r.required_margin},
          {"collision", r.collision},
          {"min_obstacle_clearance_m", r.min_clearance},
          {"time_s", r.time},
          {"gear_changes", r.gear_changes},
          {"path_length_m", r.path_length},
          {"replans", r.replans}};
}

// ---- valet motion eval ---------------------------------------------------------------------

struct EvalArgs {
  std::string rig = "data/rigs/rideon.yaml", type = "all", method = "planner", json;
  int count = 100;
  std::uint64_t seed = 1;
  double aisle_factor = 1.0;
  double routine_steer_rate = 0.0;
  std::string entry = "any";
};

// --entry: which way the planner may enter a bay (the paper reverses in).
void apply_entry(const std::string& entry, motion::PlannerConfig* c) {
  if (entry == "any") {
    c->allow_forward_in = c->allow_reverse_in = true;
  } else if (entry == "reverse") {
    c->allow_forward_in = false;
    c->allow_reverse_in = true;
  } else if (entry == "forward") {
    c->allow_forward_in = true;
    c->allow_reverse_in = false;
  } else {
    throw InputError("--entry: expected any, reverse or forward, got '" + entry + "'");
  }
}

void run_eval(const EvalArgs& a) {
  const camera::Rig rig = camera::load_rig(a.rig);
  std::vector<motion::BayType> types;
  if (a.type == "all") {
    types = {motion::BayType::kPerpendicular, motion::BayType::kParallel, motion::BayType::kAngled};
  } else {
    motion::BayType t;
    if (!motion::parse_bay_type(a.type, &t)) {
      throw InputError("--type: expected perpendicular, parallel, angled or all, got '" + a.type +
                       "'");
    }
    types = {t};
  }
  if (a.count <= 0) throw InputError("--count: must be positive");
  motion::ParkOptions opt;
  opt.method = parse_method(a.method);
  opt.routine_steer_rate = a.routine_steer_rate;
  apply_entry(a.entry, &opt.planner);
  json out = {{"rig", rig.name},         {"entry", a.entry}, {"method", a.method},
              {"seed", a.seed},          {"count", a.count}, {"aisle_factor", a.aisle_factor},
              {"results", json::array()}};
  for (motion::BayType t : types) {
    const motion::EvalSummary s =
        motion::evaluate_parking(rig.vehicle, t, a.count, a.seed, opt, a.aisle_factor);
    const double rate = 100.0 * s.successes / s.runs;
    fmt::print(
        "{:<14} {:>3}/{:<3} success {:5.1f} % (paper's rule alone {:5.1f} %)  collisions {}"
        "  heading max {:.2f} deg mean {:.2f}  border min {:.3f} m mean {:.3f}  hybrid A* {}"
        "  plan max {:.1f} ms  time {:.1f} s  gear changes {:.1f}\n",
        motion::bay_type_name(t), s.successes, s.runs, rate,
        100.0 * s.paper_rule_successes / s.runs, s.collisions, deg(s.max_heading_error),
        deg(s.mean_heading_error), s.min_margin, s.mean_margin, s.hybrid, s.max_plan_ms,
        s.mean_time, s.mean_gear_changes);
    out["results"].push_back(
        {{"type", motion::bay_type_name(t)},
         {"runs", s.runs},
         {"successes", s.successes},
         {"success_rate", rate / 100.0},
         {"paper_rule_rate", static_cast<double>(s.paper_rule_successes) / s.runs},
         {"max_plan_ms", s.max_plan_ms},
         {"mean_plan_ms", s.mean_plan_ms},
         {"collisions", s.collisions},
         {"max_heading_error_deg", deg(s.max_heading_error)},
         {"mean_heading_error_deg", deg(s.mean_heading_error)},
         {"min_border_distance_m", s.min_margin},
         {"mean_border_distance_m", s.mean_margin},
         {"hybrid_astar_plans", s.hybrid},
         {"mean_time_s", s.mean_time},
         {"mean_gear_changes", s.mean_gear_changes},
         {"failures", s.failures}});
  }
  if (!a.json.empty()) write_json(a.json, out);
}

// ---- the simulator ---------------------------------------------------------------------------

struct SimSetup {
  sim::Scenario scenario;
  camera::Rig rig;
  std::unique_ptr<sim::World> world;
  std::vector<Bay> bays;
  motion::Obstacles obstacles;
  SE2 start;
};

SimSetup load_sim(const std::string& scenario, const std::string& rig_opt) {
  SimSetup s;
  s.scenario = sim::load_scenario(scenario);
  s.rig = camera::load_rig(scenario_rig(rig_opt, s.scenario, scenario));
  s.world = std::make_unique<sim::World>(sim::build_world(s.scenario));
  for (const auto& b : s.world->gt.bays) {
    Bay bay;
    bay.id = b.id;
    bay.occupied = b.occupied;
    bay.corners = b.corners;
    if (!motion::parse_bay_type(b.type, &bay.type)) {
      throw InputError(scenario + ": bay " + std::to_string(b.id) + ": unknown type " + b.type);
    }
    s.bays.push_back(bay);
  }
  for (const auto& o : s.world->obstacles()) s.obstacles.polygons.push_back({o.begin(), o.end()});
  const Eigen::Vector3d& st = s.scenario.start;
  s.start = SE2(st.x(), st.y(), st.z());
  return s;
}

// The route as a dense polyline of poses, one lap from the start's projection onto the loop.
std::vector<SE2> route_from(const std::vector<Eigen::Vector2d>& loop, const SE2& start) {
  std::vector<SE2> out;
  if (loop.size() < 2) return out;
  size_t best = 0;
  double best_d = 1e300, best_t = 0;
  for (size_t i = 0; i < loop.size(); ++i) {
    const Eigen::Vector2d a = loop[i], b = loop[(i + 1) % loop.size()];
    const double l2 = (b - a).squaredNorm();
    const double t = l2 > 0 ? std::clamp((start.translation() - a).dot(b - a) / l2, 0.0, 1.0) : 0;
    const double d = (a + t * (b - a) - start.translation()).norm();
    if (d < best_d) {
      best_d = d;
      best = i;
      best_t = t;
    }
  }
  for (size_t k = 0; k <= loop.size(); ++k) {
    const size_t i = (best + k) % loop.size();
    const Eigen::Vector2d a = loop[i], b = loop[(i + 1) % loop.size()];
    const double len = (b - a).norm();
    const double th = std::atan2((b - a).y(), (b - a).x());
    const double t0 = k == 0 ? best_t : 0.0, t1 = k == loop.size() ? best_t : 1.0;
    for (double t = t0; t <= t1 + 1e-12 && len > 0; t += 0.02 / len) {
      const Eigen::Vector2d p = a + t * (b - a);
      out.emplace_back(p.x(), p.y(), th);
    }
  }
  return out;
}

// Where along the route the bay is "found": its centre line the routine's start offset ahead
// of the rear axle while the route runs along the row; else the route point nearest the bay.
size_t found_index(const camera::VehicleGeometry& g, const std::vector<SE2>& route,
                   const Bay& bay) {
  const double off = motion::routine_geometry(g).start_offset;
  size_t nearest = 0;
  double nd = 1e300;
  for (size_t i = 0; i < route.size(); ++i) {
    const Eigen::Vector2d rel = route[i].inverse() * bay.center();
    const Eigen::Vector2d h(std::cos(route[i].theta()), std::sin(route[i].theta()));
    const double d = (bay.center() - route[i].translation()).norm();
    if (d < nd) {
      nd = d;
      nearest = i;
    }
    const bool along_row = std::abs(h.dot(bay.axis())) < std::sin(0.1);
    if (along_row && rel.x() <= off && rel.x() > off - 0.2 && std::abs(rel.y()) < 3.0 * g.length) {
      return i;
    }
  }
  return nearest;
}

// The first empty bay the car would reach along the route.
int auto_bay(const camera::VehicleGeometry& g, const std::vector<SE2>& route,
             const std::vector<Bay>& bays) {
  int best = -1;
  size_t best_i = route.size();
  for (size_t k = 0; k < bays.size(); ++k) {
    if (bays[k].occupied) continue;
    const size_t i = found_index(g, route, bays[k]);
    const Eigen::Vector2d rel = route[i].inverse() * bays[k].center();
    if (std::abs(rel.y()) > 3.0 * g.length) continue;  // not beside the route
    if (i < best_i) {
      best_i = i;
      best = static_cast<int>(k);
    }
  }
  return best;
}

// What a closed-loop run leaves besides its JSON: with --record, a recording filmed in the
// background (the control loop hands each pose over and goes on; the camera stream draws and
// writes behind it); with --draw, the drive over the lot's map.
struct LoopOutputs {
  const SimSetup& setup;
  std::string record, draw;
  std::unique_ptr<sim::DriveRecorder> recorder;
  std::vector<sim::DrivenPose> drive;
  std::optional<Bay> found;  // a bay the cameras found: drawn in cyan
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();

  LoopOutputs(const SimSetup& s, std::string record_dir, std::string draw_png, uint64_t seed)
      : setup(s), record(std::move(record_dir)), draw(std::move(draw_png)) {
    if (record.empty()) return;
    sim::RenderOptions ro;
    ro.seed = seed;
    sim::RecorderOptions rec;
    rec.frame_rate = s.scenario.frame_rate;
    recorder = std::make_unique<sim::DriveRecorder>(*s.world, s.rig, record, ro, rec);
  }
  void observe(const sim::SimVehicle& car) {
    if (recorder) recorder->observe(car.time(), car.pose());
    if (!draw.empty()) drive.push_back({car.pose(), car.speed()});
  }
  // After the control loop: the picture, then wait for the frames and log both times.
  void finish(json* j) {
    const double control =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!draw.empty()) {
      const sim::MapFrame frame = sim::map_frame(*setup.world);
      cv::Mat img = sim::draw_map(*setup.world, frame.ppm);
      if (found) {
        std::vector<cv::Point> poly;
        for (const auto& c : found->corners) poly.push_back(frame.px(c));
        cv::polylines(img, poly, true, cv::Scalar(255, 255, 0), 2, cv::LINE_AA, 3);
      }
      sim::draw_drive(frame, setup.rig.vehicle, drive, &img);
      if (!cv::imwrite(draw, img)) throw InputError(draw + ": cannot write the picture");
      (*j)["picture"] = draw;
    }
    if (!recorder) return;
    const int frames = recorder->finish();
    const double total =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    (*j)["recording"] = {{"dir", record},
                         {"frames", frames},
                         {"control_loop_wall_s", control},
                         {"until_written_wall_s", total}};
    spdlog::info(
        "recorded {} frames to {}: control loop done after {:.2f} s, frames written after "
        "{:.2f} s",
        frames, record, control, total);
  }
};

// Finds an empty bay with the cameras alone, as the paper does: the four cameras are rendered at
// the car's pose, merged into the rig's default AVM through the look-up table, and the slot
// detector reads it. A slot becomes the bay once it was seen empty in `confirm` looks at the same
// place (in the world, through the car's pose: the simulator's here, SLAM's on the car).
struct CameraBayFinder {
  struct Candidate {
    Bay bay;
    int hits = 0;
  };
  sim::Renderer renderer;
  AvmSource avm;
  perception::TemplateDatabase db = perception::TemplateDatabase::generate();
  std::unique_ptr<perception::SlotDetector> detector;
  std::vector<Candidate> candidates;
  int looks = 0, confirm = 3;

  CameraBayFinder(const SimSetup& s, uint64_t seed)
      : renderer(*s.world, s.rig,
                 [seed] {
                   sim::RenderOptions ro;
                   ro.seed = seed;
                   return ro;
                 }()),
        avm(make_avm(s.rig, surround::lot_avm_geometry(s.rig))) {
    detector = std::make_unique<perception::SlotDetector>(
        perception::scaled_slot_options(s.rig.vehicle.length, s.rig.vehicle.width), &db);
    rig = &s.rig;
  }

  // The slots the cameras see at `pose`, as bays in the world.
  std::vector<std::pair<Bay, bool>> see(const SE2& pose) {
    std::vector<cv::Mat> images;
    renderer.render(pose, looks++, &images);
    std::map<std::string, cv::Mat> by_name;
    for (size_t c = 0; c < rig->cameras.size(); ++c) by_name[rig->cameras[c].name] = images[c];
    last_image = avm.render(by_name, looks - 1);
    last = detector->detect(last_image, avm.frame);
    if (!draw_dir.empty()) {
      const std::string f = fmt::format("{}/look_{:05d}", draw_dir, looks - 1);
      if (!cv::imwrite(f + ".png", perception::draw_slots(last_image, last)) ||
          !cv::imwrite(f + "_avm.png", last_image)) {
        throw InputError(f + ".png: cannot write image");
      }
    }
    std::vector<std::pair<Bay, bool>> out;  // bay, occupied
    for (const perception::Slot& slot : last.slots) {
      Bay b;
      for (int i = 0; i < 4; ++i) b.corners[i] = pose * slot.corners_m[i];
      if (!motion::parse_bay_type(perception::slot_type_name(slot.type), &b.type)) continue;
      out.emplace_back(b, slot.occupied);
    }
    return out;
  }

  // From inside the bay planned for: its back where the cameras see it (from the aisle they
  // may not), and its row's axis from the lines beside the car, read on the detection around
  // the known entrance and axis; the planned bay with what was seen changed. Each look starts
  // from what the one before read (a back seen short of the goal stays when the look at the
  // goal reads the axis alone); nullopt while nothing was seen.
  std::optional<Bay> look_inside(const SE2& pose, const Bay& planned) {
    see(pose);
    const Bay from = inside ? *inside : planned;
    std::array<Eigen::Vector2d, 4> in_car;
    for (int i = 0; i < 4; ++i) in_car[i] = pose.inverse() * from.corners[i];
    const auto type = perception::slot_type_from_name(motion::bay_type_name(from.type));
    const auto t = type.value_or(perception::SlotType::kPerpendicular);
    auto depth = detector->measure_back(last_image, avm.frame, last, in_car, t);
    // The back is the first line in from the entrance, over the looks too: deeper in, the car
    // hides what an earlier look saw, and what lies past the back (a wall's face, the facing
    // row) may read as a back.
    if (depth && back_seen) depth = std::min(*depth, *back_seen);
    if (depth) back_seen = depth;
    const auto axis = detector->measure_axis(avm.frame, last, in_car, t);
    spdlog::debug("look {} from inside: back {}, axis {}", looks - 1,
                  depth ? fmt::format("{:.3f} m", *depth) : "not seen",
                  axis ? fmt::format("({:.4f}, {:.4f})", axis->x(), axis->y()) : "not seen");
    if (!depth && !axis) return inside;
    Bay b = from;
    if (axis) b = motion::with_axis_seen(b, pose.rotation() * *axis);
    if (depth) b = motion::with_back_at(b, *depth);
    inside = b;
    return b;
  }
  std::optional<Bay> inside;  // the last look from inside's reading
  std::optional<double> back_seen;  // the shallowest back a look from inside read

  // One look; the bay once confirmed.
  std::optional<Bay> look(const SE2& pose) {
    for (const auto& [b, occupied] : see(pose)) {
      if (occupied) continue;
      Candidate* match = nullptr;
      for (Candidate& c : candidates) {
        const double d = (c.bay.entrance_mid() - b.entrance_mid()).norm();
        if (d < 0.25 * b.entrance_width() && c.bay.axis().dot(b.axis()) > std::cos(0.26)) {
          match = &c;
        }
      }
      if (!match) {
        candidates.push_back({b, 1});
        continue;
      }
      // A running mean of the corners: each look refines the bay.
      ++match->hits;
      for (int i = 0; i < 4; ++i) {
        match->bay.corners[i] += (b.corners[i] - match->bay.corners[i]) / match->hits;
      }
      if (match->hits >= confirm) return match->bay;
    }
    return std::nullopt;
  }

  const camera::Rig* rig = nullptr;
  std::string draw_dir;  // where each look is drawn (empty: nowhere)
  cv::Mat last_image;  // the latest look's AVM and its detection
  perception::SlotDetection last;
};

// A camera-found bay judged against the ground truth: the nearest true bay, the corner error, and
// the paper's rule and the heading target on the true bay.
json judge_against_truth(const camera::VehicleGeometry& g, const std::vector<Bay>& truth,
                         const Bay& found, const SE2& final_pose, motion::ParkResult* r) {
  const Bay* best = nullptr;
  double best_d = 1e300;
  for (const Bay& t : truth) {
    const double d = (t.center() - found.center()).norm();
    if (d < best_d) {
      best_d = d;
      best = &t;
    }
  }
  json j = {{"type", motion::bay_type_name(found.type)},
            {"corners", json::array()},
            {"source", "cameras"}};
  for (const auto& c : found.corners) j["corners"].push_back({c.x(), c.y()});
  if (!best || best_d > 0.5 * best->entrance_width()) {
    r->success = r->paper_rule = false;
    r->failure = "the cameras' bay is not a bay of the lot";
    j["id"] = -1;
    return j;
  }
  double corner_error = 0;
  for (int i = 0; i < 4; ++i) {
    // The entrance corners pair up in either order.
    corner_error =
        std::max(corner_error, std::min((best->corners[i] - found.corners[i]).norm(),
                                        (best->corners[i ^ 1] - found.corners[i]).norm()));
  }
  j["id"] = best->id;
  j["true_type"] = motion::bay_type_name(best->type);
  j["occupied"] = best->occupied;
  j["corner_error_m"] = corner_error;
  const motion::BayError e = motion::bay_error(g, final_pose, *best);
  r->lateral_error = e.lateral;
  r->longitudinal_error = e.longitudinal;
  r->heading_error = e.heading;
  r->margin = motion::bay_margin(g, final_pose, *best);
  r->required_margin = motion::required_margin(g, *best);
  const bool moved_ok = r->completed;
  r->paper_rule = moved_ok && !r->collision && !best->occupied && r->margin >= r->required_margin;
  r->success = r->paper_rule && std::abs(e.heading) <= 1.5 * M_PI / 180;
  if (best->occupied) {
    r->failure = "the cameras took an occupied bay for empty";
  } else if (moved_ok && !r->success) {
    r->failure = r->collision                     ? "collision"
                 : r->margin < r->required_margin ? "not far enough inside the true bay"
                                                  : "heading error too large on the true bay";
  } else if (r->success) {
    r->failure.clear();
  }
  return j;
}

struct ParkArgs {
  std::string scenario, bay = "auto", method = "planner", rig, json, record, draw, entry = "any";
  std::string draw_looks;  // folder: each camera look's AVM with its detections
  double time_limit = 180;
  double find_after = 0;  // m driven before the cameras start looking
  uint64_t seed = 1;
};

void run_sim_park(const ParkArgs& a) {
  SimSetup s = load_sim(a.scenario, a.rig);
  const camera::VehicleGeometry& g = s.rig.vehicle;
  // Two laps, so a bay just behind the start is found on the way round.
  std::vector<SE2> route = route_from(s.scenario.route.waypoints, s.start);
  if (route.empty()) throw InputError(a.scenario + ": route: needs at least two waypoints");
  const std::vector<SE2> lap = route;
  route.insert(route.end(), lap.begin() + 1, lap.end());
  const bool by_cameras = a.bay == "cameras";
  int k = -1;
  if (a.bay == "auto") {
    k = auto_bay(g, route, s.bays);
    if (k < 0) throw InputError(a.scenario + ": no empty bay beside the route");
  } else if (!by_cameras) {
    int id = 0;
    try {
      id = std::stoi(a.bay);
    } catch (const std::exception&) {
      throw InputError("--bay: expected a bay id, auto or cameras, got '" + a.bay + "'");
    }
    for (size_t i = 0; i < s.bays.size(); ++i) {
      if (s.bays[i].id == id) k = static_cast<int>(i);
    }
    if (k < 0) throw InputError(a.scenario + ": no bay with id " + a.bay);
    if (s.bays[k].occupied) throw InputError(a.scenario + ": bay " + a.bay + " is occupied");
  }
  // With --bay cameras the bay is not known yet: the slot detector finds it on the way.
  Bay bay = k >= 0 ? s.bays[k] : Bay{};
  std::unique_ptr<CameraBayFinder> finder;
  if (by_cameras) finder = std::make_unique<CameraBayFinder>(s, a.seed);
  if (!a.draw_looks.empty()) {
    if (!by_cameras) throw InputError("--draw-looks: only with --bay cameras");
    fs::create_directories(a.draw_looks);
    finder->draw_dir = a.draw_looks;
  }
  motion::PlannerConfig entry_check;
  apply_entry(a.entry, &entry_check);  // a bad --entry fails before the drive

  std::vector<sim::Obstacle> sim_obs = s.world->obstacles();
  sim::SimVehicle car(g, sim::limits_for(g), s.start, sim_obs);
  LoopOutputs film(s, a.record, a.draw, a.seed);
  film.observe(car);
  motion::Backend backend{&car, [&car, &film](double dt) {
                            car.step(dt);
                            film.observe(car);
                          }};

  // Drive the route (the simulator's pure-pursuit route follower, as in `valet sim render`) to
  // where the bay is found, stop, then park.
  auto stop_distance = [&](const Bay& b) {
    const size_t cut = found_index(g, route, b);
    double d = 0;
    for (size_t i = 1; i <= cut; ++i)
      d += (route[i].translation() - route[i - 1].translation()).norm();
    spdlog::debug("bay found at route point {} of {} ({:.2f} m): ({:.2f}, {:.2f}, {:.1f} deg)", cut,
                  route.size(), d, route[cut].x(), route[cut].y(), deg(route[cut].theta()));
    return d;
  };
  double cut_s = by_cameras ? std::numeric_limits<double>::infinity() : stop_distance(bay);
  const double lookahead = s.scenario.route.lookahead > 0 ? s.scenario.route.lookahead
                                                          : 1.5 * g.wheelbase + 0.5 * g.width;
  sim::RouteFollower driver(s.scenario.route.waypoints, lookahead, s.scenario.route.speed);
  double approach_time = 0, next_look = 0;
  const double dt = 0.02;
  bool found = !by_cameras;
  while (approach_time < a.time_limit && !car.state().fault) {
    if (!found && driver.progress() >= a.find_after && approach_time + 1e-9 >= next_look) {
      // The cameras look at the camera rate; the car keeps driving while nothing is confirmed.
      next_look += 1.0 / s.scenario.frame_rate;
      if (const auto b = finder->look(car.pose())) {
        bay = *b;
        found = true;
        film.found = bay;
        // Drive on to the usual starting point when it is just ahead, else park from here
        // (the planner needs no particular start).
        const double d = stop_distance(bay), now = driver.progress();
        cut_s = d >= now && d - now < 3 * g.length ? d : now;
        spdlog::info("cameras: empty {} bay confirmed after {} looks at t = {:.1f} s",
                     motion::bay_type_name(bay.type), finder->looks, approach_time);
      }
    }
    vehicle::VehicleCommand c = driver.command(car.pose(), g.wheelbase, g.max_steer, approach_time);
    // Slow down into the stop so the car halts on the spot.
    const double left = cut_s - driver.progress();
    if (left <= 0.005) break;
    if (std::isfinite(left)) c.speed = std::min(c.speed, std::sqrt(0.01 + 2.0 * 0.25 * left));
    car.send(c);
    backend.advance(dt);
    approach_time += dt;
  }
  if (!found) {
    throw InputError(a.scenario + ": the cameras confirmed no empty bay within --time-limit");
  }
  for (int i = 0; i < 500 && std::abs(car.speed()) > 1e-4 && !car.state().fault; ++i) {
    vehicle::VehicleCommand stop;
    stop.brake = 1.0;
    stop.gear = vehicle::Gear::kForward;
    stop.steering = car.steering();
    car.send(stop);
    backend.advance(dt);
    approach_time += dt;
  }
  motion::ParkOptions opt;
  opt.method = parse_method(a.method);
  opt.time_limit = a.time_limit;
  apply_entry(a.entry, &opt.planner);
  motion::ParkResult r;
  if (car.state().fault) {
    r.failure = "approach: " + car.state().fault_reason;
    r.collision = true;
  } else {
    // From inside the bay the cameras see its back, which from the aisle they may not.
    if (by_cameras) {
      opt.look_again = [&](const SE2& pose) { return finder->look_inside(pose, bay); };
    }
    r = motion::park(g, backend, bay, s.obstacles, opt);
    if (r.looked_again) {
      spdlog::info("cameras: a second look from inside the bay moved its back {:.3f} m",
                   (r.bay.back_mid() - bay.back_mid()).norm());
      bay = r.bay;
    }
  }
  const auto fin = car.state();
  if (fin.fault) {
    r.collision = true;
    r.success = false;
    if (r.failure.empty() || r.failure == "collision") r.failure = "simulator: " + fin.fault_reason;
  }
  json truth;
  if (by_cameras) truth = judge_against_truth(g, s.bays, bay, fin.pose, &r);
  json j = park_json(r);
  j["scenario"] = s.scenario.name;
  j["rig"] = s.rig.name;
  j["bay"] = {{"id", bay.id}, {"type", motion::bay_type_name(bay.type)}};
  if (by_cameras) {
    j["bay"] = truth;
    j["bay"]["second_look"] = r.looked_again;  // its depth from a look inside it
    j["camera_looks"] = finder->looks;
  }

  j["final_pose"] = {
      {"x", fin.pose.x()}, {"y", fin.pose.y()}, {"heading_deg", deg(fin.pose.theta())}};
  j["approach_time_s"] = approach_time;
  film.finish(&j);
  write_json(a.json, j);
  fmt::print(
      stderr,
      "bay {} ({}): {} - lateral {:.3f} m, heading {:.2f} deg, border {:.3f} m (need {:.3f}), "
      "{} gear changes, {:.1f} s{}\n",
      by_cameras ? truth.value("id", -1) : bay.id, motion::bay_type_name(bay.type),
      r.success ? "parked" : "FAILED", r.lateral_error, deg(r.heading_error), r.margin,
      r.required_margin, r.gear_changes, r.time, r.failure.empty() ? "" : " (" + r.failure + ")");
}

struct FollowArgs {
  std::string scenario, rig, json, record, draw;
  uint64_t seed = 1;
};

void run_sim_follow(const FollowArgs& a) {
  SimSetup s = load_sim(a.scenario, a.rig);
  const camera::VehicleGeometry& g = s.rig.vehicle;
  const std::vector<SE2> route = route_from(s.scenario.route.waypoints, s.start);
  if (route.empty()) throw InputError(a.scenario + ": route: needs at least two waypoints");
  // The loop's corners after the start, in driving order.
  std::vector<Eigen::Vector2d> lap;
  for (const auto& p : route) {
    for (const auto& w : s.scenario.route.waypoints) {
      if ((p.translation() - w).norm() < 0.011 && (lap.empty() || (lap.back() - w).norm() > 1e-6)) {
        lap.push_back(w);
      }
    }
  }
  sim::SimVehicle car(g, sim::limits_for(g), s.start, s.world->obstacles());
  LoopOutputs film(s, a.record, a.draw, a.seed);
  film.observe(car);
  motion::Backend backend{&car, [&car, &film](double dt) {
                            car.step(dt);
                            film.observe(car);
                          }};
  motion::FollowOptions opt;
  opt.obstacles = s.obstacles;
  opt.speed = std::min(s.scenario.route.speed, 0.5 * g.wheelbase / 0.8 * 1.0);
  const motion::FollowResult r = motion::follow_and_return(g, backend, lap, opt);
  const auto fin = car.state();
  json j = {{"scenario", s.scenario.name},
            {"rig", s.rig.name},
            {"success", r.finished && !fin.fault},
            {"finished", r.finished},
            {"keyframes", r.keyframes},
            {"distance_error_m", r.distance_error},
            {"heading_error_deg", deg(r.heading_error)},
            {"keyframe_distance_error_m", r.keyframe_distance_error},
            {"keyframe_heading_error_deg", deg(r.keyframe_heading_error)},
            {"docked", r.docked},
            {"corrective_reverses", r.corrections},
            {"unreachable_radius_m", r.route_radius},
            {"collision", fin.fault},
            {"time_s", r.time}};
  film.finish(&j);
  write_json(a.json, j);
  fmt::print(
      stderr,
      "follow-and-return: {} keyframes; keyframes alone: distance error {:.3f} m, heading error "
      "{:.2f} deg; {}: distance error {:.3f} m, heading error {:.2f} deg{}\n",
      r.keyframes, r.keyframe_distance_error, deg(r.keyframe_heading_error),
      r.docked ? "after docking" : "final", r.distance_error, deg(r.heading_error),
      fin.fault ? " (collision)" : "");
}

}  // namespace

void register_motion(CLI::App& app) {
  CLI::App* motion = app.add_subcommand("motion", "driving and parking: offline evaluation");
  motion->require_subcommand(1);
  auto ea = std::make_shared<EvalArgs>();
  CLI::App* eval = motion->add_subcommand(
      "eval", "park on generated bays with a minimal kinematic car; reproducible with --seed");
  eval->add_option("--rig", ea->rig, "rig YAML")->capture_default_str();
  eval->add_option("--type", ea->type, "perpendicular, parallel, angled or all")
      ->capture_default_str();
  eval->add_option("--count", ea->count, "bays per type")->capture_default_str();
  eval->add_option("--seed", ea->seed, "case generator seed")->capture_default_str();
  eval->add_option("--method", ea->method, "planner or paper (the five-step routine)")
      ->capture_default_str();
  eval->add_option("--aisle-factor", ea->aisle_factor, "widen the generated aisles")
      ->capture_default_str();
  eval->add_option(
          "--routine-steer-rate", ea->routine_steer_rate,
          "paper routine: straighten early for this steering rate, rad/s (0: the paper's rule)")
      ->capture_default_str();
  eval->add_option("--entry", ea->entry, "planner: enter bays any way, reverse or forward")
      ->capture_default_str();
  eval->add_option("--json", ea->json, "write the summary here");
  eval->callback([ea]() { run_eval(*ea); });

  // Under `valet sim` when the simulator's command is registered (register_sim runs first).
  CLI::App* sim = nullptr;
  try {
    sim = app.get_subcommand("sim");
  } catch (const CLI::OptionNotFound&) {
    return;
  }
  auto pa = std::make_shared<ParkArgs>();
  CLI::App* park =
      sim->add_subcommand("park", "drive the route to a bay and park, ground-truth pose");
  park->add_option("--scenario", pa->scenario, "scenario YAML")->required();
  park->add_option("--bay", pa->bay,
                   "bay id; auto: the first empty bay along the route (ground truth); cameras: "
                   "the first empty bay the slot detector confirms on the AVM")
      ->capture_default_str();
  park->add_option("--method", pa->method, "paper (five-step routine) or planner")
      ->capture_default_str();
  park->add_option("--rig", pa->rig, "rig YAML (default: the scenario's)");
  park->add_option("--time-limit", pa->time_limit, "s")->capture_default_str();
  park->add_option("--json", pa->json, "result JSON (default: standard output)");
  park->add_option("--record", pa->record,
                   "also film the run into this recording folder (rendered in the background)");
  park->add_option("--seed", pa->seed, "sensor-noise seed of --record")->capture_default_str();
  park->add_option("--draw", pa->draw, "draw the drive over the lot's map (PNG)");
  park->add_option("--find-after", pa->find_after,
                   "--bay cameras: metres along the route before the cameras start looking")
      ->capture_default_str();
  park->add_option("--entry", pa->entry, "planner: enter the bay any way, reverse or forward")
      ->capture_default_str();
  park->add_option("--draw-looks", pa->draw_looks,
                   "--bay cameras: folder; each look's AVM with its detections drawn, "
                   "look_NNNNN.png, and as seen, look_NNNNN_avm.png");
  park->callback([pa]() { run_sim_park(*pa); });

  auto fa = std::make_shared<FollowArgs>();
  CLI::App* follow = sim->add_subcommand(
      "follow", "record one lap as keyframes, then follow them back to the start");
  follow->add_option("--scenario", fa->scenario, "scenario YAML")->required();
  follow->add_option("--rig", fa->rig, "rig YAML (default: the scenario's)");
  follow->add_option("--json", fa->json, "result JSON (default: standard output)");
  follow->add_option("--record", fa->record,
                     "also film the run into this recording folder (rendered in the background)");
  follow->add_option("--seed", fa->seed, "sensor-noise seed of --record")->capture_default_str();
  follow->add_option("--draw", fa->draw, "draw the drive over the lot's map (PNG)");
  follow->callback([fa]() { run_sim_follow(*fa); });
}

}  // namespace valet::cli
