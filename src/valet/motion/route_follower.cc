#include "valet/motion/route_follower.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "valet/geometry/fit.h"

namespace valet::motion {

std::vector<Eigen::Vector2d> project_keyframes(std::vector<Keyframe> keyframes,
                                               MapConvention convention) {
  std::stable_sort(keyframes.begin(), keyframes.end(),
                   [](const Keyframe& a, const Keyframe& b) { return a.id < b.id; });
  std::vector<Eigen::Vector2d> out;
  out.reserve(keyframes.size());
  for (const auto& k : keyframes) {
    const auto& p = k.position;
    // Camera frame: forward z, right x, down y; seen from above, (z, -x) is right-handed.
    out.push_back(convention == MapConvention::kZUp ? Eigen::Vector2d(p.x(), p.y())
                                                    : Eigen::Vector2d(p.z(), -p.x()));
  }
  return out;
}

double mean_spacing(const std::vector<Eigen::Vector2d>& pts) {
  if (pts.size() < 2) return 0.0;
  double sum = 0;
  for (size_t i = 1; i < pts.size(); ++i) sum += (pts[i] - pts[i - 1]).norm();
  return sum / static_cast<double>(pts.size() - 1);
}

double route_turning_radius(const std::vector<Eigen::Vector2d>& pts) {
  double r = std::numeric_limits<double>::infinity();
  for (size_t i = 2; i < pts.size(); ++i) {
    if (auto c = geometry::circle_through(pts[i - 2], pts[i - 1], pts[i])) {
      r = std::min(r, c->radius);
    }
  }
  return r;
}

bool in_unreachable_area(const Eigen::Vector2d& p, double r, double tolerance) {
  if (!std::isfinite(r)) return false;
  const double inner = r - tolerance;
  return (p - Eigen::Vector2d(0, r)).norm() < inner || (p - Eigen::Vector2d(0, -r)).norm() < inner;
}

RouteFollower::RouteFollower(std::vector<Eigen::Vector2d> points, const camera::VehicleGeometry& g,
                             RouteFollowerConfig config)
    : pts_(std::move(points)), g_(g), cfg_(config) {
  arrival_ = mean_spacing(pts_);
  radius_ = route_turning_radius(pts_);
  if (cfg_.clamp_radius_to_vehicle) radius_ = std::max(radius_, g_.min_turning_radius());
  if (!std::isfinite(radius_)) radius_ = g_.min_turning_radius();
  if (cfg_.min_lookahead <= 0) cfg_.min_lookahead = g_.wheelbase;
  finished_ = pts_.empty();
}

Eigen::Vector2d RouteFollower::aim_point(const SE2& pose) const {
  // The target keyframe, or, when it is nearer than the look-ahead, the point that far away on
  // the polyline through the following keyframes (extended straight past the last one).
  const Eigen::Vector2d here = pose.translation();
  Eigen::Vector2d a = pts_[target_];
  if ((a - here).norm() >= cfg_.min_lookahead) return a;
  for (size_t i = target_ + 1; i < pts_.size(); ++i) {
    if ((pts_[i] - here).norm() >= cfg_.min_lookahead) return pts_[i];
  }
  Eigen::Vector2d dir = pts_.size() >= 2
                            ? Eigen::Vector2d(pts_.back() - pts_[pts_.size() - 2])
                            : Eigen::Vector2d(std::cos(pose.theta()), std::sin(pose.theta()));
  if (dir.norm() < 1e-9) dir = Eigen::Vector2d(std::cos(pose.theta()), std::sin(pose.theta()));
  dir.normalize();
  // Solve |last + t dir - here| = lookahead for t >= 0.
  const Eigen::Vector2d d = pts_.back() - here;
  const double b = d.dot(dir), c = d.squaredNorm() - cfg_.min_lookahead * cfg_.min_lookahead;
  const double t = -b + std::sqrt(std::max(0.0, b * b - c));
  return pts_.back() + std::max(0.0, t) * dir;
}

FollowCommand RouteFollower::update(const SE2& pose) {
  FollowCommand cmd;
  const SE2 inv = pose.inverse();
  const int last = cfg_.stop_index >= 0 && cfg_.stop_index < static_cast<int>(pts_.size())
                       ? cfg_.stop_index
                       : static_cast<int>(pts_.size()) - 1;
  // Advance past reached and passed keyframes (the last one only counts once passed, so the
  // vehicle stops on it rather than a spacing short of it).
  while (!finished_) {
    const Eigen::Vector2d p = inv * pts_[target_];
    if (target_ == last && cfg_.stop_at_end) {
      if (p.x() <= 0.0) finished_ = true;
      break;
    }
    if (p.norm() < arrival_ || p.x() < 0.0) {
      if (target_ == last) {
        finished_ = true;
      } else {
        ++target_;
        correcting_ = false;
        corrections_ = 0;
      }
      continue;
    }
    break;
  }
  cmd.target = target_;
  if (finished_) {
    cmd.mode = FollowCommand::Mode::kFinished;
    return cmd;
  }

  const Eigen::Vector2d p = inv * pts_[target_];
  // In the final stop the keyframe is close by and may sit inside the area: no correction then.
  const bool stopping = target_ == last && cfg_.stop_at_end && p.norm() < arrival_;
  if (!correcting_ && !stopping && in_unreachable_area(p, radius_, arrival_)) {
    if (corrections_ >= cfg_.max_corrections && target_ < last) {
      // Reversed for it often enough: on to the next keyframe.
      ++target_;
      corrections_ = 0;
      return update(pose);
    }
    correcting_ = true;
    ++corrections_;
    correct_side_ = p.y() > 0 ? 1 : -1;
  }
  if (correcting_ && !in_unreachable_area(p, radius_ * (1.0 + cfg_.exit_hysteresis), arrival_)) {
    correcting_ = false;
  }
  if (correcting_) {
    // Keyframe on the left: reverse with the wheels turned right, which swings the nose left.
    cmd.mode = FollowCommand::Mode::kCorrecting;
    cmd.direction = Direction::kReverse;
    cmd.steering = -correct_side_ * g_.max_steer;
    cmd.speed = cfg_.reverse_speed;
    return cmd;
  }

  // Pure pursuit: the circle tangent to the heading through the aim point.
  const Eigen::Vector2d a = inv * aim_point(pose);
  const double kappa = 2.0 * a.y() / std::max(a.squaredNorm(), 1e-9);
  cmd.steering = std::clamp(std::atan(g_.wheelbase * kappa), -g_.max_steer, g_.max_steer);
  cmd.direction = Direction::kForward;
  cmd.speed = cfg_.speed;
  if (cfg_.stop_at_end) {
    // Remaining distance: along the keyframes to the last one.
    double rem = p.norm();
    for (int i = target_ + 1; i <= last; ++i) rem += (pts_[i] - pts_[i - 1]).norm();
    if (target_ == last) rem = std::max(0.0, p.x());
    cmd.speed = std::clamp(std::sqrt(2 * cfg_.decel * rem), cfg_.final_speed, cfg_.speed);
  }
  return cmd;
}

}  // namespace valet::motion
