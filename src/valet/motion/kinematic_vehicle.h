#pragma once
// A minimal kinematic bicycle behind the vehicle interface, for tests and the offline evaluation:
// steering follows the command at a limited rate, speed at a limited acceleration, and the rear
// axle moves on exact arcs. The simulator (src/valet/sim) is the full backend.
#include "valet/camera/rig.h"
#include "valet/motion/path.h"
#include "valet/vehicle/command.h"

namespace valet::motion {

struct KinematicConfig {
  double max_steer_rate = 1.0;  // rad/s
  double accel = 1.0;           // m/s^2
  double brake_decel = 3.0;     // m/s^2 at brake 1
  double steer_noise = 0.0;     // unused placeholder for a biased actuator: added offset, rad
};

class KinematicVehicle : public vehicle::VehicleInterface {
 public:
  KinematicVehicle(const camera::VehicleGeometry& g, const SE2& start, KinematicConfig c = {});
  void send(const vehicle::VehicleCommand& command) override { cmd_ = command; }
  vehicle::VehicleState state() const override;
  // Advances time by dt with the command in force.
  void step(double dt);
  const SE2& pose() const { return pose_; }
  double speed() const { return speed_; }
  double steering() const { return steer_; }
  int gear_changes() const { return gear_changes_; }
  double time() const { return t_; }

 private:
  camera::VehicleGeometry g_;
  KinematicConfig c_;
  vehicle::VehicleCommand cmd_;
  SE2 pose_;
  double speed_ = 0, steer_ = 0, t_ = 0, odo_ = 0;
  int last_dir_ = 0, gear_changes_ = 0;
};

// DriveCommand → VehicleCommand (gear from the direction; brake as given).
vehicle::VehicleCommand to_vehicle_command(const DriveCommand& d, double timestamp);

}  // namespace valet::motion
