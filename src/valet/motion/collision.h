#pragma once
// Footprint collision checking on the ground plane, and parking bays with the paper's success
// measure (how far inside the bay every side of the footprint is).
#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "valet/camera/rig.h"
#include "valet/motion/path.h"

namespace valet::motion {

using Polygon = std::vector<Eigen::Vector2d>;  // convex, either orientation

struct Obstacles {
  std::vector<Polygon> polygons;                         // parked cars, pillars, walls as boxes
  std::vector<std::array<Eigen::Vector2d, 2>> segments;  // thin walls, kerbs, lines not to cross
  void add_box(const Eigen::Vector2d& center, double heading, double length, double width);
};

// The vehicle's footprint rectangle at a pose, grown by `margin` on every side.
Polygon footprint_at(const camera::VehicleGeometry& g, const SE2& pose, double margin = 0.0);

class CollisionChecker {
 public:
  CollisionChecker(const camera::VehicleGeometry& g, Obstacles obstacles, double margin);
  bool collides(const SE2& pose) const;
  // Checks every path point, and between points no further apart than `step`.
  bool collides(const Path& path, double step) const;
  // Smallest distance between the (un-grown) footprint and any obstacle; 0 when touching.
  double clearance(const SE2& pose) const;
  const Obstacles& obstacles() const { return obs_; }

 private:
  camera::VehicleGeometry g_;
  Obstacles obs_;
  double margin_;
  double center_x_, radius_;  // the footprint's bounding circle in the vehicle frame
  std::vector<Eigen::Vector3d> poly_circles_;  // per polygon: centre x, y, radius
};

// The most the footprint can grow (as footprint_at grows it: square corners, so up to 1.41
// times the clearance at a corner) with the pose still free, to within a millimetre and at
// most max_margin; 0 when the pose itself collides.
double free_margin(const camera::VehicleGeometry& g, const Obstacles& obstacles, const SE2& pose,
                   double max_margin);

bool polygons_intersect(const Polygon& a, const Polygon& b);
bool segment_intersects_polygon(const Eigen::Vector2d& p, const Eigen::Vector2d& q,
                                const Polygon& poly);
double polygon_distance(const Polygon& a, const Polygon& b);

enum class BayType { kPerpendicular, kParallel, kAngled };
std::string bay_type_name(BayType t);
bool parse_bay_type(const std::string& s, BayType* t);

// A bay as the simulator's ground truth describes it: the two entrance corners, then the two
// back corners going round (a rectangle or, for angled bays, a parallelogram).
struct Bay {
  int id = 0;
  BayType type = BayType::kPerpendicular;
  std::array<Eigen::Vector2d, 4> corners;
  bool occupied = false;

  Eigen::Vector2d center() const;
  Eigen::Vector2d entrance_mid() const { return 0.5 * (corners[0] + corners[1]); }
  Eigen::Vector2d back_mid() const { return 0.5 * (corners[2] + corners[3]); }
  // Unit vector along the split lines, from the entrance into the bay.
  Eigen::Vector2d axis() const;
  // The entrance-side corner on the left of the axis is corners[0] when this is true.
  double entrance_width() const { return (corners[1] - corners[0]).norm(); }
  double depth() const;         // along the axis
  double depth_across() const;  // of the back from the entrance line, perpendicular to it
};

// The bay with its back `depth` metres across the entrance line (measured perpendicular to it),
// the back corners moved along the bay's axis: the entrance and axis stay as they were.
Bay with_back_at(const Bay& bay, double depth);

// The bay turned rigidly about its entrance's middle so that its axis runs along `axis` (a
// direction into the bay; its length does not matter).
Bay with_axis(const Bay& bay, const Eigen::Vector2d& axis);

// The bay with its entrance kept and its axis swung to `axis`, the back as far across the
// entrance line as before: for an angled bay, whose entrance runs along the row (read from its
// line ends) while the slant is read from its lines.
Bay with_axis_swung(const Bay& bay, const Eigen::Vector2d& axis);

// The bay turned to an axis its lines showed from inside it: an angled bay swings its axis
// (with_axis_swung), any other turns rigidly (with_axis).
Bay with_axis_seen(const Bay& bay, const Eigen::Vector2d& axis);

// Rear-axle pose that centres the footprint in the bay: facing out of the bay (reversed in)
// when `reversed_in`, else facing in. Parallel bays: heading along the entrance side, `reversed_in`
// picks which way.
SE2 bay_goal(const camera::VehicleGeometry& g, const Bay& bay, bool reversed_in);

// The paper's measure: the smallest distance from a footprint corner to the bay's border,
// positive when the whole footprint is inside.
double bay_margin(const camera::VehicleGeometry& g, const SE2& pose, const Bay& bay);

// Position and heading error of a final pose against the bay's centre line: lateral offset from
// the centre line (m), offset along it from the centred pose (m), heading error against the
// nearer of the two line directions (rad).
struct BayError {
  double lateral = 0, longitudinal = 0, heading = 0;
};
BayError bay_error(const camera::VehicleGeometry& g, const SE2& pose, const Bay& bay);

}  // namespace valet::motion
