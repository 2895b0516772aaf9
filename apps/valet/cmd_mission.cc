// `valet sim mission`: the whole valet-parking job (explore → follow → park → wait → summon) in
// closed loop on the simulator, on camera input alone; the simulator's ground truth only judges.
// Format of the result: docs/mission.md.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <vector>

#include "commands.h"
#include "valet/camera/rig.h"
#include "valet/common/error.h"
#include "valet/mission/camera_sources.h"
#include "valet/mission/mission.h"
#include "valet/motion/closed_loop.h"
#include "valet/motion/collision.h"
#include "valet/sim/camera_stream.h"
#include "valet/sim/renderer.h"
#include "valet/sim/scenario.h"
#include "valet/sim/sim_vehicle.h"
#include "valet/sim/simulation.h"
#include "valet/sim/world.h"

namespace valet::cli {
namespace {

namespace fs = std::filesystem;
using geometry::SE2;
using nlohmann::json;

double deg(double rad) { return rad * 180.0 / M_PI; }

// The simulated car as the mission sees it: commands go through, the state comes back without
// the simulator's ground-truth pose, so nothing in the mission can steer by it.
class BlindVehicle final : public vehicle::VehicleInterface {
 public:
  explicit BlindVehicle(vehicle::VehicleInterface* car) : car_(car) {}
  void send(const vehicle::VehicleCommand& c) override { car_->send(c); }
  vehicle::VehicleState state() const override {
    vehicle::VehicleState s = car_->state();
    s.has_pose = false;
    s.pose = SE2();
    return s;
  }

 private:
  vehicle::VehicleInterface* car_;
};

struct MissionArgs {
  std::string scenario, rig, json, draw, record, explore = "arrows";
  uint64_t seed = 1;
  double time_limit = 900;    // s of simulated time
  double turn_offset = -1e9;  // m; unset: from the lot's layout
  double parked_wait = 3;
  bool no_odometry = false;
};

// The lot's arrow convention: how far past a turn arrow's centre the cross aisle's centre line
// lies (median over the turn arrows), from the scenario's layout. This is what a driver knows
// of the lot's markings, not where the car is.
double arrow_to_cross_aisle(const sim::Scenario& s) {
  std::vector<double> d;
  for (const auto& a : s.arrows) {
    if (a.direction == "straight") continue;
    const Eigen::Vector2d h(std::cos(a.heading), std::sin(a.heading));
    const Eigen::Vector2d n(-h.y(), h.x());
    double best = 1e300;
    for (const auto& w : s.route.waypoints) {
      const Eigen::Vector2d r = w - a.position;
      if (r.dot(h) > 0 && std::abs(r.dot(n)) < 0.5 * a.length + 0.5)
        best = std::min(best, r.dot(h));
    }
    if (best < 1e299) d.push_back(best);
  }
  if (d.empty()) return 0;
  std::sort(d.begin(), d.end());
  return d[d.size() / 2];
}

struct Truth {
  const motion::Bay* bay = nullptr;
  double distance = 0;
};

Truth nearest_true_bay(const std::vector<motion::Bay>& truth, const motion::Bay& found) {
  Truth t;
  t.distance = 1e300;
  for (const auto& b : truth) {
    const double d = (b.center() - found.center()).norm();
    if (d < t.distance) {
      t.distance = d;
      t.bay = &b;
    }
  }
  return t;
}

void run_mission(const MissionArgs& a) {
  const sim::Scenario scenario = sim::load_scenario(a.scenario);
  fs::path rig_path = a.rig;
  if (rig_path.empty()) {
    if (scenario.rig.empty()) throw InputError(a.scenario + ": rig: missing (or pass --rig)");
    const fs::path beside = fs::path(a.scenario).parent_path() / scenario.rig;
    rig_path = fs::exists(beside) ? beside : fs::path(scenario.rig);
  }
  const camera::Rig rig = camera::load_rig(rig_path);
  for (const auto& name : camera::required_cameras()) rig.camera(name);  // one clear error
  if (!(a.time_limit > 0)) throw InputError("--time-limit: must be positive");
  const camera::VehicleGeometry& g = rig.vehicle;
  const sim::World world = sim::build_world(scenario);
  std::vector<motion::Bay> truth;
  for (const auto& b : world.gt.bays) {
    motion::Bay bay;
    bay.id = b.id;
    bay.occupied = b.occupied;
    bay.corners = b.corners;
    if (!motion::parse_bay_type(b.type, &bay.type)) {
      throw InputError(a.scenario + ": bay " + std::to_string(b.id) + ": unknown type " + b.type);
    }
    truth.push_back(bay);
  }
  const SE2 start(scenario.start.x(), scenario.start.y(), scenario.start.z());

  const sim::VehicleLimits limits = sim::limits_for(g);
  sim::SimVehicle car(g, limits, start, world.obstacles());
  BlindVehicle blind(&car);

  mission::MissionConfig cfg;
  cfg.parked_wait = a.parked_wait;
  cfg.explore_speed = std::min(scenario.route.speed, 0.5 * g.wheelbase / 0.8);
  cfg.follow_speed = std::min(scenario.route.speed, 0.4 * g.wheelbase / 0.8);
  const motion::ArrowDriverConfig arrow_cfg;
  if (a.turn_offset > -1e8) {
    cfg.turn_offset = a.turn_offset;
  } else {
    // Start the full-lock turn one turning radius before the cross aisle, less half the
    // distance the wheels take to reach full lock.
    const double R = g.wheelbase / std::tan(arrow_cfg.steer_fraction * g.max_steer);
    const double ramp = arrow_cfg.turn_speed * g.max_steer / limits.max_steer_rate;
    cfg.turn_offset = arrow_to_cross_aisle(scenario) - R - 0.5 * ramp;
  }
  if (a.explore != "arrows" && a.explore != "driver") {
    throw InputError("--explore: expected arrows or driver, got '" + a.explore + "'");
  }
  cfg.explore_by_driver = a.explore == "driver";
  // The driver of a teach lap: the simulator's pure pursuit along the lot's route (a person
  // sees where they are; the mission's own pose still comes from SLAM alone).
  const double lookahead =
      scenario.route.lookahead > 0 ? scenario.route.lookahead : 1.5 * g.wheelbase + 0.5 * g.width;
  sim::RouteFollower teach(scenario.route.waypoints, lookahead, cfg.explore_speed);
  mission::SlamLocalizerOptions so;
  so.seed = static_cast<uint32_t>(a.seed);
  so.ground_odometry = !a.no_odometry;
  auto* loc = new mission::SlamLocalizer(rig, cfg.front_camera, so);
  auto* bays = new mission::AvmBaySource(rig);
  mission::Mission job(rig, &blind, std::unique_ptr<mission::Localizer>(loc),
                       std::make_unique<mission::CameraArrowSource>(rig, cfg.front_camera),
                       std::unique_ptr<mission::BaySource>(bays), cfg);

  // Cameras: all four on every frame for the SLAM's ground odometry (front camera only
  // without it, all four when the mission looks for a bay).
  sim::RenderOptions ro;
  ro.seed = a.seed;
  camera::Rig front_rig = rig;
  front_rig.cameras = {rig.camera(cfg.front_camera)};
  sim::Renderer front_renderer(world, front_rig, ro);
  sim::Renderer all_renderer(world, rig, ro);
  std::unique_ptr<sim::DriveRecorder> recorder;
  if (!a.record.empty()) {
    sim::RecorderOptions rec;
    rec.frame_rate = scenario.frame_rate;
    recorder = std::make_unique<sim::DriveRecorder>(world, rig, a.record, ro, rec);
  }

  const double dt = 0.02, frame_period = 1.0 / scenario.frame_rate;
  const auto wall0 = std::chrono::steady_clock::now();
  std::vector<std::pair<double, SE2>> history;  // ground truth, for judging only
  std::vector<sim::DrivenPose> drive;
  std::optional<SE2> parked_truth, done_truth;
  double parked_time = 0;
  double t = 0, next_frame = 0;
  int frame = 0;
  bool collision = false;
  double collision_time = 0;
  std::string collision_reason, collision_state;
  while (t < a.time_limit && !job.finished()) {
    const mission::State before = job.state();
    if (cfg.explore_by_driver && job.state() == mission::State::kExplore) {
      job.set_driver_command(teach.command(car.pose(), g.wheelbase, g.max_steer, t));
    }
    if (t + 1e-9 >= next_frame) {
      next_frame += frame_period;
      std::vector<cv::Mat> images;
      std::map<std::string, cv::Mat> by_name;
      if (so.ground_odometry || job.wants_all_cameras()) {
        all_renderer.render(car.pose(), frame, &images);
        for (size_t c = 0; c < rig.cameras.size(); ++c) by_name[rig.cameras[c].name] = images[c];
      } else {
        front_renderer.render(car.pose(), frame, &images);
        by_name[cfg.front_camera] = images[0];
      }
      job.tick(t, &by_name, frame);
      ++frame;
    } else {
      job.tick(t, nullptr, 0);
    }
    if (job.state() != before && job.state() == mission::State::kParked) {
      parked_truth = car.pose();
      parked_time = t;
    }
    if (job.state() == mission::State::kDone) done_truth = car.pose();
    car.step(dt);
    t += dt;
    history.emplace_back(t, car.pose());
    drive.push_back({car.pose(), car.speed()});
    if (recorder) recorder->observe(car.time(), car.pose());
    if (car.state().fault && !collision) {
      collision = true;
      collision_reason = car.state().fault_reason;
      collision_time = t;
      collision_state = mission::state_name(job.state());
    }
  }
  if (!job.finished()) {
    // Let the mission see the end of time as a failure of its own.
    spdlog::warn("mission: simulated time limit of {:.0f} s reached in state {}", a.time_limit,
                 mission::state_name(job.state()));
  }
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();

  // ---- judging against the ground truth ----
  const auto& log = job.transitions();
  auto entered = [&](mission::State s) -> std::optional<double> {
    for (const auto& tr : log) {
      if (tr.to == s && tr.from != tr.to) return tr.time;
    }
    return std::nullopt;
  };
  auto last_entered = [&](mission::State s) -> std::optional<double> {
    std::optional<double> r;
    for (const auto& tr : log) {
      if (tr.to == s && tr.from != tr.to) r = tr.time;
    }
    return r;
  };
  auto truth_at = [&](double time) {
    auto it = std::lower_bound(history.begin(), history.end(), time,
                               [](const auto& h, double v) { return h.first < v; });
    if (it == history.end()) return history.empty() ? start : history.back().second;
    return it->second;
  };
  const double t_end = t;

  json transitions = json::array();
  for (const auto& tr : log) {
    const SE2 p = truth_at(tr.time);
    transitions.push_back({{"time_s", tr.time},
                           {"from", mission::state_name(tr.from)},
                           {"to", mission::state_name(tr.to)},
                           {"reason", tr.reason},
                           {"true_pose", {p.x(), p.y(), deg(p.theta())}}});
  }

  // Explore: the loop, and how well the lap is mapped.
  const auto t_follow = entered(mission::State::kFollow);
  json explore = {
      {"success", t_follow.has_value()},           {"time_s", t_follow.value_or(t_end)},
      {"distance_m", job.explore_distance()},      {"arrow_turns", job.arrow_turns()},
      {"turn_offset_m", cfg.turn_offset},          {"loop_closed", job.localizer().loop_closed()},
      {"loop_frame", job.localizer().loop_frame()}};
  const auto& kfs = job.route();
  std::vector<Eigen::Vector2d> kf_world;
  if (!kfs.empty()) {
    double se = 0, emax = 0;
    for (const auto& k : kfs) {
      const SE2 w = start * k.pose;
      kf_world.push_back(w.translation());
      const double e = (w.translation() - truth_at(k.time).translation()).norm();
      se += e * e;
      emax = std::max(emax, e);
    }
    // The lap is mapped when keyframes lie along all of the route's loop.
    const auto& wp = scenario.route.waypoints;
    int samples = 0, covered = 0;
    for (size_t i = 0; i < wp.size(); ++i) {
      const Eigen::Vector2d p = wp[i], q = wp[(i + 1) % wp.size()];
      const int n = std::max(1, static_cast<int>((q - p).norm() / 0.25));
      for (int j = 0; j < n; ++j) {
        const Eigen::Vector2d s = p + (q - p) * (static_cast<double>(j) / n);
        double d = 1e300;
        for (const auto& k : kf_world) d = std::min(d, (k - s).norm());
        ++samples;
        covered += d <= g.length;
      }
    }
    const double coverage = samples ? static_cast<double>(covered) / samples : 0.0;
    explore["keyframes"] = kfs.size();
    explore["route_coverage"] = coverage;
    explore["lap_mapped"] = job.localizer().loop_closed() && coverage >= 0.9;
    explore["keyframe_error_rms_m"] = std::sqrt(se / kfs.size());
    explore["keyframe_error_max_m"] = emax;
    explore["scale_m_per_unit"] = job.localizer().scale();
  } else {
    explore["lap_mapped"] = false;
  }

  // Follow and the bay.
  const auto t_park = last_entered(mission::State::kPark);
  json follow = {{"success", t_park.has_value()},
                 {"time_s", t_park && t_follow ? *t_park - *t_follow : 0.0},
                 {"bays_tried", job.bays_tried().size()},
                 {"avm_looks", bays->looks()}};
  json bay = {{"found", !job.bays_tried().empty()}};
  const motion::Bay* true_bay = nullptr;
  if (!job.bays_tried().empty()) {
    motion::Bay chosen = job.bays_tried().back().bay;
    for (auto& c : chosen.corners) c = start * c;
    const Truth tb = nearest_true_bay(truth, chosen);
    const bool correct = tb.bay && tb.distance < 0.5 * tb.bay->entrance_width();
    bay["correct"] = correct;
    bay["looks"] = job.bays_tried().back().looks;
    bay["back_seen_from_inside"] = job.bays_tried().back().back_seen;
    if (job.bays_tried().back().back_seen) {
      bay["aisle_depth_m"] = job.bays_tried().back().aisle_depth;
    }
    bay["type"] = motion::bay_type_name(chosen.type);
    bay["corners"] = json::array();
    for (const auto& c : chosen.corners) bay["corners"].push_back({c.x(), c.y()});
    if (correct) {
      true_bay = tb.bay;
      double ce = 0;
      for (int i = 0; i < 4; ++i) {
        ce = std::max(ce, std::min((tb.bay->corners[i] - chosen.corners[i]).norm(),
                                   (tb.bay->corners[i ^ 1] - chosen.corners[i]).norm()));
      }
      bay["id"] = tb.bay->id;
      bay["true_type"] = motion::bay_type_name(tb.bay->type);
      bay["empty"] = !tb.bay->occupied;
      bay["corner_error_m"] = ce;
    } else {
      bay["empty"] = false;
      bay["id"] = -1;
    }
  }

  // Park, judged on the true bay by the paper's rule.
  json park = {{"completed", parked_truth.has_value()}};
  bool parked_ok = false;
  if (parked_truth && true_bay) {
    const motion::BayError e = motion::bay_error(g, *parked_truth, *true_bay);
    const double margin = motion::bay_margin(g, *parked_truth, *true_bay);
    const double need = motion::required_margin(g, *true_bay);
    const bool hit = collision && collision_time <= parked_time;
    parked_ok = !true_bay->occupied && margin >= need && !hit;
    park["paper_rule"] = parked_ok;
    park["heading_target_met"] = std::abs(e.heading) <= 1.5 * M_PI / 180;
    park["min_border_distance_m"] = margin;
    park["required_border_distance_m"] = need;
    park["lateral_error_m"] = e.lateral;
    park["longitudinal_error_m"] = e.longitudinal;
    park["heading_error_deg"] = deg(e.heading);
    if (t_park) park["time_s"] = parked_time - *t_park;
    if (auto est = job.parked_pose()) {
      motion::Bay est_bay = job.bays_tried().back().bay;
      park["estimated_border_distance_m"] = motion::bay_margin(g, *est, est_bay);
    }
  } else if (parked_truth) {
    park["paper_rule"] = false;
  }
  park["success"] = parked_ok;
  park["collision"] = collision && (!parked_truth || collision_time <= parked_time);
  json crash = nullptr;
  if (collision) {
    crash = {{"time_s", collision_time}, {"state", collision_state}, {"reason", collision_reason}};
  }

  // Summon: back at the pick-up point (the start), judged against its true pose.
  json summon = {{"success", done_truth.has_value()}};
  if (auto ts = entered(mission::State::kSummon)) {
    summon["time_s"] = (entered(mission::State::kDone).value_or(t_end)) - *ts;
  }
  if (done_truth) {
    summon["return_error_cm"] = 100 * (done_truth->translation() - start.translation()).norm();
    summon["return_heading_error_deg"] =
        deg(geometry::wrap_angle(done_truth->theta() - start.theta()));
    summon["estimated_error_cm"] = 100 * job.pose().translation().norm();
    if (auto tk = job.keyframes_done_time()) {
      // The paper's figure: where the keyframes alone brought the car.
      const SE2 k = truth_at(*tk);
      summon["keyframes_return_error_cm"] = 100 * (k.translation() - start.translation()).norm();
      summon["keyframes_return_heading_error_deg"] =
          deg(geometry::wrap_angle(k.theta() - start.theta()));
      summon["docked"] = job.state() == mission::State::kDone &&
                         (truth_at(*tk).translation() - done_truth->translation()).norm() > 1e-3;
    }
  }

  json j = {
      {"scenario", scenario.name},
      {"rig", rig.name},
      {"seed", a.seed},
      {"explore_mode", a.explore},
      {"success", job.state() == mission::State::kDone && !collision},
      {"final_state", mission::state_name(job.state())},
      {"failure", job.state() == mission::State::kFailed ? job.failure()
                  : job.finished()                       ? ""
                                   : fmt::format("time limit of {:.0f} s reached in {}",
                                                 a.time_limit, mission::state_name(job.state()))},
      {"time_s", t_end},
      {"final_true_pose",
       {{"x", car.pose().x()}, {"y", car.pose().y()}, {"heading_deg", deg(car.pose().theta())}}},
      {"wall_s", wall},
      {"camera_frames", frame},
      {"collision", crash},
      {"slam", job.localizer().status()},
      {"transitions", transitions},
      {"stages",
       {{"explore", explore},
        {"follow", follow},
        {"bay", bay},
        {"park", park},
        {"summon", summon}}}};

  if (!a.draw.empty()) {
    const sim::MapFrame mf = sim::map_frame(world);
    cv::Mat img = sim::draw_map(world, mf.ppm);
    sim::draw_drive(mf, g, drive, &img);
    for (const auto& k : kf_world)
      cv::circle(img, mf.px(k), 3 << 3, cv::Scalar(255, 0, 255), -1, cv::LINE_AA, 3);
    for (const auto& b : job.bays_tried()) {
      std::vector<cv::Point> poly;
      for (const auto& c : b.bay.corners) poly.push_back(mf.px(start * c));
      cv::polylines(img, poly, true, cv::Scalar(255, 255, 0), 2, cv::LINE_AA, 3);
    }
    for (const auto& tr : log) {
      if (tr.from == tr.to) continue;
      const cv::Point p = mf.px(truth_at(tr.time).translation());
      cv::circle(img, p, 7 << 3, cv::Scalar(0, 140, 255), 2, cv::LINE_AA, 3);
      cv::putText(img, fmt::format("{:.0f}s {}", tr.time, mission::state_name(tr.to)),
                  cv::Point(p.x / 8 + 10, p.y / 8 - 8), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                  cv::Scalar(0, 0, 0), 2, cv::LINE_AA);
      cv::putText(img, fmt::format("{:.0f}s {}", tr.time, mission::state_name(tr.to)),
                  cv::Point(p.x / 8 + 10, p.y / 8 - 8), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                  cv::Scalar(0, 140, 255), 1, cv::LINE_AA);
    }
    if (!cv::imwrite(a.draw, img)) throw InputError(a.draw + ": cannot write the picture");
    j["picture"] = a.draw;
  }
  if (recorder) j["recording"] = {{"dir", a.record}, {"frames", recorder->finish()}};

  if (a.json.empty()) {
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    std::ofstream f(a.json);
    if (!f) throw InputError(a.json + ": cannot write");
    f << j.dump(2) << "\n";
    if (!f) throw InputError(a.json + ": cannot write");
  }
  fmt::print(
      stderr, "mission {}: {} after {:.1f} s simulated ({:.0f} s wall){}\n", scenario.name,
      mission::state_name(job.state()), t_end, wall,
      j["failure"].get<std::string>().empty() ? "" : " - " + j["failure"].get<std::string>());
}

}  // namespace

void register_mission(CLI::App& app) {
  CLI::App* sim = nullptr;
  try {
    sim = app.get_subcommand("sim");
  } catch (const CLI::OptionNotFound&) {
    return;
  }
  auto a = std::make_shared<MissionArgs>();
  CLI::App* c = sim->add_subcommand(
      "mission",
      "the whole job on camera input: explore by arrows, loop, follow keyframes to an empty "
      "bay, park, wait, return to the pick-up point (docs/mission.md)");
  c->add_option("--scenario", a->scenario, "scenario YAML")->required();
  c->add_option("--rig", a->rig, "rig YAML (default: the scenario's)");
  c->add_option("--json", a->json, "result JSON (default: standard output)");
  c->add_option("--draw", a->draw, "the lot's map with the drive, keyframes, bay and states (PNG)");
  c->add_option("--record", a->record, "also film the run into this recording folder");
  c->add_option("--seed", a->seed, "sensor noise and SLAM seed")->capture_default_str();
  c->add_option("--time-limit", a->time_limit, "simulated seconds")->capture_default_str();
  c->add_option("--turn-offset", a->turn_offset,
                "m past a turn arrow's centre where the turn starts (default: from the lot's "
                "arrow spacing and the turning radius)");
  c->add_option("--explore", a->explore,
                "arrows: the car explores by the floor arrows (the paper); driver: the driver "
                "drives the mapping lap (a teach lap), the car takes over at the loop closure")
      ->capture_default_str();
  c->add_option("--parked-wait", a->parked_wait, "s parked before the driver calls")
      ->capture_default_str();
  c->add_flag("--no-odometry", a->no_odometry,
              "SLAM on the front camera alone (scale from the floor at the loop), no ground "
              "odometry from the AVM");
  c->callback([a]() { run_mission(*a); });
}

}  // namespace valet::cli
