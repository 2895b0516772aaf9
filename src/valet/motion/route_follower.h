#pragma once
// Driving after loop closure, as the paper describes it: the keyframes, sorted by id and
// projected onto the ground plane, are followed one after another. The target keyframe is
// expressed in the vehicle frame; it counts as reached when nearer than the mean distance
// between adjacent keyframes, and as passed when it lies behind the vehicle. The circles through
// every three adjacent keyframes give radii whose minimum is the turning radius and the radius
// of the unreachable area (two circles touching the vehicle's heading at the rear axle); a next
// keyframe inside that area triggers the corrective reverse, wheels turned away from it.
#include <Eigen/Core>
#include <optional>
#include <vector>

#include "valet/camera/rig.h"
#include "valet/motion/path.h"

namespace valet::motion {

struct Keyframe {
  long id = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // in the map frame
};

// How a map frame sits relative to the ground.
enum class MapConvention {
  kZUp,         // world-like: x, y on the ground, z up; ground point (x, y)
  kCameraYDown  // the SLAM map (the first keyframe's camera frame): ground point (z, -x)
};

// Sorts by id and drops the height, giving ground-plane points in a right-handed frame.
std::vector<Eigen::Vector2d> project_keyframes(std::vector<Keyframe> keyframes,
                                               MapConvention convention);

// Mean distance between adjacent points (the paper's arrival criterion).
double mean_spacing(const std::vector<Eigen::Vector2d>& pts);

// The paper's equations 1 and 2: the smallest radius of the circles through each three adjacent
// points; +inf when all triples are collinear.
double route_turning_radius(const std::vector<Eigen::Vector2d>& pts);

// Whether a point given in the vehicle frame lies in the unreachable area of radius r: inside
// either circle of radius r touching the vehicle's x axis at the origin, by more than
// `tolerance` (a point the vehicle can pass within the arrival radius of is reachable).
bool in_unreachable_area(const Eigen::Vector2d& p_vehicle, double r, double tolerance = 0.0);

struct RouteFollowerConfig {
  double speed = 0.5;           // cruise, m/s
  double final_speed = 0.15;    // creeping speed for the last few centimetres, m/s
  double decel = 0.5;           // planned deceleration to the final stop, m/s^2
  double reverse_speed = 0.25;  // corrective reverse, m/s
  // Turning radius never below the vehicle's own (the route's minimum can be noise).
  bool clamp_radius_to_vehicle = true;
  // Leave the corrective reverse only once the keyframe is this far (fraction of r) outside.
  double exit_hysteresis = 0.25;
  // Corrective reverses for one keyframe before it is given up for the next: a keyframe just
  // beside the line the car comes back on can fall into the area on every approach.
  int max_corrections = 3;
  // Steering aims at least this far ahead along the keyframe polyline (m; 0: one wheelbase), so
  // steering stays calm when the target keyframe is very near (a refinement of the paper).
  double min_lookahead = 0.0;
  bool stop_at_end = true;  // brake at the stop keyframe (it is passed when abeam)
  // The keyframe to stop at (-1: the last). Keyframes after it only guide the steering, e.g. the
  // first keyframes of a closed loop, so the vehicle arrives at the start heading as it left.
  int stop_index = -1;
};

struct FollowCommand {
  enum class Mode { kDriving, kCorrecting, kFinished };
  Mode mode = Mode::kDriving;
  double steering = 0.0;  // road-wheel angle, rad, left positive
  double speed = 0.0;     // magnitude, m/s
  Direction direction = Direction::kForward;
  int target = 0;  // index into the sorted keyframes
};

class RouteFollower {
 public:
  // `points` are ground-plane keyframe positions in driving order (see project_keyframes).
  RouteFollower(std::vector<Eigen::Vector2d> points, const camera::VehicleGeometry& g,
                RouteFollowerConfig config = {});

  // One control step from the vehicle's ground-plane pose (rear axle) in the points' frame.
  FollowCommand update(const SE2& pose);

  double arrival_radius() const { return arrival_; }
  double unreachable_radius() const { return radius_; }
  int target() const { return target_; }
  bool finished() const { return finished_; }

 private:
  Eigen::Vector2d aim_point(const SE2& pose) const;

  std::vector<Eigen::Vector2d> pts_;
  camera::VehicleGeometry g_;
  RouteFollowerConfig cfg_;
  double arrival_ = 0, radius_ = 0;
  int target_ = 0;
  bool correcting_ = false, finished_ = false;
  int correct_side_ = 0;  // +1: keyframe on the left
  int corrections_ = 0;   // corrective reverses for the current target
};

}  // namespace valet::motion
