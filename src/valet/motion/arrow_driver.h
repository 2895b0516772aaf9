#pragma once
// Driving before loop closure (the paper's first stage): straight ahead by default; a confirmed
// floor-arrow command (perception applies the 10-frame rule) starts a 90-degree turn at full
// lock, and arrow detection is suspended until the turn is complete.
#include "valet/camera/rig.h"
#include "valet/motion/path.h"

namespace valet::motion {

enum class ArrowCommand { kNone, kLeft, kRight };

struct ArrowDriverConfig {
  double speed = 0.5;       // m/s
  double turn_speed = 0.3;  // m/s while turning
  double turn_angle = M_PI / 2;
  double steer_fraction = 1.0;  // of max_steer during the turn
  double heading_gain = 1.5;    // straight driving: steering per radian of heading error
};

class ArrowDriver {
 public:
  enum class State { kStraight, kTurningLeft, kTurningRight };
  struct Output {
    double steering = 0.0;       // rad, left positive
    double speed = 0.0;          // m/s forward
    bool arrows_enabled = true;  // false while turning: perception should not report arrows
  };

  ArrowDriver(const camera::VehicleGeometry& g, ArrowDriverConfig config = {});
  // `heading` is the vehicle's yaw in any fixed frame (the SLAM map's, projected); `arrow` the
  // confirmed command of this frame. Commands during a turn are ignored.
  Output update(double heading, ArrowCommand arrow);
  State state() const { return state_; }
  int turns() const { return turns_; }

 private:
  camera::VehicleGeometry g_;
  ArrowDriverConfig cfg_;
  State state_ = State::kStraight;
  bool have_ref_ = false;
  double ref_heading_ = 0.0;  // the heading held while straight, and the turn's start
  double turned_ = 0.0, last_heading_ = 0.0;
  int turns_ = 0;
};

}  // namespace valet::motion
