#include "valet/sim/simulation.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "valet/common/error.h"
#include "valet/common/progress.h"
#include "valet/io/recording.h"
#include "valet/sim/camera_stream.h"
#include "valet/sim/floor.h"
#include "valet/sim/renderer.h"
#include "valet/sim/sim_vehicle.h"

namespace valet::sim {
DriveResult render_recording(const World& world, const camera::Rig& rig,
                             const std::filesystem::path& out, const DriveOptions& options) {
  const Scenario& s = world.scenario;
  for (const auto& name : camera::required_cameras()) rig.camera(name);
  RenderOptions ro;
  ro.seed = options.seed;
  ro.sensor_effects = options.sensor_effects;
  const geometry::SE2 start(s.start.x(), s.start.y(), s.start.z());
  SimVehicle car(rig.vehicle, limits_for(rig.vehicle), start, world.obstacles());
  if (car.collides(start)) {
    throw InputError(s.name + ": start: the vehicle's footprint overlaps an object");
  }
  const double wb = rig.vehicle.wheelbase;
  const double lookahead =
      s.route.lookahead > 0 ? s.route.lookahead : 1.5 * wb + 0.5 * s.car_size.y();
  RouteFollower follower(s.route.waypoints, lookahead, s.route.speed);
  const double dt = 1.0 / s.frame_rate;
  const double goal = options.laps * follower.loop_length();
  int total = options.frames;
  if (total <= 0) {
    total = static_cast<int>(std::ceil(goal / (0.8 * s.route.speed) / dt)) + 1;
  }
  const int stride = std::max(1, options.stride);
  Progress progress("sim render", static_cast<size_t>((total + stride - 1) / stride));
  RecorderOptions rec;
  rec.frame_rate = s.frame_rate;
  rec.stride = stride;
  if (s.effects.motion_blur > 1) {
    rec.blur_samples = s.effects.motion_blur;
    rec.exposure = std::min(1.0, s.effects.exposure_time / dt) * dt;
  }
  rec.on_written = [&progress](int) { progress.tick(); };
  // The drive runs ahead; the recorder's threads draw and write the frames behind it.
  DriveRecorder recorder(world, rig, out, ro, rec);
  DriveResult result;
  for (int i = 0; i < total; ++i) {
    if (i > 0) {
      car.send(follower.command(car.pose(), wb, car.limits().max_steer, car.time()));
      car.step(dt);
    } else {
      car.send(follower.command(car.pose(), wb, car.limits().max_steer, 0.0));
    }
    if (car.state().fault) {
      result.collided = true;
      break;
    }
    recorder.observe(car.time(), car.pose());
    result.frames = i + 1;
    if (options.frames <= 0 && follower.progress() >= goal) break;
  }
  recorder.finish();
  progress.done();
  result.render_seconds = recorder.stream().render_seconds();
  result.distance = car.state().odometer;
  return result;
}

cv::Mat contact_sheet(const std::vector<std::filesystem::path>& recordings, int per_recording,
                      int thumb_width) {
  std::vector<cv::Mat> rows;
  for (const auto& dir : recordings) {
    const io::RecordingReader rec(dir);
    const std::string name = rec.world() && !rec.world()->scenario.empty()
                                 ? rec.world()->scenario
                                 : dir.filename().string();
    const int n = rec.frame_count();
    if (n == 0) throw InputError(dir.string() + ": no frames");
    const int k = std::max(1, std::min(per_recording, n));
    for (int j = 0; j < k; ++j) {
      const int i = k == 1 ? 0 : static_cast<int>(std::lround(j * (n - 1) / double(k - 1)));
      const io::FrameSet fs = rec.frame(i);
      std::vector<cv::Mat> thumbs;
      for (const auto& cam : rec.camera_names()) {
        const cv::Mat& img = fs.images.at(cam);
        cv::Mat t;
        cv::resize(img, t, cv::Size(thumb_width, thumb_width * img.rows / img.cols), 0, 0,
                   cv::INTER_AREA);
        cv::putText(t, cam, {6, 18}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 1,
                    cv::LINE_AA);
        thumbs.push_back(t);
      }
      cv::Mat row;
      cv::hconcat(thumbs, row);
      cv::Mat label(22, row.cols, CV_8UC3, cv::Scalar(40, 40, 40));
      cv::putText(label, fmt::format("{}  frame {}  t = {:.1f} s", name, fs.index, fs.timestamp),
                  {6, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(230, 230, 230), 1,
                  cv::LINE_AA);
      cv::vconcat(label, row, row);
      rows.push_back(row);
    }
  }
  int w = 0;
  for (const auto& r : rows) w = std::max(w, r.cols);
  for (auto& r : rows) {
    if (r.cols < w) cv::copyMakeBorder(r, r, 0, 0, 0, w - r.cols, cv::BORDER_CONSTANT);
  }
  cv::Mat sheet;
  cv::vconcat(rows, sheet);
  return sheet;
}

MapFrame map_frame(const World& world, double ppm) {
  const Scenario& s = world.scenario;
  const double m = 0.05 * std::max(s.extent[2] - s.extent[0], s.extent[3] - s.extent[1]);
  MapFrame f;
  f.x0 = s.extent[0] - m;
  f.y1 = s.extent[3] + m;
  const double wm = s.extent[2] - s.extent[0] + 2 * m, hm = s.extent[3] - s.extent[1] + 2 * m;
  f.ppm = ppm > 0 ? ppm : 1400.0 / std::max(wm, hm);
  f.size = cv::Size(static_cast<int>(wm * f.ppm), static_cast<int>(hm * f.ppm));
  return f;
}

cv::Point MapFrame::px(const Eigen::Vector2d& p) const {
  return cv::Point(static_cast<int>(std::lround((p.x() - x0) * ppm * 8)),
                   static_cast<int>(std::lround((y1 - p.y()) * ppm * 8)));
}

void draw_drive(const MapFrame& f, const camera::VehicleGeometry& g,
                const std::vector<DrivenPose>& drive, cv::Mat* map) {
  constexpr int kShift = 3;
  if (drive.empty()) return;
  auto footprint = [&](const geometry::SE2& p, const cv::Scalar& col, int width) {
    const double fr = g.wheelbase + g.front_overhang, r = -g.rear_overhang, w = g.width / 2;
    std::vector<cv::Point> poly{f.px(p * Eigen::Vector2d(fr, w)), f.px(p * Eigen::Vector2d(r, w)),
                                f.px(p * Eigen::Vector2d(r, -w)),
                                f.px(p * Eigen::Vector2d(fr, -w))};
    cv::polylines(*map, poly, true, col, width, cv::LINE_AA, kShift);
  };
  // Footprints at every gear change and about every vehicle length, under the path.
  double since = 0;
  for (size_t i = 1; i < drive.size(); ++i) {
    since += (drive[i].pose.translation() - drive[i - 1].pose.translation()).norm();
    const bool flip = drive[i].speed * drive[i - 1].speed < 0;
    if (since > 1.5 * g.length || flip) {
      footprint(drive[i].pose, cv::Scalar(200, 200, 200), 1);
      since = 0;
    }
  }
  for (size_t i = 1; i < drive.size(); ++i) {
    const bool reverse =
        drive[i].speed < -1e-6 || (drive[i].speed <= 1e-6 && drive[i - 1].speed < 0);
    cv::line(*map, f.px(drive[i - 1].pose.translation()), f.px(drive[i].pose.translation()),
             reverse ? cv::Scalar(60, 60, 255) : cv::Scalar(80, 230, 80), 2, cv::LINE_AA, kShift);
  }
  footprint(drive.front().pose, cv::Scalar(255, 255, 255), 1);
  footprint(drive.back().pose, cv::Scalar(0, 255, 255), 2);
}

cv::Mat draw_map(const World& world, double ppm) {
  const Scenario& s = world.scenario;
  const MapFrame frame = map_frame(world, ppm);
  const double x0 = frame.x0, y1 = frame.y1;
  ppm = frame.ppm;
  const int W = frame.size.width, H = frame.size.height;
  auto px = [&](const Eigen::Vector2d& p) { return frame.px(p); };
  constexpr int kShift = 3;
  // Floor from the baked texture (lit), at about the map's resolution.
  FloorTexture floor(world);
  cv::Mat img(H, W, CV_8UC3);
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      Eigen::Vector3f a;
      float irr;
      floor.sample(static_cast<float>(x0 + (u + 0.5) / ppm),
                   static_cast<float>(y1 - (v + 0.5) / ppm), static_cast<float>(1.0 / ppm), &a,
                   &irr);
      const Eigen::Vector3f c = a * (irr * 0.8f);
      auto g = [](float x) {
        return cv::saturate_cast<uchar>(255 * std::pow(std::min(1.0f, x), 1 / 2.2f));
      };
      img.at<cv::Vec3b>(v, u) = cv::Vec3b(g(c.z()), g(c.y()), g(c.x()));
    }
  }
  auto bgr = [](const Eigen::Vector3f& lin) {
    auto g = [](float x) { return 255 * std::pow(std::min(1.0f, x), 1 / 2.2f); };
    return cv::Scalar(g(lin.z()), g(lin.y()), g(lin.x()));
  };
  for (const PaintPiece& p : world.pieces) {
    std::vector<cv::Point> poly;
    for (const auto& c : p.outline) poly.push_back(px(c));
    cv::fillConvexPoly(img, poly, bgr(p.color * (1 - 0.5f * p.wear)), cv::LINE_AA, kShift);
  }
  for (const io::GtBay& b : world.gt.bays) {
    std::vector<cv::Point> poly;
    for (const auto& c : b.corners) poly.push_back(px(c));
    if (b.occupied) {
      cv::Mat overlay = img.clone();
      cv::fillConvexPoly(overlay, poly, cv::Scalar(60, 60, 220), cv::LINE_AA, kShift);
      cv::addWeighted(overlay, 0.25, img, 0.75, 0, img);
    }
    cv::polylines(img, poly, true, cv::Scalar(0, 200, 255), 1, cv::LINE_AA, kShift);
    const Eigen::Vector2d c = (b.corners[0] + b.corners[1] + b.corners[2] + b.corners[3]) / 4;
    cv::putText(img, std::to_string(b.id), px(c) / 8 - cv::Point(6, -4), cv::FONT_HERSHEY_SIMPLEX,
                0.35, cv::Scalar(0, 200, 255), 1, cv::LINE_AA);
  }
  for (const Box& b : world.boxes) {
    const Eigen::Vector2d u(b.c, b.s), n(-b.s, b.c);
    std::vector<cv::Point> poly;
    for (int i = 0; i < 4; ++i) {
      poly.push_back(px(b.center + u * b.half.x() * ((i == 0 || i == 3) ? 1 : -1) +
                        n * b.half.y() * (i < 2 ? 1 : -1)));
    }
    const Eigen::Vector3f col =
        b.kind == BoxKind::kCarGlass ? Eigen::Vector3f(0.05f, 0.08f, 0.12f) : b.color;
    cv::fillConvexPoly(img, poly, bgr(col), cv::LINE_AA, kShift);
    cv::polylines(img, poly, true, cv::Scalar(30, 30, 30), 1, cv::LINE_AA, kShift);
  }
  // Route with direction ticks.
  const auto& wp = s.route.waypoints;
  for (size_t i = 0; i < wp.size(); ++i) {
    const Eigen::Vector2d a = wp[i], b = wp[(i + 1) % wp.size()];
    cv::line(img, px(a), px(b), cv::Scalar(255, 200, 0), 2, cv::LINE_AA, kShift);
    const Eigen::Vector2d mid = (a + b) / 2, d = (b - a).normalized(), n(-d.y(), d.x());
    const double k = 0.15 * s.car_size.y() * 2;
    cv::line(img, px(mid), px(mid - d * k + n * k * 0.6), cv::Scalar(255, 200, 0), 2, cv::LINE_AA,
             kShift);
    cv::line(img, px(mid), px(mid - d * k - n * k * 0.6), cv::Scalar(255, 200, 0), 2, cv::LINE_AA,
             kShift);
  }
  for (const io::GtArrow& a : world.gt.arrows) {
    cv::circle(img, px(a.position), static_cast<int>(0.5 * a.length * ppm * 8),
               cv::Scalar(0, 255, 0), 1, cv::LINE_AA, kShift);
    cv::putText(img, a.direction, px(a.position) / 8 + cv::Point(6, -6), cv::FONT_HERSHEY_SIMPLEX,
                0.4, cv::Scalar(0, 255, 0), 1, cv::LINE_AA);
  }
  if (world.gt.scale_line) {
    cv::line(img, px(world.gt.scale_line->start), px(world.gt.scale_line->end),
             cv::Scalar(255, 0, 255), 2, cv::LINE_AA, kShift);
    cv::putText(img, "scale", px(world.gt.scale_line->end) / 8 + cv::Point(4, 0),
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(255, 0, 255), 1, cv::LINE_AA);
  }
  auto pose_mark = [&](const Eigen::Vector3d& p, const cv::Scalar& col, const char* label) {
    const Eigen::Vector2d c(p.x(), p.y()), d(std::cos(p.z()), std::sin(p.z()));
    const double k = s.car_size.y();
    cv::arrowedLine(img, px(c), px(c + d * k), col, 2, cv::LINE_AA, kShift, 0.3);
    cv::putText(img, label, px(c) / 8 + cv::Point(5, 12), cv::FONT_HERSHEY_SIMPLEX, 0.45, col, 1,
                cv::LINE_AA);
  };
  pose_mark(s.start, cv::Scalar(0, 0, 255), "start");
  pose_mark(s.dropoff, cv::Scalar(255, 255, 255), "drop-off");
  pose_mark(s.summon, cv::Scalar(255, 128, 255), "summon");
  cv::putText(
      img,
      fmt::format("{} ({} x {} m)", s.name, s.extent[2] - s.extent[0], s.extent[3] - s.extent[1]),
      {8, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return img;
}

}  // namespace valet::sim
