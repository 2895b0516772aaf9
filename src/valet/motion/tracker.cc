#include "valet/motion/tracker.h"

#include <algorithm>
#include <cmath>

namespace valet::motion {

PathTracker::PathTracker(const camera::VehicleGeometry& g, Path path, TrackerConfig config)
    : g_(g), path_(normalize(path)), cfg_(config) {
  if (cfg_.lookahead_min <= 0) cfg_.lookahead_min = 0.5 * g.wheelbase;
  done_ = path_.empty();
}

SE2 PathTracker::point_at(double s) const {
  const auto& pts = path_.segments[seg_].points;
  const double len = pts.back().s;
  if (s >= len) {
    const SE2& e = pts.back().pose;
    return arc_step(e, (s - len) * sign(path_.segments[seg_].direction), 0.0);
  }
  auto it = std::upper_bound(pts.begin(), pts.end(), s,
                             [](double v, const PathPoint& p) { return v < p.s; });
  const size_t i = std::max<size_t>(1, it - pts.begin()) - 1;
  return arc_step(pts[i].pose, (s - pts[i].s) * sign(path_.segments[seg_].direction),
                  pts[std::min(i + 1, pts.size() - 1)].kappa);
}

DriveCommand PathTracker::update(const SE2& pose, double speed, double steering, double dt) {
  DriveCommand cmd;
  cmd.brake = 1.0;
  if (done_) return cmd;
  const PathSegment* seg = &path_.segments[seg_];
  const double dsgn = sign(seg->direction);
  cmd.direction = seg->direction;

  // Progress: the nearest point, searched forward from the last one (paths may cross).
  const auto& pts = seg->points;
  const Eigen::Vector2d p = pose.translation();
  size_t best = idx_;
  double best_d = (pts[idx_].pose.translation() - p).squaredNorm();
  for (size_t i = idx_ + 1; i < pts.size(); ++i) {
    const double d = (pts[i].pose.translation() - p).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = i;
    }
    if (pts[i].s - pts[idx_].s > 4.0 * cfg_.lookahead_min + 1.0) break;
  }
  idx_ = best;
  // Refine within the neighbouring piece by projection on the local tangent.
  const SE2& bp = pts[idx_].pose;
  const Eigen::Vector2d tan = dsgn * Eigen::Vector2d(std::cos(bp.theta()), std::sin(bp.theta()));
  const double s_here = pts[idx_].s + tan.dot(p - bp.translation());
  cte_ = tan.x() * (p - bp.translation()).y() - tan.y() * (p - bp.translation()).x();

  // Remaining distance: along the end pose's travel direction once near the end.
  const SE2& end = pts.back().pose;
  const Eigen::Vector2d end_dir =
      dsgn * Eigen::Vector2d(std::cos(end.theta()), std::sin(end.theta()));
  double rem = seg->length() - s_here;
  if (rem < 2.0 * cfg_.lookahead_min) rem = end_dir.dot(end.translation() - p);

  if (waiting_) {
    // Standing at the start of a segment: brake until still, then turn the wheels.
    const double k0 = pts.size() > 1 ? pts[1].kappa : 0.0;
    const double want =
        std::clamp(std::atan(g_.wheelbase * k0 * cfg_.feedforward), -g_.max_steer, g_.max_steer);
    cmd.steering = want;
    if (std::abs(speed) < cfg_.stop_speed &&
        std::abs(steering - want) < cfg_.cusp_steer_tolerance) {
      waiting_ = false;
    } else {
      last_steer_ = want;
      return cmd;
    }
  }

  if (rem <= cfg_.goal_tolerance) {
    cmd.steering = last_steer_;
    if (seg_ + 1 < static_cast<int>(path_.segments.size())) {
      ++seg_;
      idx_ = 0;
      waiting_ = true;
    } else {
      done_ = true;
    }
    return cmd;  // brake
  }

  double kappa = 0.0;
  if (cfg_.law == TrackingLaw::kPurePursuit) {
    // The circle tangent to the heading through the look-ahead point.
    const double ld = std::max(cfg_.lookahead_min, cfg_.lookahead_time * std::abs(speed));
    const SE2 target = point_at(std::max(s_here, 0.0) + ld);
    const Eigen::Vector2d a = pose.inverse() * target.translation();
    kappa = 2.0 * a.y() / std::max(a.squaredNorm(), 1e-9);
  } else {
    // Rear-wheel feedback: with e the lateral and th the heading error against the nearest
    // point, V = ke e^2 / 2 + th^2 / 2 decreases in either direction of travel.
    const double sr = std::clamp(s_here, 0.0, seg->length());
    const SE2 ref = point_at(sr);
    // Curvature fed forward from a little ahead: the wheels need time to get there.
    const double preview = sr + std::abs(speed) * cfg_.steer_preview;
    size_t j = idx_;
    while (j + 1 < pts.size() && pts[j].s < preview) ++j;
    const double kr = pts[std::min(j + (pts[j].s < preview ? 1 : 0), pts.size() - 1)].kappa;
    const Eigen::Vector2d d = p - ref.translation();
    const double e = -std::sin(ref.theta()) * d.x() + std::cos(ref.theta()) * d.y();
    const double th = geometry::wrap_angle(pose.theta() - ref.theta());
    const double dist = cfg_.feedback_distance > 0 ? cfg_.feedback_distance : 1.0 * g_.wheelbase;
    const double ke = 1.0 / (dist * dist), kth = 2.0 / dist;
    const double sinc = std::abs(th) < 1e-6 ? 1.0 : std::sin(th) / th;
    const double den = std::max(0.2, 1.0 - kr * e);
    kappa = kr * std::cos(th) / den - ke * sinc * e - kth * dsgn * th;
  }
  double steer = std::clamp(std::atan(g_.wheelbase * kappa), -g_.max_steer, g_.max_steer);
  if (cfg_.max_steer_rate > 0) {
    const double m = cfg_.max_steer_rate * dt;
    steer = last_steer_ + std::clamp(steer - last_steer_, -m, m);
  }
  last_steer_ = steer;
  cmd.steering = steer;

  const double k_path = std::abs(pts[std::min(idx_ + 1, pts.size() - 1)].kappa);
  double v = seg_ + 1 == static_cast<int>(path_.segments.size())
                 ? std::min(cfg_.max_speed, cfg_.final_speed)
                 : cfg_.max_speed;
  if (k_path > 1e-6) v = std::min(v, std::sqrt(cfg_.curve_lateral_accel / k_path));
  v = std::min(v,
               std::sqrt(cfg_.min_speed * cfg_.min_speed + 2.0 * cfg_.decel * std::max(rem, 0.0)));
  cmd.speed = std::max(v, cfg_.min_speed);
  cmd.brake = 0.0;
  return cmd;
}

}  // namespace valet::motion
