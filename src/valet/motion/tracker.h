#pragma once
// Path tracking on the rear axle, forward and reverse, one gear segment at a time: pure pursuit,
// or rear-wheel feedback (path curvature fed forward plus feedback on the lateral and heading
// errors at the nearest path point, which also drives the final heading error to zero);
// with a speed profile (cruise, slower in curves, braking to a stop at every cusp and at the end)
// and a steering-rate limit. At a cusp it stands still until the wheels reach the next segment's
// steering, so the next segment starts on its curve.
#include "valet/camera/rig.h"
#include "valet/motion/path.h"

namespace valet::motion {

enum class TrackingLaw { kPurePursuit, kRearWheelFeedback };

struct TrackerConfig {
  TrackingLaw law = TrackingLaw::kRearWheelFeedback;
  // Rear-wheel feedback: errors decay over about this distance (critically damped), m; 0: 1.0
  // wheelbase.
  double feedback_distance = 0.0;
  double steer_preview = 0.3;          // s: curvature fed forward from this far ahead
  double max_speed = 0.5;              // m/s
  double final_speed = 0.25;           // m/s cap on the last segment, where precision counts
  double min_speed = 0.04;             // creeping speed for the last centimetres, m/s
  double decel = 0.4;                  // planned deceleration into stops, m/s^2
  double curve_lateral_accel = 0.3;    // speed limit in curves: v^2 kappa <= this, m/s^2
  double lookahead_min = 0.0;          // m, 0: 0.5 wheelbase
  double lookahead_time = 0.6;         // s: look-ahead grows with speed
  double max_steer_rate = 0.0;         // rad/s on the command, 0: none
  double goal_tolerance = 0.005;       // m: a segment ends when this close (along the path)
  double stop_speed = 0.01;            // m/s: standing still
  double cusp_steer_tolerance = 0.05;  // rad
  double feedforward = 1.0;            // weight of the path curvature in the steering set at a cusp
};

class PathTracker {
 public:
  PathTracker(const camera::VehicleGeometry& g, Path path, TrackerConfig config = {});
  // pose of the rear axle, measured signed speed and road-wheel angle, time step.
  DriveCommand update(const SE2& pose, double speed, double steering, double dt);
  bool done() const { return done_; }
  int segment() const { return seg_; }
  double cross_track_error() const { return cte_; }
  const Path& path() const { return path_; }

 private:
  // The point at arc length s on the current segment, extended straight past its end.
  SE2 point_at(double s) const;

  camera::VehicleGeometry g_;
  Path path_;
  TrackerConfig cfg_;
  int seg_ = 0;
  size_t idx_ = 0;
  bool done_ = false, waiting_ = true;
  double last_steer_ = 0.0, cte_ = 0.0;
};

}  // namespace valet::motion
