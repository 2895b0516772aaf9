#include "valet/vehicle/bicycle.h"

#include <algorithm>
#include <cmath>

namespace valet::vehicle {

Bicycle::Bicycle(double wheelbase, const BicycleLimits& limits, const geometry::SE2& start,
                 CollisionCheck collides)
    : wheelbase_(wheelbase), limits_(limits), collides_(std::move(collides)), pose_(start) {}

VehicleState Bicycle::state() const {
  VehicleState s;
  s.timestamp = time_;
  s.speed = speed_;
  s.steering = steer_;
  s.gear = command_.gear;
  s.odometer = odometer_;
  s.fault = collided_;
  if (collided_) s.fault_reason = "collision";
  s.has_pose = true;
  s.pose = pose_;
  return s;
}

void Bicycle::step(double dt) {
  while (dt > 1e-12) {
    const double h = std::min(dt, limits_.substep > 0 ? limits_.substep : dt);
    dt -= h;
    time_ += h;
    const double target = std::clamp(command_.steering, -limits_.max_steer, limits_.max_steer);
    steer_ += std::clamp(target - steer_, -limits_.max_steer_rate * h, limits_.max_steer_rate * h);
    // Speed: towards the gear's signed target, braking harder when asked to.
    double want = 0.0;
    if (command_.gear == Gear::kForward) want = std::min(command_.speed, limits_.max_speed);
    if (command_.gear == Gear::kReverse) {
      want = -std::min(command_.speed, limits_.max_reverse_speed);
    }
    if (command_.gear == Gear::kNeutral) want = speed_ * std::exp(-0.2 * h);
    double rate = limits_.max_accel;
    const double brake = std::clamp(command_.brake, 0.0, 1.0);
    if (command_.gear == Gear::kPark) {
      want = 0;
      rate = limits_.max_decel;
    } else if (brake > 0) {
      want = 0;
      rate = std::max(1e-3, brake * limits_.max_decel);
    } else if (std::abs(want) < std::abs(speed_) || want * speed_ < 0) {
      rate = limits_.coast_decel;
    }
    const double v0 = speed_;
    speed_ += std::clamp(want - speed_, -rate * h, rate * h);
    if (collided_) {
      speed_ = 0;
      continue;
    }
    // Exact for constant acceleration and steering over the sub-step: an arc of this length.
    const double ds = 0.5 * (v0 + speed_) * h;
    if (std::abs(ds) < 1e-15) continue;
    const geometry::SE2 next =
        pose_ * geometry::SE2::exp(Eigen::Vector3d(ds, 0, ds * std::tan(steer_) / wheelbase_));
    if (collides_ && collides_(next)) {
      collided_ = true;
      speed_ = 0;
      continue;
    }
    pose_ = next;
    odometer_ += std::abs(ds);
    if (std::abs(ds) > 5e-5 * h) {  // moving at more than 0.05 mm/s
      const int dir = ds > 0 ? 1 : -1;
      if (last_dir_ != 0 && dir != last_dir_) ++gear_changes_;
      last_dir_ = dir;
    }
  }
}

}  // namespace valet::vehicle
