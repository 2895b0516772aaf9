#include "valet/sim/sim_vehicle.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace valet::sim {

VehicleLimits limits_for(const camera::VehicleGeometry& g) {
  VehicleLimits l;
  l.max_steer = g.max_steer > 0 ? g.max_steer : 0.5;
  const double k = std::clamp(g.wheelbase / 2.8, 0.2, 1.5);
  l.max_steer_rate = 0.9;
  l.max_accel = 1.2 * k;
  l.max_decel = 3.0 * k;
  l.max_speed = 8.0 * k;
  l.max_reverse_speed = 2.0 * k;
  l.coast_decel = 0.5 * l.max_decel;
  l.substep = 0.01;
  return l;
}

bool polygons_overlap(const Eigen::Vector2d* a, int na, const Eigen::Vector2d* b, int nb) {
  auto separated = [](const Eigen::Vector2d* p, int np, const Eigen::Vector2d* q, int nq) {
    for (int i = 0; i < np; ++i) {
      const Eigen::Vector2d e = p[(i + 1) % np] - p[i];
      const Eigen::Vector2d n(-e.y(), e.x());
      double pmin = 1e300, pmax = -1e300, qmin = 1e300, qmax = -1e300;
      for (int k = 0; k < np; ++k) {
        const double v = n.dot(p[k]);
        pmin = std::min(pmin, v);
        pmax = std::max(pmax, v);
      }
      for (int k = 0; k < nq; ++k) {
        const double v = n.dot(q[k]);
        qmin = std::min(qmin, v);
        qmax = std::max(qmax, v);
      }
      if (pmax < qmin || qmax < pmin) return true;
    }
    return false;
  };
  return !separated(a, na, b, nb) && !separated(b, nb, a, na);
}

SimVehicle::SimVehicle(const camera::VehicleGeometry& geometry, const VehicleLimits& limits,
                       const geometry::SE2& start, std::vector<Obstacle> obstacles)
    : vehicle::Bicycle(geometry.wheelbase, limits, start,
                       [this](const geometry::SE2& p) { return collides(p); }),
      geometry_(geometry),
      obstacles_(std::move(obstacles)) {}

std::array<Eigen::Vector2d, 4> SimVehicle::footprint(const geometry::SE2& pose) const {
  const double f = geometry_.wheelbase + geometry_.front_overhang, r = -geometry_.rear_overhang;
  const double w = geometry_.width / 2;
  return {pose * Eigen::Vector2d(f, w), pose * Eigen::Vector2d(r, w), pose * Eigen::Vector2d(r, -w),
          pose * Eigen::Vector2d(f, -w)};
}

bool SimVehicle::collides(const geometry::SE2& pose) const {
  const auto fp = footprint(pose);
  for (const Obstacle& o : obstacles_) {
    if (polygons_overlap(fp.data(), 4, o.data(), 4)) return true;
  }
  return false;
}

RouteFollower::RouteFollower(std::vector<Eigen::Vector2d> loop, double lookahead,
                             double cruise_speed)
    : pts_(std::move(loop)), lookahead_(lookahead), cruise_(cruise_speed) {
  cum_.push_back(0);
  for (size_t i = 0; i < pts_.size(); ++i) {
    total_ += (pts_[(i + 1) % pts_.size()] - pts_[i]).norm();
    cum_.push_back(total_);
  }
}

Eigen::Vector2d RouteFollower::point_at(double s) const {
  s = std::fmod(s, total_);
  if (s < 0) s += total_;
  const size_t i = std::min<size_t>(
      pts_.size() - 1, std::upper_bound(cum_.begin(), cum_.end(), s) - cum_.begin() - 1);
  const Eigen::Vector2d a = pts_[i], b = pts_[(i + 1) % pts_.size()];
  const double l = cum_[i + 1] - cum_[i];
  return l > 0 ? Eigen::Vector2d(a + (b - a) * ((s - cum_[i]) / l)) : a;
}

// Arc length of the loop point closest to p within [near_s - window, near_s + window]
// (window <= 0: the whole loop); returned unwrapped, near near_s.
double RouteFollower::project(const Eigen::Vector2d& p, double near_s, double window) const {
  double best = std::numeric_limits<double>::max(), best_s = near_s;
  const int n = static_cast<int>(pts_.size());
  const double base = std::floor(near_s / total_) * total_;
  for (int lap = -1; lap <= 1; ++lap) {
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d a = pts_[i], b = pts_[(i + 1) % n];
      const double l = cum_[i + 1] - cum_[i];
      if (l <= 0) continue;
      const double u = std::clamp((p - a).dot(b - a) / (l * l), 0.0, 1.0);
      const double s = base + lap * total_ + cum_[i] + u * l;
      if (window > 0 && std::abs(s - near_s) > window) continue;
      const double d = (a + (b - a) * u - p).squaredNorm();
      if (d < best) {
        best = d;
        best_s = s;
      }
    }
  }
  return best_s;
}

vehicle::VehicleCommand RouteFollower::command(const geometry::SE2& pose, double wheelbase,
                                               double max_steer, double timestamp) {
  const Eigen::Vector2d p = pose.translation();
  if (!started_) {
    progress_ = project(p, 0, -1);
    if (progress_ < 0) progress_ += total_;
    started_ = true;
    start_s_ = progress_;
  } else {
    progress_ = std::max(progress_, project(p, progress_, 2 * lookahead_));
  }
  // Look further ahead in the vehicle frame until the target is in front of the rear axle.
  const Eigen::Vector2d target = pose.inverse() * point_at(progress_ + lookahead_);
  const double alpha = std::atan2(target.y(), target.x());
  const double ld = std::max(1e-3, target.norm());
  const double steer =
      std::clamp(std::atan2(2.0 * wheelbase * std::sin(alpha), ld), -max_steer, max_steer);
  vehicle::VehicleCommand cmd;
  cmd.gear = vehicle::Gear::kForward;
  cmd.steering = steer;
  cmd.speed = cruise_ * std::clamp(1.0 - 0.5 * std::abs(steer) / max_steer, 0.4, 1.0);
  cmd.timestamp = timestamp;
  return cmd;
}

}  // namespace valet::sim
