#pragma once
// The vehicle-command interface: what motion control sends and what it reads back. The
// simulator is one backend; the serial link to the car's board is another.
#include <string>

#include "valet/geometry/se2.h"

namespace valet::vehicle {

enum class Gear { kPark, kReverse, kNeutral, kForward };

// "park", "reverse", "neutral", "forward".
std::string gear_name(Gear g);
// Inverse of gear_name; returns false for unknown names.
bool parse_gear(const std::string& name, Gear* gear);

struct VehicleCommand {
  double steering = 0.0;  // road-wheel angle of the virtual centre wheel, rad, left positive
  double speed = 0.0;     // target speed magnitude, m/s (direction comes from the gear)
  Gear gear = Gear::kPark;
  double brake = 0.0;      // 0..1, 1 is the strongest braking the vehicle allows
  double timestamp = 0.0;  // s, the sender's clock
};

struct VehicleState {
  double timestamp = 0.0;  // s
  double speed = 0.0;      // signed, m/s (negative when reversing)
  double steering = 0.0;   // measured road-wheel angle, rad
  Gear gear = Gear::kPark;
  double odometer = 0.0;  // distance driven, m (always increasing)
  bool fault = false;     // e.g. a collision in the simulator, a link timeout on the car
  std::string fault_reason;
  // Ground-truth pose on the world ground plane; only a simulator knows it.
  bool has_pose = false;
  geometry::SE2 pose;
};

class VehicleInterface {
 public:
  virtual ~VehicleInterface() = default;
  // Hands a command to the vehicle; it stays in force until the next one.
  virtual void send(const VehicleCommand& command) = 0;
  // The latest state the vehicle reported.
  virtual VehicleState state() const = 0;
};

}  // namespace valet::vehicle
