#pragma once
// The paper's five-step perpendicular parking, as a state machine fed by interfaces (a metric
// pose, the side cameras' parking-line slopes, the rear camera's gap to the base line), which may
// come from perception or from the simulator's ground truth:
//   1. turn the wheels away from the bay;
//   2. drive forward the distance computed from the vehicle's geometry (about 1.8 m for the
//      paper's ride-on car), measured in the metric map;
//   3. turn the wheels toward the bay and reverse;
//   4. straighten the wheels when the side cameras' line slopes equal those recorded when parallel,
//      and keep reversing;
//   5. stop when the rear camera's gap to the base line drops below a threshold.
#include <optional>

#include <Eigen/Core>

#include "valet/camera/rig.h"
#include "valet/motion/collision.h"
#include "valet/motion/path.h"

namespace valet::motion {

enum class Side { kLeft = 1, kRight = -1 };

// The routine's geometry at steering `steer_fraction` of full lock. Step 2 drives a 60-degree arc
// away from the bay and step 3 a 30-degree arc back, which brings the rear axle onto the line it
// started on, square to the aisle; so the forward distance is pi R / 3 and the bay's centre line
// must start (sqrt(3) - 1) R ahead of the rear axle. The ride-on's R = 0.8 / tan 25 deg = 1.72 m
// gives 1.80 m, the paper's figure.
struct RoutineGeometry {
  double turn_radius = 0;       // R, m
  double forward_distance = 0;  // step 2, m
  double start_offset = 0;      // bay centre line ahead of the rear axle at step 1, m
};
RoutineGeometry routine_geometry(const camera::VehicleGeometry& g, double steer_fraction = 1.0);

struct RoutineInputs {
  SE2 pose;               // metric pose of the rear axle, any fixed ground frame
  double speed = 0.0;     // measured, signed, m/s
  double steering = 0.0;  // measured road-wheel angle, rad
  std::optional<double> left_slope, right_slope;  // side cameras' line angle, rad
  std::optional<double> rear_gap;                 // rear bumper to the base line, m
};

struct RoutineConfig {
  double steer_fraction = 1.0;
  double forward_speed = 0.3, reverse_speed = 0.3, final_speed = 0.12;  // m/s
  double slow_gap = 0.3;           // below this rear gap (m), reverse at final_speed
  double gap_threshold = 0.1;      // step 5, m
  double slope_tolerance = 0.005;  // rad
  // Steering actuator rate, rad/s. When set, step 4 starts early by the heading the car still
  // turns while the wheels come back to straight (0: the paper's rule, straighten on equality).
  double steer_rate = 0.0;
  double steer_tolerance = 0.02;  // rad: wheels have reached the commanded angle
  double stop_speed = 0.01;       // m/s: the vehicle counts as standing
  // Give up when step 3 turns this much further than planned without a slope match (rad).
  double turn_overrun = 0.35;
  double max_straight_reverse = 0.0;  // m, 0: 3 vehicle lengths
};

class ParkingRoutine {
 public:
  enum class Step {
    kSteerAway = 1,
    kForward = 2,
    kReverseTurn = 3,
    kReverseStraight = 4,
    kDone = 5,
    kFailed = 6
  };
  // `left_ref`/`right_ref`: the slopes recorded when parallel to the lines.
  ParkingRoutine(const camera::VehicleGeometry& g, Side bay_side, double left_ref, double right_ref,
                 RoutineConfig config = {});

  DriveCommand update(const RoutineInputs& in);
  Step step() const { return step_; }
  bool done() const { return step_ == Step::kDone; }
  bool failed() const { return step_ == Step::kFailed; }
  const RoutineGeometry& geometry() const { return geo_; }
  const char* failure() const { return failure_; }

 private:
  bool slopes_match(const RoutineInputs& in, double lead);

  camera::VehicleGeometry g_;
  Side side_;
  double left_ref_, right_ref_;
  RoutineConfig cfg_;
  RoutineGeometry geo_;
  double steer_ = 0.0;
  Step step_ = Step::kSteerAway;
  bool settling_ = true;  // standing still while the wheels turn
  SE2 destination_;       // end of step 2 in the metric map
  double turn_start_heading_ = 0.0;
  Eigen::Vector2d straight_start_ = Eigen::Vector2d::Zero();
  std::optional<double> last_diff_;
  const char* failure_ = "";
};

// Ground-truth stand-ins for the routine's camera inputs.
// The angle of a ground direction in the vehicle frame, wrapped to (-pi/2, pi/2] (a line's slope).
double line_slope(const SE2& pose, const Eigen::Vector2d& direction);
// The bay's split-line slope as a side camera would measure it.
double bay_line_slope(const SE2& pose, const Bay& bay);
// Distance from the rear bumper's centre, straight back, to the bay's base line; nullopt when
// the base line is not behind the vehicle.
std::optional<double> rear_gap(const camera::VehicleGeometry& g, const SE2& pose, const Bay& bay);

}  // namespace valet::motion
