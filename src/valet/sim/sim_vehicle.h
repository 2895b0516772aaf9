#pragma once
// The simulated vehicle: a kinematic bicycle model behind the vehicle-command interface, with
// steering-rate and acceleration limits, forward and reverse, and a footprint collision check.
#include <Eigen/Core>
#include <array>
#include <vector>

#include "valet/camera/rig.h"
#include "valet/geometry/se2.h"
#include "valet/vehicle/command.h"

namespace valet::sim {

struct VehicleLimits {
  double max_steer = 0.5;          // rad (rig's max_steer when built from a rig)
  double max_steer_rate = 0.8;     // rad/s
  double max_accel = 1.0;          // m/s^2
  double max_decel = 2.0;          // m/s^2 at brake = 1
  double max_speed = 3.0;          // m/s forward
  double max_reverse_speed = 1.0;  // m/s
};

// Limits scaled to a rig: small vehicles are slower.
VehicleLimits limits_for(const camera::VehicleGeometry& g);

using Obstacle = std::array<Eigen::Vector2d, 4>;  // convex quadrilateral, any winding

// True when two convex polygons overlap (separating axis test).
bool polygons_overlap(const Eigen::Vector2d* a, int na, const Eigen::Vector2d* b, int nb);

class SimVehicle final : public vehicle::VehicleInterface {
 public:
  SimVehicle(const camera::VehicleGeometry& geometry, const VehicleLimits& limits,
             const geometry::SE2& start, std::vector<Obstacle> obstacles = {});

  void send(const vehicle::VehicleCommand& command) override;
  vehicle::VehicleState state() const override;

  // Advances the model by dt seconds (internally in steps of at most 10 ms). A step that would
  // overlap an obstacle is not taken: the vehicle stops and reports a "collision" fault.
  void step(double dt);
  // Footprint corners in the world at `pose`.
  std::array<Eigen::Vector2d, 4> footprint(const geometry::SE2& pose) const;
  bool collides(const geometry::SE2& pose) const;

  const geometry::SE2& pose() const { return pose_; }
  double speed() const { return speed_; }
  double steering() const { return steer_; }
  double time() const { return time_; }
  const VehicleLimits& limits() const { return limits_; }
  const camera::VehicleGeometry& geometry() const { return geometry_; }

 private:
  camera::VehicleGeometry geometry_;
  VehicleLimits limits_;
  std::vector<Obstacle> obstacles_;
  vehicle::VehicleCommand command_;
  geometry::SE2 pose_;
  double speed_ = 0, steer_ = 0, time_ = 0, odometer_ = 0;
  bool collided_ = false;
};

// Pure pursuit along a closed loop of waypoints; keeps its progress so it never skips ahead.
class RouteFollower {
 public:
  RouteFollower(std::vector<Eigen::Vector2d> loop, double lookahead, double cruise_speed);
  // Command for the vehicle at `pose` (rear-axle origin) with the given wheelbase and steer limit.
  vehicle::VehicleCommand command(const geometry::SE2& pose, double wheelbase, double max_steer,
                                  double timestamp);
  double loop_length() const { return total_; }
  // Distance travelled along the loop since the start (grows past loop_length on later laps).
  double progress() const { return progress_ - start_s_; }
  // Point on the loop at arc length s (wraps).
  Eigen::Vector2d point_at(double s) const;

 private:
  double project(const Eigen::Vector2d& p, double near_s, double window) const;
  std::vector<Eigen::Vector2d> pts_;
  std::vector<double> cum_;
  double total_ = 0, lookahead_ = 1, cruise_ = 1;
  double progress_ = 0, start_s_ = 0;
  bool started_ = false;
};

}  // namespace valet::sim
