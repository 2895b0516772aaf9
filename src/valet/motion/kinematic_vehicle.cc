#include "valet/motion/kinematic_vehicle.h"

#include <limits>

namespace valet::motion {
namespace {

vehicle::BicycleLimits kinematic_limits(const camera::VehicleGeometry& g,
                                        const KinematicConfig& c) {
  vehicle::BicycleLimits l;
  l.max_steer = g.max_steer;
  l.max_steer_rate = c.max_steer_rate;
  l.max_accel = c.accel;
  l.coast_decel = c.accel;
  l.max_decel = c.brake_decel;
  l.substep = std::numeric_limits<double>::infinity();  // one step per control period
  return l;
}

}  // namespace

KinematicVehicle::KinematicVehicle(const camera::VehicleGeometry& g, const SE2& start,
                                   KinematicConfig c)
    : vehicle::Bicycle(g.wheelbase, kinematic_limits(g, c), start) {}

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
