// `valet detect slots|arrows|scale-line|templates` and `valet eval slots|arrows`: perception on
// AVM images, recordings and their ground truth (docs/perception.md).
#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <vector>

#include "avm_source.h"
#include "commands.h"
#include "eval_common.h"
#include "valet/camera/rig.h"
#include "valet/common/error.h"
#include "valet/common/log.h"
#include "valet/common/progress.h"
#include "valet/io/recording.h"
#include "valet/perception/arrows.h"
#include "valet/perception/perturb.h"
#include "valet/perception/scale_line.h"
#include "valet/perception/slot_eval.h"
#include "valet/perception/slot_tracker.h"
#include "valet/perception/slots.h"
#include "valet/sim/scenario.h"
#include "valet/sim/world.h"
#include "valet/surround/ground_odometry.h"
#include "valet/surround/views.h"
#include "valet/surround/visibility.h"

namespace valet::cli {
namespace {

namespace fs = std::filesystem;
namespace pc = valet::perception;

cv::Mat read_image(const std::string& path) {
  if (!fs::exists(path)) throw InputError(path + ": no such image");
  cv::Mat img = cv::imread(path, cv::IMREAD_COLOR);
  if (img.empty()) throw InputError(path + ": not a readable image");
  return img;
}

std::vector<int> parse_ints(const std::string& s, size_t n, const std::string& what) {
  std::vector<int> v;
  size_t pos = 0;
  try {
    while (pos <= s.size()) {
      const size_t comma = s.find(',', pos);
      const std::string part = s.substr(pos, comma == std::string::npos ? comma : comma - pos);
      v.push_back(std::stoi(part));
      if (comma == std::string::npos) break;
      pos = comma + 1;
    }
  } catch (const std::exception&) {
    v.clear();
  }
  if (v.size() != n)
    throw InputError(what + ": expected " + std::to_string(n) + " integers, got '" + s + "'");
  return v;
}

void write_json(const fs::path& path, const nlohmann::json& j) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  std::ofstream out(path);
  if (!out) throw InputError(path.string() + ": cannot write");
  out << j.dump(1) << "\n";
}

pc::TemplateDatabase load_templates(const std::string& dir) {
  if (dir.empty()) return pc::TemplateDatabase::generate();
  return pc::TemplateDatabase::load(dir);
}

// Ground-truth slot labels of one frame of a simulated recording: the world's bays projected
// into this frame's AVM, kept when both entrance points are inside the image, 0.15 m in from
// its border ("all bays"); a bay whose entrance reaches into that margin is an ignored label
// (a detection of it counts neither as right nor as false, as it is not asked for).
// With `vis` (and the world's upright boxes) each entrance point is also classified by the
// visibility rule of surround/visibility.h, and bays or points the AVM does not show are
// marked ignored in `visible` (the PS2.0 convention: only what the image shows is labelled).
struct FrameGt {
  pc::SlotLabels all, visible;
  std::vector<std::array<surround::GroundVisibility, 2>> point_vis;  // per entrance
};

FrameGt frame_gt(const io::RecordingReader& rec, int i, const pc::AvmFrame& f,
                 const surround::AvmVisibility* vis = nullptr,
                 const std::vector<surround::UprightBox>* boxes = nullptr) {
  FrameGt out;
  pc::SlotLabels& l = out.all;
  l.px_per_m = f.px_per_m;
  l.occupancy_known = true;  // the world says which bays hold a car
  const auto& world = *rec.world();
  const geometry::SE3 T_wv = rec.trajectory().at(i).pose;
  const geometry::SE3 T_vw = T_wv.inverse();
  const double margin = 0.15 * f.px_per_m;
  auto to_px = [&](const Eigen::Vector2d& w) {
    const Eigen::Vector3d v = T_vw * Eigen::Vector3d(w.x(), w.y(), 0.0);
    return f.to_pixel(v.head<2>());
  };
  auto in_img = [&](const Eigen::Vector2d& p, double m) {
    return p.x() >= m && p.y() >= m && p.x() < f.width - m && p.y() < f.height - m;
  };
  std::vector<bool> point_visible, in_margin, point_in_margin;
  for (const auto& b : world.bays) {
    const Eigen::Vector2d e0 = to_px(b.corners[0]), e1 = to_px(b.corners[1]);
    if (!in_img(e0, 0.0) || !in_img(e1, 0.0)) continue;
    const bool edge = !in_img(e0, margin) || !in_img(e1, margin);
    in_margin.push_back(edge);
    l.entrances.push_back({e0, e1});
    l.occupied.push_back(b.occupied);
    std::array<surround::GroundVisibility, 2> pv{surround::GroundVisibility::kVisible,
                                                 surround::GroundVisibility::kVisible};
    if (vis) {
      for (int k = 0; k < 2; ++k) pv[k] = vis->classify(b.corners[k], T_wv, *boxes);
    }
    out.point_vis.push_back(pv);
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector2d& p = k == 0 ? e0 : e1;
      const bool seen = pv[k] == surround::GroundVisibility::kVisible;
      int dup = -1;
      for (size_t q = 0; q < l.points.size() && dup < 0; ++q) {
        if ((l.points[q] - p).norm() < 2.0) dup = static_cast<int>(q);
      }
      // A point of ignored bays only is ignored too.
      if (dup < 0) {
        l.points.push_back(p);
        point_visible.push_back(seen && !edge);
        point_in_margin.push_back(edge);
      } else {
        if (seen && !edge) point_visible[dup] = true;
        if (!edge) point_in_margin[dup] = false;
      }
    }
  }
  l.ignored = in_margin;
  l.point_ignored = point_in_margin;
  out.visible = l;
  out.visible.ignored.clear();
  for (size_t k = 0; k < out.point_vis.size(); ++k) {
    const auto& pv = out.point_vis[k];
    out.visible.ignored.push_back(in_margin[k] || pv[0] != surround::GroundVisibility::kVisible ||
                                  pv[1] != surround::GroundVisibility::kVisible);
  }
  out.visible.point_ignored.clear();
  for (bool v : point_visible) out.visible.point_ignored.push_back(!v);
  return out;
}

std::string frame_name(int index) { return fmt::format("{:06d}", index); }

struct SlotArgs {
  std::string image, json, draw, mask, recording, out, templates, rig;
  double ppm = 60.0;
  double strip = 0;
  double avm_scale = 1.0;
  bool draw_all = false;
  bool debug = false;
  bool track = false;
};

// Junction candidates, fitted lines, every scored hypothesis and every row-completion reading,
// for finding out why a bay was missed.
nlohmann::json debug_json(const pc::SlotDetection& d) {
  nlohmann::json j;
  j["candidates"] = nlohmann::json::array();
  for (const auto& m : d.candidates) {
    j["candidates"].push_back({{"px", {m.px.x(), m.px.y()}},
                               {"split", {m.split_dir.x(), m.split_dir.y()}},
                               {"entrance_line", m.has_entrance_line}});
  }
  j["lines"] = nlohmann::json::array();
  for (const auto& l : d.lines) {
    j["lines"].push_back({{"p0", {l.p0.x(), l.p0.y()}},
                          {"p1", {l.p1.x(), l.p1.y()}},
                          {"width", l.width},
                          {"contrast", l.contrast},
                          {"end_contrast", {l.end_contrast[0], l.end_contrast[1]}}});
  }
  j["hypotheses"] = nlohmann::json::array();
  for (const auto& h : d.hypotheses) {
    j["hypotheses"].push_back({{"a", {h.a.x(), h.a.y()}},
                               {"b", {h.b.x(), h.b.y()}},
                               {"type", pc::slot_type_name(h.type)},
                               {"score", h.score},
                               {"template", h.template_name},
                               {"outcome", h.outcome}});
  }
  j["row_reads"] = nlohmann::json::array();
  for (const auto& r : d.row_reads) {
    j["row_reads"].push_back({{"predicted", {r.predicted.x(), r.predicted.y()}},
                              {"from", {r.from.x(), r.from.y()}},
                              {"coverage", r.coverage},
                              {"found", r.found}});
  }
  return j;
}

void run_detect_slots(const SlotArgs& a) {
  pc::SlotDetectorOptions opt;
  opt.roi_strip_m = a.strip;
  if (!a.mask.empty()) {
    const auto v = parse_ints(a.mask, 4, "--mask-vehicle");
    opt.vehicle_mask = cv::Rect(cv::Point(v[0], v[1]), cv::Point(v[2], v[3]));
  }
  const pc::TemplateDatabase db = load_templates(a.templates);
  const pc::SlotDetector det_default(opt, &db);
  if (!a.image.empty()) {
    if (a.ppm <= 0) throw InputError("--px-per-m: must be positive");
    if (a.track) throw InputError("--track: only with --recording (it follows slots over frames)");
    // A smaller vehicle parks in a lot scaled to it, as on the rig's own recordings.
    std::optional<pc::SlotDetector> scaled;
    if (!a.rig.empty()) {
      const camera::Rig rig = camera::load_rig(a.rig);
      scaled.emplace(pc::scaled_slot_options(rig.vehicle.length, rig.vehicle.width, opt), &db);
    }
    const pc::SlotDetector& det = scaled ? *scaled : det_default;
    const cv::Mat img = read_image(a.image);
    pc::AvmFrame f;
    f.width = img.cols;
    f.height = img.rows;
    f.px_per_m = a.ppm;
    const auto d = det.detect(img, f);
    nlohmann::json j = pc::slots_to_json(d, f);
    j["image"] = fs::path(a.image).filename().string();
    if (a.debug) j["debug"] = debug_json(d);
    if (!a.json.empty()) {
      write_json(a.json, j);
    } else {
      fmt::print("{}\n", j.dump(1));
    }
    if (!a.draw.empty() && !cv::imwrite(a.draw, pc::draw_slots(img, d))) {
      throw InputError(a.draw + ": cannot write image");
    }
    spdlog::info("{}: {} marking points, {} slots", a.image, d.marking_points.size(),
                 d.slots.size());
    return;
  }
  if (a.recording.empty() || a.out.empty()) {
    throw InputError("detect slots: give --image (with --json) or --recording with --out");
  }
  if (!a.rig.empty()) throw InputError("--rig: only with --image (a recording has its own rig)");
  io::RecordingReader rec(a.recording);
  const AvmSource avm = make_avm(rec.rig(), a.avm_scale);
  // The lot is scaled to the rig's vehicle.
  const pc::SlotDetector rec_det(
      pc::scaled_slot_options(rec.rig().vehicle.length, rec.rig().vehicle.width, opt), &db);
  fs::create_directories(a.out);
  Progress prog("detect slots", rec.frame_count());
  int total = 0, carried = 0;
  pc::SlotTrackerOptions to;
  to.lot_scale = rec_det.options().lot_scale;
  pc::SlotTracker tracker(to);
  // The AVM's ground odometry: the tracker's motion where no bay is found again.
  std::unique_ptr<surround::GroundOdometry> odometry;
  if (a.track) {
    odometry = std::make_unique<surround::GroundOdometry>(avm.geometry,
                                                          surround::ground_coverage(avm.lut));
  }
  for (int i = 0; i < rec.frame_count(); ++i) {
    const io::FrameSet fr = rec.frame(i);
    const cv::Mat img = avm.render(fr.images, fr.index);
    pc::SlotDetection d = rec_det.detect(img, avm.frame);
    if (a.track) {
      const surround::GroundMotion m = odometry->add(img);
      d = tracker.update(d, avm.frame, img,
                         m.ok ? std::optional<geometry::SE2>(m.T_prev_cur) : std::nullopt);
      for (const auto& s : d.slots) carried += s.tracked ? 1 : 0;
    }
    nlohmann::json j = pc::slots_to_json(d, avm.frame);
    j["frame"] = fr.index;
    if (a.track) {
      const auto& P = tracker.pose();
      j["tracker"] = {{"pose", {P.x(), P.y(), P.theta()}},
                      {"motion_known", tracker.motion_known()}};
    }
    if (a.debug) j["debug"] = debug_json(d);
    j["timestamp"] = fr.timestamp;
    j["avm"] = {{"width", avm.frame.width},
                {"height", avm.frame.height},
                {"px_per_m", avm.frame.px_per_m},
                {"center", {avm.frame.center.x(), avm.frame.center.y()}}};
    write_json(fs::path(a.out) / (frame_name(fr.index) + ".json"), j);
    if (a.draw_all) {
      cv::Mat vis = pc::draw_slots(img, d);
      if (rec.world() && rec.has_ground_truth()) {
        // Ground-truth entrances (magenta) over the detections.
        const pc::SlotLabels gt = frame_gt(rec, i, avm.frame).all;
        for (const auto& e : gt.entrances) {
          const cv::Point2d p0(e[0].x(), e[0].y()), p1(e[1].x(), e[1].y());
          cv::line(vis, p0, p1, {255, 0, 255}, 1, cv::LINE_AA);
          cv::drawMarker(vis, p0, {255, 0, 255}, cv::MARKER_CROSS, 9, 1);
          cv::drawMarker(vis, p1, {255, 0, 255}, cv::MARKER_CROSS, 9, 1);
        }
      }
      cv::imwrite((fs::path(a.out) / (frame_name(fr.index) + ".png")).string(), vis);
      cv::imwrite((fs::path(a.out) / (frame_name(fr.index) + "_avm.png")).string(), img);
    }
    total += static_cast<int>(d.slots.size());
    prog.tick();
  }
  prog.done();
  if (a.track) {
    spdlog::info("{} frames, {} slots ({} carried by the tracker), written to {}",
                 rec.frame_count(), total, carried, a.out);
  } else {
    spdlog::info("{} frames, {} slots, written to {}", rec.frame_count(), total, a.out);
  }
}

// The bird's-eye view `detect arrows --view top` reads: the floor ahead from the front camera
// alone, sized to the vehicle (2.5 lengths square, starting 0.15 lengths past the front
// bumper), where arrows keep their true shape, which the head-edge rule relies on.
// `eval arrows` looks for the ground-truth arrow over the same floor.
surround::AvmGeometry arrow_top_view(const camera::VehicleGeometry& v) {
  const double L = v.length > 0 ? v.length : 4.8;
  surround::AvmGeometry g;
  g.extent_width = g.extent_height = 2.5 * L;
  g.ppm = 480.0 / (2.5 * L);
  g.center = {v.wheelbase + v.front_overhang + 0.15 * L + 1.25 * L, 0.0};
  return g;
}

struct ArrowArgs {
  std::string recording, camera = "front", json, draw, view = "top";
  int frames = 10, suspend = 30;
  double hfov = 100;
  double turn_rate = 6.0;  // deg/s
};

// Front view of each frame (a perspective undistortion of the front camera), arrow readings per
// frame and the confirmed commands. While turning (yaw rate from the ground truth when the
// recording has it, else for `suspend` frames after each command) reading is suspended.
nlohmann::json run_arrows(const ArrowArgs& a) {
  io::RecordingReader rec(a.recording);
  surround::Lut lut;
  const bool top = a.view == "top";
  if (top) {
    surround::AvmOptions o;
    o.cameras = {a.camera};
    o.mask_vehicle = false;
    o.geometry = arrow_top_view(rec.rig().vehicle);
    lut = surround::build_avm_lut(rec.rig(), o);
  } else {
    const auto view = surround::PerspectiveView::from_fov(640, 480, a.hfov);
    lut = surround::build_perspective_lut(rec.rig(), a.camera, view);
  }
  const pc::ArrowDetector det;
  pc::ArrowCommandFilter filter(a.frames);
  nlohmann::json frames = nlohmann::json::array(), commands = nlohmann::json::array();
  int suspend_left = 0;
  Progress prog("detect arrows", rec.frame_count());
  for (int i = 0; i < rec.frame_count(); ++i) {
    const io::FrameSet fr = rec.frame(i);
    std::vector<cv::Mat> src;
    for (const auto& s : lut.header().sources) {
      auto it = fr.images.find(s.name);
      if (it == fr.images.end()) {
        throw InputError(
            fmt::format("{}: frame {}: camera '{}' missing", a.recording, fr.index, s.name));
      }
      src.push_back(it->second);
    }
    const cv::Mat img = lut.apply(src);
    // Floor arrows lie in the lower half of the perspective view; the top view is all floor
    // (minus what the camera does not see).
    cv::Mat roi(img.size(), CV_8U, cv::Scalar(top ? 255 : 0));
    if (!top) roi(cv::Rect(0, img.rows / 2, img.cols, img.rows - img.rows / 2)).setTo(255);
    const auto arrows = det.detect(img, roi);
    if (!a.draw.empty()) {
      cv::Mat vis = img.clone();
      for (const auto& ar : arrows) {
        cv::polylines(vis, ar.contour, true, {0, 220, 0}, 2);
        cv::putText(vis, pc::arrow_direction_name(ar.direction),
                    cv::Point2d(ar.center.x(), ar.center.y()), cv::FONT_HERSHEY_SIMPLEX, 0.7,
                    {0, 0, 255}, 2);
      }
      fs::create_directories(a.draw);
      cv::imwrite((fs::path(a.draw) / (frame_name(fr.index) + ".png")).string(), vis);
    }
    bool turning = suspend_left > 0;
    if (rec.has_ground_truth() && i > 0) {
      const auto& p0 = rec.trajectory()[i - 1];
      const auto& p1 = rec.trajectory()[i];
      const Eigen::Matrix3d dR = p0.pose.rotation().transpose() * p1.pose.rotation();
      const double yaw = std::atan2(dR(1, 0), dR(0, 0));
      const double dt = std::max(1e-3, p1.t - p0.t);
      // Lot corners are driven as gentle arcs (the simulator: 6-9 deg/s for the ride-on car).
      turning = std::abs(yaw / dt) > a.turn_rate * M_PI / 180.0;
    }
    std::optional<pc::ArrowDirection> reading;
    if (!arrows.empty()) reading = arrows.front().direction;
    const auto cmd = filter.update(reading, turning);
    if (suspend_left > 0) --suspend_left;
    nlohmann::json fj = {{"frame", fr.index}, {"timestamp", fr.timestamp}, {"turning", turning}};
    fj["arrow"] = reading ? nlohmann::json(pc::arrow_direction_name(*reading)) : nlohmann::json();
    if (!arrows.empty()) fj["center"] = {arrows.front().center.x(), arrows.front().center.y()};
    frames.push_back(fj);
    if (cmd) {
      commands.push_back({{"frame", fr.index},
                          {"timestamp", fr.timestamp},
                          {"command", pc::arrow_direction_name(*cmd)}});
      if (!rec.has_ground_truth()) suspend_left = a.suspend;
    }
    prog.tick();
  }
  prog.done();
  return {{"recording", a.recording}, {"frames", frames}, {"commands", commands}};
}

struct EvalSlotArgs {
  std::string pred, gt, json, scenario;
  double tol = 10.0;
};

// The world's upright boxes (parked cars, pillars, walls) for the visibility rule. The
// recording's world.json has the bays but not the boxes, so they come from the scenario the
// recording was rendered from, rebuilt exactly as `valet sim render` builds it; its name and
// bays must be the recording's.
std::vector<surround::UprightBox> scenario_boxes(const std::string& scenario_path,
                                                 const io::GtWorld& rec_world,
                                                 const std::string& rec_path) {
  const sim::World w = sim::build_world(sim::load_scenario(scenario_path));
  bool same = w.gt.scenario == rec_world.scenario && w.gt.bays.size() == rec_world.bays.size();
  for (size_t k = 0; same && k < w.gt.bays.size(); ++k) {
    for (int c = 0; c < 4; ++c) {
      same = same && (w.gt.bays[k].corners[c] - rec_world.bays[k].corners[c]).norm() < 1e-6;
    }
  }
  if (!same) {
    throw InputError(scenario_path + ": --scenario: not the lot " + rec_path +
                     " was rendered from ('" + rec_world.scenario + "')");
  }
  std::vector<surround::UprightBox> boxes;
  for (const sim::Box& b : w.boxes) boxes.push_back({b.center, b.heading, b.half, b.z0, b.z1});
  return boxes;
}

void print_counts(const std::string& title, const pc::SlotEvalCounts& t) {
  fmt::print("{}marking points: precision {:.4f} ({}/{})  recall {:.4f} ({}/{})\n", title,
             t.point_precision(), t.point_tp, t.point_pred, t.point_recall(), t.point_tp,
             t.point_gt);
  fmt::print("{}slots:          precision {:.4f} ({}/{})  recall {:.4f} ({}/{})\n", title,
             t.slot_precision(), t.slot_tp, t.slot_pred, t.slot_recall(), t.slot_tp, t.slot_gt);
  if (t.point_tp > 0) {
    const Eigen::Vector2d b = t.point_offset_sum / t.point_tp;
    // Also in pixels at PS2.0's 60 px/m, the unit of published localization errors.
    fmt::print(
        "{}right points' error: mean {:.1f} cm ({:.2f} px at 60 px/m), rms {:.1f} cm, mean "
        "offset ({:+.1f}, {:+.1f}) cm (AVM x right, y down)\n",
        title, 100 * t.point_error_mean(), 60 * t.point_error_mean(), 100 * t.point_error_rms(),
        100 * b.x(), 100 * b.y());
  }
}

void run_eval_slots(const EvalSlotArgs& a) {
  if (!fs::is_directory(a.pred)) throw InputError(a.pred + ": not a directory");
  if (!fs::is_directory(a.gt)) throw InputError(a.gt + ": not a directory");
  pc::SlotEvalCounts total, total_vis;
  bool have_vis = false;
  // Why ground-truth bays were missed (all-bays count): an entrance point at the border or
  // under the own-car mask; hidden by a box; or both points visible.
  int missed_border = 0, missed_occluded = 0, missed_visible = 0;
  nlohmann::json per = nlohmann::json::array();
  int files = 0;
  // The unmatched entrances themselves, [[x0, y0], [x1, y1]] px, for looking at misses.
  auto entrances = [](const pc::SlotLabels& l, const std::vector<int>& ids) {
    nlohmann::json v = nlohmann::json::array();
    for (int k : ids) {
      const auto& e = l.entrances[k];
      v.push_back({{e[0].x(), e[0].y()}, {e[1].x(), e[1].y()}});
    }
    return v;
  };
  auto add = [&](const std::string& name, const pc::SlotLabels& pred, const pc::SlotLabels& gt,
                 const FrameGt* fg) {
    const auto c = pc::evaluate_slots(pred, gt, a.tol);
    total.add(c);
    ++files;
    nlohmann::json o = {{"name", name},
                        {"points", {c.point_tp, c.point_pred, c.point_gt}},
                        {"slots", {c.slot_tp, c.slot_pred, c.slot_gt}},
                        {"occupied_reported_empty", c.occupied_reported_empty},
                        {"missed", entrances(gt, c.missed_slots)},
                        {"missed_occupied",
                         [&] {
                           nlohmann::json v = nlohmann::json::array();
                           for (int k : c.missed_slots) {
                             v.push_back(static_cast<bool>(gt.occupied[k]));
                           }
                           return v;
                         }()},
                        {"false", entrances(pred, c.false_slots)},
                        {"empty_reported_occupied", entrances(pred, c.occupied_empty_slots)},
                        {"matched_points", [&] {
                           nlohmann::json v = nlohmann::json::array();
                           for (const auto& m : c.matched_points) {
                             v.push_back({{m[0].x(), m[0].y()}, {m[1].x(), m[1].y()}});
                           }
                           return v;
                         }()}};
    if (fg) {
      const auto cv = pc::evaluate_slots(pred, fg->visible, a.tol);
      total_vis.add(cv);
      have_vis = true;
      o["visible_points"] = {cv.point_tp, cv.point_pred, cv.point_gt};
      o["visible_slots"] = {cv.slot_tp, cv.slot_pred, cv.slot_gt};
      nlohmann::json causes = nlohmann::json::array();
      for (int k : c.missed_slots) {
        const auto& pv = fg->point_vis[k];
        auto any = [&](auto pred_fn) { return pred_fn(pv[0]) || pred_fn(pv[1]); };
        using GV = surround::GroundVisibility;
        std::string cause;
        if (any([](GV v) { return v == GV::kOutside || v == GV::kOwnCar; })) {
          cause = "border";
          ++missed_border;
        } else if (any([](GV v) { return v == GV::kOccluded; })) {
          cause = "occluded";
          ++missed_occluded;
        } else {
          cause = "visible";
          ++missed_visible;
        }
        causes.push_back(
            {{"cause", cause},
             {"points",
              {surround::ground_visibility_name(pv[0]), surround::ground_visibility_name(pv[1])}}});
      }
      o["missed_cause"] = causes;
    }
    per.push_back(o);
  };
  if (fs::exists(fs::path(a.gt) / "frames.csv")) {
    // A simulated recording: ground truth from its world.json and trajectory.
    io::RecordingReader rec(a.gt);
    if (!rec.world() || !rec.has_ground_truth()) {
      throw InputError(a.gt + ": recording has no ground truth (groundtruth/world.json)");
    }
    std::vector<surround::UprightBox> boxes;
    if (!a.scenario.empty()) boxes = scenario_boxes(a.scenario, *rec.world(), a.gt);
    std::unique_ptr<surround::AvmVisibility> vis;
    surround::AvmGeometry vis_geometry;
    for (int i = 0; i < rec.frame_count(); ++i) {
      const std::string name = frame_name(rec.entry(i).index);
      const fs::path p = fs::path(a.pred) / (name + ".json");
      if (!fs::exists(p)) throw InputError(p.string() + ": missing prediction for frame");
      // The AVM the prediction was made on (written by `detect slots --recording`).
      pc::AvmFrame f;
      try {
        std::ifstream in(p);
        const auto j = nlohmann::json::parse(in);
        const auto& g = j.at("avm");
        f.width = g.at("width").get<int>();
        f.height = g.at("height").get<int>();
        f.px_per_m = g.at("px_per_m").get<double>();
        f.center = {g.at("center")[0].get<double>(), g.at("center")[1].get<double>()};
      } catch (const std::exception& e) {
        throw InputError(p.string() + ": avm: " + e.what());
      }
      if (!a.scenario.empty()) {
        // The AVM as `detect slots --recording` built it (make_avm): default blending.
        surround::AvmGeometry g;
        g.ppm = f.px_per_m;
        g.extent_width = f.width / f.px_per_m;
        g.extent_height = f.height / f.px_per_m;
        g.center = f.center;
        if (!vis || g.width() != vis_geometry.width() || g.height() != vis_geometry.height() ||
            g.ppm != vis_geometry.ppm || g.center != vis_geometry.center) {
          surround::AvmOptions o;
          o.geometry = g;
          vis = std::make_unique<surround::AvmVisibility>(rec.rig(), o);
          vis_geometry = g;
        }
      }
      const FrameGt fg = frame_gt(rec, i, f, vis.get(), &boxes);
      add(name, pc::read_slot_labels(p), fg.all, vis ? &fg : nullptr);
    }
  } else {
    if (!a.scenario.empty())
      throw InputError("--scenario: only with a simulated recording as --gt");
    std::vector<fs::path> gts;
    for (const auto& e : fs::directory_iterator(a.gt)) {
      if (e.path().extension() == ".json") gts.push_back(e.path());
    }
    std::sort(gts.begin(), gts.end());
    for (const auto& g : gts) {
      const fs::path p = fs::path(a.pred) / g.filename();
      pc::SlotLabels pred;
      if (fs::exists(p)) {
        pred = pc::read_slot_labels(p);
      } else {
        spdlog::warn("{}: no prediction, counted as empty", p.string());
      }
      add(g.stem().string(), pred, pc::read_slot_labels(g), nullptr);
    }
  }
  if (files == 0) throw InputError(a.gt + ": no label files");
  fmt::print("{} images\n", files);
  print_counts("", total);
  fmt::print("occupied bays reported empty: {}  empty bays reported occupied: {}\n",
             total.occupied_reported_empty, total.empty_reported_occupied);
  if (total.occupancy_unknown > 0) {
    fmt::print("occupancy not judged on {} matched bays: their labels do not say\n",
               total.occupancy_unknown);
  }
  if (have_vis) {
    fmt::print(
        "visible bays only (surround/visibility.h; {} predicted bays on hidden ones not "
        "counted):\n",
        total_vis.slot_ignored);
    print_counts("  ", total_vis);
    fmt::print("missed bays: {} at the border or under the own car, {} hidden, {} visible\n",
               missed_border, missed_occluded, missed_visible);
  }
  if (!a.json.empty()) {
    nlohmann::json j = {{"images", files},
                        {"point_precision", total.point_precision()},
                        {"point_recall", total.point_recall()},
                        {"slot_precision", total.slot_precision()},
                        {"slot_recall", total.slot_recall()},
                        {"point_error_mean_m", total.point_error_mean()},
                        {"point_error_rms_m", total.point_error_rms()},
                        {"occupied_reported_empty", total.occupied_reported_empty},
                        {"empty_reported_occupied", total.empty_reported_occupied},
                        {"occupancy_unknown", total.occupancy_unknown},
                        {"per_image", per}};
    if (have_vis) {
      j["visible"] = {{"point_precision", total_vis.point_precision()},
                      {"point_recall", total_vis.point_recall()},
                      {"slot_precision", total_vis.slot_precision()},
                      {"slot_recall", total_vis.slot_recall()},
                      {"slots", {total_vis.slot_tp, total_vis.slot_pred, total_vis.slot_gt}},
                      {"points", {total_vis.point_tp, total_vis.point_pred, total_vis.point_gt}},
                      {"ignored_predictions", total_vis.slot_ignored}};
      j["missed_by_cause"] = {
          {"border", missed_border}, {"occluded", missed_occluded}, {"visible", missed_visible}};
    }
    write_json(a.json, j);
  }
}

struct EvalArrowArgs {
  std::string pred, recording;
  double lookahead = 0;  // m ahead of the body frame; 0: the far edge of the top view
};

// A confirmed command is right when it matches the direction of the ground-truth arrow nearest
// ahead of the vehicle at the command's frame, inside the floor `valet detect arrows --view
// top` shows: up to its far edge ahead (2.65 vehicle lengths past the front bumper) and 1.25
// vehicle lengths to either side. (A fixed 6 m, as before, is short of a passenger car's view:
// an arrow confirmed 7 m ahead counted as a wrong command.)
void run_eval_arrows(const EvalArrowArgs& a) {
  io::RecordingReader rec(a.recording);
  if (!rec.world() || !rec.has_ground_truth()) {
    throw InputError(a.recording + ": recording has no ground truth");
  }
  std::ifstream in(a.pred);
  if (!in) throw InputError(a.pred + ": cannot read");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    throw InputError(a.pred + ": not JSON: " + e.what());
  }
  std::map<int, int> by_index;
  for (int i = 0; i < rec.frame_count(); ++i) by_index[rec.entry(i).index] = i;
  const surround::AvmGeometry view = arrow_top_view(rec.rig().vehicle);
  const double ahead = a.lookahead > 0 ? a.lookahead : view.center.x() + 0.5 * view.extent_height;
  const double side = 0.5 * view.extent_width;
  int right = 0, total = 0, turn_right = 0, turns = 0;
  try {
    for (const auto& c : j.at("commands")) {
      const int idx = c.at("frame").get<int>();
      const std::string cmd = c.at("command").get<std::string>();
      ++total;
      auto it = by_index.find(idx);
      if (it == by_index.end()) continue;
      const geometry::SE3 T_vw = rec.trajectory()[it->second].pose.inverse();
      double best = 1e9;
      std::string expect;
      for (const auto& ar : rec.world()->arrows) {
        const Eigen::Vector3d v = T_vw * Eigen::Vector3d(ar.position.x(), ar.position.y(), 0);
        if (v.x() < 0 || v.x() > ahead || std::abs(v.y()) > side) continue;
        if (v.x() < best) {
          best = v.x();
          expect = ar.direction;
        }
      }
      right += expect == cmd ? 1 : 0;
      if (cmd == "left" || cmd == "right") {
        ++turns;
        turn_right += expect == cmd ? 1 : 0;
      }
    }
  } catch (const nlohmann::json::exception& e) {
    throw InputError(a.pred + ": " + e.what());
  }
  fmt::print("confirmed commands: {} correct of {} ({:.1f} %)\n", right, total,
             total ? 100.0 * right / total : 100.0);
  fmt::print("confirmed turn commands (left/right): {} correct of {} ({:.1f} %)\n", turn_right,
             turns, turns ? 100.0 * turn_right / turns : 100.0);
}

}  // namespace

void register_detect(CLI::App& app) {
  CLI::App* detect = app.add_subcommand("detect", "perception: parking slots, arrows, scale line");
  detect->require_subcommand(1);

  auto sa = std::make_shared<SlotArgs>();
  CLI::App* slots = detect->add_subcommand("slots", "parking slots on an AVM image or a recording");
  slots->add_option("--image", sa->image, "AVM image (bird's-eye view)");
  slots->add_option("--px-per-m", sa->ppm, "AVM resolution, pixels per metre")
      ->capture_default_str();
  slots->add_option("--mask-vehicle", sa->mask, "vehicle footprint to ignore: x0,y0,x1,y1 (px)");
  slots->add_option("--json", sa->json, "output JSON (default: standard output)");
  slots->add_option("--draw", sa->draw, "output image with the detections drawn");
  slots->add_option("--recording", sa->recording, "recording folder (AVM built from its rig)");
  slots->add_option("--out", sa->out, "output folder: one <frame>.json per frame");
  slots->add_flag("--draw-all", sa->draw_all,
                  "with --recording: also write <frame>.png (drawn) and <frame>_avm.png");
  slots->add_flag("--debug", sa->debug,
                  "also write the junction candidates and every scored hypothesis (\"debug\")");
  slots->add_flag("--track", sa->track,
                  "with --recording: follow the slots over the frames and carry the ones a frame "
                  "misses (\"tracked\": true)");
  slots->add_option("--templates", sa->templates, "template database folder (default: built-in)");
  slots->add_option("--rig", sa->rig,
                    "with --image: a rig YAML; bays and lines sized for its vehicle's lot");
  slots
      ->add_option("--avm-scale", sa->avm_scale,
                   "with --recording: AVM extent times this (same pixel size)")
      ->capture_default_str();
  slots->add_option("--roi-strip", sa->strip,
                    "search only strips this wide (m) beside the vehicle mask (0: everywhere)");
  slots->callback([sa]() { run_detect_slots(*sa); });

  auto out_dir = std::make_shared<std::string>();
  CLI::App* templ = detect->add_subcommand("templates", "rebuild the template database");
  templ->add_option("--out", *out_dir, "folder (e.g. data/templates)")->required();
  templ->callback([out_dir]() {
    const auto db = pc::TemplateDatabase::generate();
    db.save(*out_dir);
    fmt::print("{} templates written to {}\n", db.templates().size(), *out_dir);
  });

  auto aa = std::make_shared<ArrowArgs>();
  CLI::App* arrows = detect->add_subcommand("arrows", "floor arrows on the front view");
  arrows->add_option("--recording", aa->recording, "recording folder")->required();
  arrows->add_option("--camera", aa->camera, "camera for the front view")->capture_default_str();
  arrows->add_option("--view", aa->view, "top (bird's-eye of the floor ahead) or perspective")
      ->check(CLI::IsMember({"top", "perspective"}))
      ->capture_default_str();
  arrows->add_option("--json", aa->json, "output JSON (default: standard output)");
  arrows->add_option("--draw", aa->draw, "folder for the front views with the arrows drawn");
  arrows->add_option("--frames", aa->frames, "consecutive frames to confirm a command")
      ->capture_default_str();
  arrows
      ->add_option("--turn-rate", aa->turn_rate,
                   "with ground truth: yaw rate (deg/s) above which the vehicle is turning")
      ->capture_default_str();
  arrows
      ->add_option("--suspend", aa->suspend,
                   "frames suspended after a command when the turn is not known")
      ->capture_default_str();
  arrows->callback([aa]() {
    const nlohmann::json j = run_arrows(*aa);
    if (!aa->json.empty()) {
      write_json(aa->json, j);
    } else {
      fmt::print("{}\n", j.dump(1));
    }
    for (const auto& c : j["commands"]) {
      spdlog::info("frame {}: command {}", c["frame"].get<int>(), c["command"].get<std::string>());
    }
  });

  auto region0 = std::make_shared<std::string>(), region1 = std::make_shared<std::string>();
  auto srec = std::make_shared<std::string>();
  CLI::App* scale = detect->add_subcommand(
      "scale-line", "frames at which the scale line crosses two AVM regions");
  scale->add_option("--recording", *srec, "recording folder")->required();
  scale->add_option("--region0", *region0, "first AVM region x,y,w,h (px)")->required();
  scale->add_option("--region1", *region1, "second AVM region x,y,w,h (px)")->required();
  scale->callback([srec, region0, region1]() {
    const auto r0 = parse_ints(*region0, 4, "--region0"), r1 = parse_ints(*region1, 4, "--region1");
    io::RecordingReader rec(*srec);
    const AvmSource avm = make_avm(rec.rig());
    pc::LineFilterOptions lf;
    lf.window = std::max(3, static_cast<int>(std::lround(0.15 * avm.frame.px_per_m)));
    lf.max_width = 0.4 * avm.frame.px_per_m;
    pc::ScaleLineMonitor mon({r0[0], r0[1], r0[2], r0[3]}, {r1[0], r1[1], r1[2], r1[3]}, lf);
    for (int i = 0; i < rec.frame_count(); ++i) {
      const io::FrameSet fr = rec.frame(i);
      for (const auto& c : mon.update(avm.render(fr.images, fr.index), fr.index, fr.timestamp)) {
        fmt::print("region {}: frame {} (t = {:.3f} s)\n", c.region, c.frame, c.time);
      }
    }
    if (mon.crossings().size() < 2) {
      fmt::print("the scale line crossed {} of the 2 regions\n", mon.crossings().size());
    }
  });
}

struct RobustnessArgs {
  std::string images, gt, json, templates, draw;
  double ppm = 60.0;
  uint64_t seed = 1;
};

// `valet eval slots-robustness`: the PS2.0 figures on each image and on perturbed copies of it
// (turned, mirrored, photometric changes), with the labels moved along.
void run_eval_robustness(const RobustnessArgs& a) {
  if (!fs::is_directory(a.images)) throw InputError(a.images + ": not a directory");
  const std::string gt_dir = a.gt.empty() ? a.images : a.gt;
  if (!fs::is_directory(gt_dir)) throw InputError(gt_dir + ": not a directory");
  if (a.ppm <= 0) throw InputError("--px-per-m: must be positive");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(a.images)) {
    const std::string ext = e.path().extension().string();
    if (ext == ".jpg" || ext == ".jpeg" || ext == ".png") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw InputError(a.images + ": no .jpg or .png images");
  std::vector<pc::LabelledImage> images;
  for (const auto& f : files) {
    const fs::path label = fs::path(gt_dir) / (f.stem().string() + ".json");
    if (!fs::exists(label)) throw InputError(label.string() + ": no labels for " + f.string());
    images.push_back({f.stem().string(), read_image(f.string()), pc::read_slot_labels(label)});
    if (images.back().image.size() != images.front().image.size()) {
      throw InputError(f.string() + ": not the size of " + files.front().string());
    }
  }
  pc::SlotDetectorOptions opt;
  const pc::TemplateDatabase db = load_templates(a.templates);
  const pc::SlotDetector det(opt, &db);
  const auto perts = pc::standard_perturbations();
  Progress prog("slots-robustness", images.size() * perts.size());
  const pc::RobustnessVisitor visit = [&](const pc::Perturbation& p, const pc::LabelledImage& li,
                                          const cv::Mat& img, const pc::SlotDetection& d) {
    prog.tick();
    if (a.draw.empty()) return;
    // One folder per version, named after it ("rotate +15" -> rotate_+15).
    std::string dir = p.name();
    std::replace(dir.begin(), dir.end(), ' ', '_');
    const fs::path out = fs::path(a.draw) / dir / (li.name + ".png");
    fs::create_directories(out.parent_path());
    if (!cv::imwrite(out.string(), pc::draw_slots(img, d))) {
      throw InputError(out.string() + ": cannot write image");
    }
  };
  const auto rows = pc::evaluate_robustness(images, det, a.ppm, perts, a.seed, visit);
  prog.done();
  fmt::print("{} images, each as it is and in {} perturbed copies (seed {})\n", images.size(),
             rows.size() - 1, a.seed);
  fmt::print("{:<14} {:>24} {:>24}\n", "", "slots precision", "slots recall");
  pc::SlotEvalCounts perturbed;
  std::vector<int> found(images.size(), 0), labelled(images.size(), 0);
  nlohmann::json jrows = nlohmann::json::array();
  for (const auto& r : rows) {
    const auto& c = r.counts;
    fmt::print("{:<14} {:>8.4f} ({:>4}/{:<4})      {:>8.4f} ({:>4}/{:<4})\n", r.perturbation.name(),
               c.slot_precision(), c.slot_tp, c.slot_pred, c.slot_recall(), c.slot_tp, c.slot_gt);
    jrows.push_back({{"perturbation", r.perturbation.name()},
                     {"points", {c.point_tp, c.point_pred, c.point_gt}},
                     {"slots", {c.slot_tp, c.slot_pred, c.slot_gt}},
                     {"slots_found", r.slots_found}});
    if (r.perturbation.kind == pc::Perturbation::Kind::kNone) continue;
    perturbed.add(c);
    for (size_t i = 0; i < images.size(); ++i) {
      found[i] += r.slots_found[i];
      labelled[i] += r.slots_labelled[i];
    }
  }
  print_counts("perturbed copies, ", perturbed);
  std::string per;
  for (size_t i = 0; i < images.size(); ++i) {
    per += fmt::format("{}{} {}/{}", i ? ", " : "", images[i].name, found[i], labelled[i]);
  }
  fmt::print("labelled bays found in the perturbed copies, per image: {}\n", per);
  if (!a.json.empty()) {
    nlohmann::json j = {{"images", images.size()},
                        {"seed", a.seed},
                        {"versions", jrows},
                        {"perturbed",
                         {{"slot_precision", perturbed.slot_precision()},
                          {"slot_recall", perturbed.slot_recall()},
                          {"point_precision", perturbed.point_precision()},
                          {"point_recall", perturbed.point_recall()},
                          {"slots", {perturbed.slot_tp, perturbed.slot_pred, perturbed.slot_gt}}}}};
    write_json(a.json, j);
  }
}

void register_eval_slots(CLI::App& app) {
  CLI::App* eval = ensure_eval(app);
  auto ea = std::make_shared<EvalSlotArgs>();
  CLI::App* slots = eval->add_subcommand("slots", "slot detection vs labels (PS2.0 rule)");
  slots->add_option("--pred", ea->pred, "folder of predicted <name>.json")->required();
  slots->add_option("--gt", ea->gt, "folder of label JSON (PS2.0 style) or a simulated recording")
      ->required();
  slots->add_option("--tolerance", ea->tol, "marking point tolerance at 60 px/m, px")
      ->capture_default_str();
  slots->add_option("--json", ea->json, "write the figures as JSON");
  slots->add_option("--scenario", ea->scenario,
                    "with a simulated recording: the scenario it was rendered from; adds the "
                    "figures over visible bays and why bays were missed");
  slots->callback([ea]() { run_eval_slots(*ea); });

  auto ra = std::make_shared<RobustnessArgs>();
  CLI::App* rob = eval->add_subcommand(
      "slots-robustness",
      "slot detection on labelled images and on perturbed copies of them (turned, mirrored, "
      "brighter, darker, noisier, blurred, compressed)");
  rob->add_option("--images", ra->images, "folder of AVM images (.jpg, .png)")->required();
  rob->add_option("--gt", ra->gt, "folder of their labels <name>.json (default: --images)");
  rob->add_option("--px-per-m", ra->ppm, "AVM resolution, pixels per metre")->capture_default_str();
  rob->add_option("--seed", ra->seed, "seed of the noise")->capture_default_str();
  rob->add_option("--json", ra->json, "write the figures as JSON");
  rob->add_option("--draw", ra->draw,
                  "folder: each perturbed image with its detections, <version>/<name>.png");
  rob->add_option("--templates", ra->templates, "template database folder (default: built-in)");
  rob->callback([ra]() { run_eval_robustness(*ra); });

  auto ar = std::make_shared<EvalArrowArgs>();
  CLI::App* arrows = eval->add_subcommand("arrows", "confirmed arrow commands vs ground truth");
  arrows->add_option("--pred", ar->pred, "output of `valet detect arrows --json`")->required();
  arrows->add_option("--recording", ar->recording, "the simulated recording")->required();
  arrows->add_option("--lookahead", ar->lookahead,
                     "m ahead of the vehicle an arrow may be (default: the top view's far edge)");
  arrows->callback([ar]() { run_eval_arrows(*ar); });
}

}  // namespace valet::cli
