#include "valet/motion/parking_routine.h"

#include <algorithm>
#include <cmath>

namespace valet::motion {

RoutineGeometry routine_geometry(const camera::VehicleGeometry& g, double steer_fraction) {
  RoutineGeometry r;
  r.turn_radius = g.wheelbase / std::tan(steer_fraction * g.max_steer);
  r.forward_distance = M_PI * r.turn_radius / 3.0;
  r.start_offset = (std::sqrt(3.0) - 1.0) * r.turn_radius;
  return r;
}

ParkingRoutine::ParkingRoutine(const camera::VehicleGeometry& g, Side bay_side, double left_ref,
                               double right_ref, RoutineConfig config)
    : g_(g), side_(bay_side), left_ref_(left_ref), right_ref_(right_ref), cfg_(config) {
  geo_ = routine_geometry(g, cfg_.steer_fraction);
  steer_ = cfg_.steer_fraction * g.max_steer;
  if (cfg_.max_straight_reverse <= 0) cfg_.max_straight_reverse = 3.0 * g.length;
}

bool ParkingRoutine::slopes_match(const RoutineInputs& in, double lead) {
  // Mean difference over the cameras that see a line; a sign change between two frames counts as
  // equality too, since at speed the exact value falls between frames.
  double sum = 0;
  int n = 0;
  if (in.left_slope) {
    sum += geometry::wrap_angle(*in.left_slope - left_ref_);
    ++n;
  }
  if (in.right_slope) {
    sum += geometry::wrap_angle(*in.right_slope - right_ref_);
    ++n;
  }
  if (n == 0) return false;
  const double diff = sum / n;
  const bool crossed = last_diff_ && ((*last_diff_ > 0) != (diff > 0));
  last_diff_ = diff;
  return std::abs(diff) < cfg_.slope_tolerance + lead || crossed;
}

DriveCommand ParkingRoutine::update(const RoutineInputs& in) {
  DriveCommand cmd;
  const double s = static_cast<double>(static_cast<int>(side_));  // +1 bay on the left
  const bool standing = std::abs(in.speed) < cfg_.stop_speed;
  switch (step_) {
    case Step::kSteerAway: {
      cmd.steering = -s * steer_;
      cmd.brake = 1.0;
      if (standing && std::abs(in.steering - cmd.steering) < cfg_.steer_tolerance) {
        step_ = Step::kForward;
        destination_ = arc_step(in.pose, geo_.forward_distance, -s / geo_.turn_radius);
        cmd.brake = 0.0;
        cmd.speed = cfg_.forward_speed;
      }
      return cmd;
    }
    case Step::kForward: {
      cmd.steering = -s * steer_;
      const Eigen::Vector2d d = in.pose.inverse() * destination_.translation();
      if (d.x() <= 0.0) {
        step_ = Step::kReverseTurn;
        settling_ = true;
        cmd.brake = 1.0;
        return cmd;
      }
      cmd.speed = std::clamp(std::sqrt(2.0 * 0.5 * d.x()), cfg_.final_speed, cfg_.forward_speed);
      return cmd;
    }
    case Step::kReverseTurn: {
      cmd.steering = s * steer_;
      cmd.direction = Direction::kReverse;
      if (settling_) {
        cmd.brake = 1.0;
        if (standing && std::abs(in.steering - cmd.steering) < cfg_.steer_tolerance) {
          settling_ = false;
          turn_start_heading_ = in.pose.theta();
          last_diff_.reset();
        }
        return cmd;
      }
      // Heading still turned while the wheels return at the actuator's rate: speed x time x
      // mean curvature.
      const double lead = cfg_.steer_rate > 0 ? std::abs(in.speed) * (steer_ / cfg_.steer_rate) *
                                                    0.5 * std::tan(steer_) / g_.wheelbase
                                              : 0.0;
      if (slopes_match(in, lead)) {
        step_ = Step::kReverseStraight;
        straight_start_ = in.pose.translation();
        cmd.steering = 0.0;
        cmd.speed = cfg_.reverse_speed;
        return cmd;
      }
      const double turned = std::abs(geometry::wrap_angle(in.pose.theta() - turn_start_heading_));
      if (turned > M_PI / 6 + cfg_.turn_overrun) {
        step_ = Step::kFailed;
        failure_ = "the line slopes never matched during the reverse turn";
        cmd.brake = 1.0;
        return cmd;
      }
      cmd.speed = cfg_.reverse_speed;
      return cmd;
    }
    case Step::kReverseStraight: {
      cmd.steering = 0.0;
      cmd.direction = Direction::kReverse;
      if (in.rear_gap && *in.rear_gap < cfg_.gap_threshold) {
        step_ = Step::kDone;
        cmd.brake = 1.0;
        return cmd;
      }
      if ((in.pose.translation() - straight_start_).norm() > cfg_.max_straight_reverse) {
        step_ = Step::kFailed;
        failure_ = "the base line never came within the threshold";
        cmd.brake = 1.0;
        return cmd;
      }
      cmd.speed =
          (in.rear_gap && *in.rear_gap < cfg_.slow_gap) ? cfg_.final_speed : cfg_.reverse_speed;
      return cmd;
    }
    case Step::kDone:
    case Step::kFailed:
      cmd.brake = 1.0;
      return cmd;
  }
  return cmd;
}

double line_slope(const SE2& pose, const Eigen::Vector2d& direction) {
  const Eigen::Vector2d d = pose.rotation().transpose() * direction;
  double a = std::atan2(d.y(), d.x());
  if (a > M_PI / 2) a -= M_PI;
  if (a <= -M_PI / 2) a += M_PI;
  return a;
}

double bay_line_slope(const SE2& pose, const Bay& bay) {
  return line_slope(pose, bay.corners[3] - bay.corners[0]);
}

std::optional<double> rear_gap(const camera::VehicleGeometry& g, const SE2& pose, const Bay& bay) {
  // Ray from the rear bumper's centre along -x, against the back side (corners 2..3).
  const Eigen::Vector2d o = pose * Eigen::Vector2d(-g.rear_overhang, 0.0);
  const Eigen::Vector2d dir = -Eigen::Vector2d(std::cos(pose.theta()), std::sin(pose.theta()));
  const Eigen::Vector2d a = bay.corners[2], e = bay.corners[3] - bay.corners[2];
  const double den = dir.x() * e.y() - dir.y() * e.x();
  if (std::abs(den) < 1e-9) return std::nullopt;
  const Eigen::Vector2d ao = a - o;
  const double t = (ao.x() * e.y() - ao.y() * e.x()) / den;      // along the ray
  const double u = (ao.x() * dir.y() - ao.y() * dir.x()) / den;  // along the base line
  if (u < -0.25 || u > 1.25) return std::nullopt;  // a little beyond the corners still counts
  return t;                                        // negative once the bumper is over the line
}

}  // namespace valet::motion
