#pragma once
// A minimal kinematic bicycle behind the vehicle interface, for tests and the offline evaluation:
// the shared model (valet/vehicle/bicycle.h) integrated once per control step, with no obstacles
// and no speed limits. The simulator (src/valet/sim) is the full backend.
#include "valet/camera/rig.h"
#include "valet/motion/path.h"
#include "valet/vehicle/bicycle.h"
#include "valet/vehicle/command.h"

namespace valet::motion {

struct KinematicConfig {
  double max_steer_rate = 1.0;  // rad/s
  double accel = 1.0;           // m/s^2, also when slowing down without the brake
  double brake_decel = 3.0;     // m/s^2 at brake 1
};

class KinematicVehicle : public vehicle::Bicycle {
 public:
  KinematicVehicle(const camera::VehicleGeometry& g, const SE2& start, KinematicConfig c = {});
};

// DriveCommand → VehicleCommand (gear from the direction; brake as given).
vehicle::VehicleCommand to_vehicle_command(const DriveCommand& d, double timestamp);

}  // namespace valet::motion
