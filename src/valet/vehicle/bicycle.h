#pragma once
// The kinematic bicycle both vehicle backends share (the simulator's car and the minimal one of
// the offline parking evaluation): steering follows the command at a limited rate, speed at a
// limited acceleration, and the rear axle moves on exact arcs, in sub-steps.
#include <functional>
#include <limits>

#include "valet/geometry/se2.h"
#include "valet/vehicle/command.h"

namespace valet::vehicle {

struct BicycleLimits {
  double max_steer = 0.5;       // rad
  double max_steer_rate = 0.8;  // rad/s
  double max_accel = 1.0;       // m/s^2
  double max_decel = 2.0;       // m/s^2 at brake = 1 (and in park)
  double coast_decel = 1.0;     // m/s^2 when slowing down without the brake
  double max_speed = std::numeric_limits<double>::infinity();          // m/s forward
  double max_reverse_speed = std::numeric_limits<double>::infinity();  // m/s
  double substep = 0.01;  // s, longest integration step
};

class Bicycle : public VehicleInterface {
 public:
  // True when the vehicle at this pose would hit something: the step is not taken, the vehicle
  // stops and reports a "collision" fault.
  using CollisionCheck = std::function<bool(const geometry::SE2&)>;

  Bicycle(double wheelbase, const BicycleLimits& limits, const geometry::SE2& start,
          CollisionCheck collides = {});

  void send(const VehicleCommand& command) override { command_ = command; }
  VehicleState state() const override;
  // Advances the model by dt seconds with the command in force.
  void step(double dt);

  const geometry::SE2& pose() const { return pose_; }
  double speed() const { return speed_; }
  double steering() const { return steer_; }
  double time() const { return time_; }
  double odometer() const { return odometer_; }
  int gear_changes() const { return gear_changes_; }  // changes of the direction of travel
  bool collided() const { return collided_; }
  const BicycleLimits& limits() const { return limits_; }

 private:
  double wheelbase_;
  BicycleLimits limits_;
  CollisionCheck collides_;
  VehicleCommand command_;
  geometry::SE2 pose_;
  double speed_ = 0, steer_ = 0, time_ = 0, odometer_ = 0;
  int last_dir_ = 0, gear_changes_ = 0;
  bool collided_ = false;
};

}  // namespace valet::vehicle
