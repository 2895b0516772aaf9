#include "valet/motion/kinematic_vehicle.h"

#include <algorithm>
#include <cmath>

namespace valet::motion {

KinematicVehicle::KinematicVehicle(const camera::VehicleGeometry& g, const SE2& start,
                                   KinematicConfig c)
    : g_(g), c_(c), pose_(start) {}

vehicle::VehicleState KinematicVehicle::state() const {
  vehicle::VehicleState s;
  s.timestamp = t_;
  s.speed = speed_;
  s.steering = steer_;
  s.gear = cmd_.gear;
  s.odometer = odo_;
  s.has_pose = true;
  s.pose = pose_;
  return s;
}

void KinematicVehicle::step(double dt) {
  const double target_steer = std::clamp(cmd_.steering, -g_.max_steer, g_.max_steer);
  steer_ += std::clamp(target_steer - steer_, -c_.max_steer_rate * dt, c_.max_steer_rate * dt);
  double target = 0.0;
  if (cmd_.brake <= 0.0) {
    if (cmd_.gear == vehicle::Gear::kForward) target = cmd_.speed;
    if (cmd_.gear == vehicle::Gear::kReverse) target = -cmd_.speed;
  }
  const double a = cmd_.brake > 0.0 ? c_.brake_decel * std::min(1.0, cmd_.brake) : c_.accel;
  const double v0 = speed_;
  speed_ += std::clamp(target - speed_, -a * dt, a * dt);
  const double ds = 0.5 * (v0 + speed_) * dt;
  pose_ = arc_step(pose_, ds, std::tan(steer_ + c_.steer_noise) / g_.wheelbase);
  odo_ += std::abs(ds);
  t_ += dt;
  if (std::abs(ds) > 1e-6) {
    const int dir = ds > 0 ? 1 : -1;
    if (last_dir_ != 0 && dir != last_dir_) ++gear_changes_;
    last_dir_ = dir;
  }
}

vehicle::VehicleCommand to_vehicle_command(const DriveCommand& d, double timestamp) {
  vehicle::VehicleCommand c;
  c.steering = d.steering;
  c.speed = d.speed;
  c.gear = d.direction == Direction::kForward ? vehicle::Gear::kForward : vehicle::Gear::kReverse;
  c.brake = d.brake;
  c.timestamp = timestamp;
  return c;
}

}  // namespace valet::motion
