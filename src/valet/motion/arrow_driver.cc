#include "valet/motion/arrow_driver.h"

#include <algorithm>
#include <cmath>

namespace valet::motion {

ArrowDriver::ArrowDriver(const camera::VehicleGeometry& g, ArrowDriverConfig config)
    : g_(g), cfg_(config) {}

ArrowDriver::Output ArrowDriver::update(double heading, ArrowCommand arrow) {
  Output out;
  if (!have_ref_) {
    ref_heading_ = last_heading_ = heading;
    have_ref_ = true;
  }
  if (state_ == State::kStraight && arrow != ArrowCommand::kNone) {
    state_ = arrow == ArrowCommand::kLeft ? State::kTurningLeft : State::kTurningRight;
    turned_ = 0.0;
  }
  if (state_ != State::kStraight) {
    // Integrate the heading change so a turn across +-pi is measured correctly.
    turned_ += geometry::wrap_angle(heading - last_heading_);
    last_heading_ = heading;
    const double sgn = state_ == State::kTurningLeft ? 1.0 : -1.0;
    if (sgn * turned_ >= cfg_.turn_angle) {
      // Hold the heading the turn was meant to reach, not the slightly overshot one.
      ref_heading_ = geometry::wrap_angle(ref_heading_ + sgn * cfg_.turn_angle);
      state_ = State::kStraight;
      ++turns_;
    } else {
      out.steering = sgn * cfg_.steer_fraction * g_.max_steer;
      out.speed = cfg_.turn_speed;
      out.arrows_enabled = false;
      return out;
    }
  }
  last_heading_ = heading;
  const double err = geometry::wrap_angle(ref_heading_ - heading);
  out.steering = std::clamp(cfg_.heading_gain * err, -g_.max_steer, g_.max_steer);
  out.speed = cfg_.speed;
  out.arrows_enabled = true;
  return out;
}

}  // namespace valet::motion
