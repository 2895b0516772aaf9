#pragma once
// Paths for the vehicle's rear-axle centre on the ground plane, and the exact kinematics of a
// constant-curvature step that planners, controllers and the tests' minimal vehicle share.
#include <utility>
#include <vector>

#include "valet/geometry/se2.h"

namespace valet::motion {

using geometry::SE2;

// +1 forward, -1 reverse.
enum class Direction : int { kForward = 1, kReverse = -1 };

inline double sign(Direction d) { return d == Direction::kForward ? 1.0 : -1.0; }

// The pose reached from `pose` after driving the signed arc length `ds` (negative: reverse) on a
// circle of signed curvature `kappa` (left positive). Exact, so long steps do not drift.
SE2 arc_step(const SE2& pose, double ds, double kappa);

// What the motion layer asks of the vehicle; vehicle::VehicleCommand carries it to a backend.
struct DriveCommand {
  double steering = 0.0;  // road-wheel angle, rad, left positive
  double speed = 0.0;     // magnitude, m/s
  Direction direction = Direction::kForward;
  double brake = 0.0;  // 0..1
};

struct PathPoint {
  SE2 pose;
  double kappa = 0.0;  // signed curvature of the path here, 1/m
  double s = 0.0;      // arc length from the start of its segment, m
};

// A stretch driven in one gear.
struct PathSegment {
  Direction direction = Direction::kForward;
  std::vector<PathPoint> points;  // at least two
  double length() const { return points.empty() ? 0.0 : points.back().s; }
};

struct Path {
  std::vector<PathSegment> segments;
  double length() const;
  int gear_changes() const;  // direction changes between consecutive segments
  bool empty() const { return segments.empty(); }
  const SE2& end() const { return segments.back().points.back().pose; }
};

// Merges consecutive pieces that share a direction and drops zero-length ones.
Path normalize(const Path& path);

// The path cut tail_m before the end of its last segment: the path up to the cut (its last
// segment keeps at least two points) and the rest from there (arc length from the cut; empty
// when nothing is left).
std::pair<Path, Path> split_last_segment(const Path& path, double tail_m);

}  // namespace valet::motion
