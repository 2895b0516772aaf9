#pragma once
// The simulated vehicle: a kinematic bicycle model behind the vehicle-command interface, with
// steering-rate and acceleration limits, forward and reverse, and a footprint collision check.
#include <Eigen/Core>
#include <array>
#include <vector>

#include "valet/camera/rig.h"
#include "valet/geometry/se2.h"
#include "valet/vehicle/bicycle.h"
#include "valet/vehicle/command.h"

namespace valet::sim {

// The vehicle's limits: the shared bicycle model's (valet/vehicle/bicycle.h).
using VehicleLimits = vehicle::BicycleLimits;

// Limits scaled to a rig: small vehicles are slower.
VehicleLimits limits_for(const camera::VehicleGeometry& g);

using Obstacle = std::array<Eigen::Vector2d, 4>;  // convex quadrilateral, any winding

// True when two convex polygons overlap (separating axis test).
bool polygons_overlap(const Eigen::Vector2d* a, int na, const Eigen::Vector2d* b, int nb);

class SimVehicle final : public vehicle::Bicycle {
 public:
  SimVehicle(const camera::VehicleGeometry& geometry, const VehicleLimits& limits,
             const geometry::SE2& start, std::vector<Obstacle> obstacles = {});
  SimVehicle(const SimVehicle&) = delete;
  SimVehicle& operator=(const SimVehicle&) = delete;

  // Footprint corners in the world at `pose`.
  std::array<Eigen::Vector2d, 4> footprint(const geometry::SE2& pose) const;
  bool collides(const geometry::SE2& pose) const;
  const camera::VehicleGeometry& geometry() const { return geometry_; }

 private:
  camera::VehicleGeometry geometry_;
  std::vector<Obstacle> obstacles_;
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
