#pragma once
// Parking planning: a free Reeds-Shepp curve when one exists (all words tried, shortest first),
// else Hybrid A*; goals for perpendicular, parallel and angled bays, with a final straight into
// perpendicular and angled bays so the tracker ends aligned. And the manoeuvre chooser between
// the paper's five-step routine and the planner.
#include <string>

#include "valet/camera/rig.h"
#include "valet/motion/collision.h"
#include "valet/motion/hybrid_astar.h"
#include "valet/motion/path.h"

namespace valet::motion {

struct PlannerConfig {
  double safety_margin = 0.0;     // m, footprint growth while planning, <0: none, 0: 4 % of length
  double sample_step = 0.0;       // m between path points, 0: 4 % of wheelbase
  double gear_change_cost = 0.0;  // m, 0: one vehicle length
  double approach = -1.0;         // final straight, m; <0: 70 % of the vehicle length, 0: none
  double radius_factor = 1.1;     // plan with this multiple of the minimum turning radius
  bool allow_forward_in = true;
  bool allow_reverse_in = true;
  bool use_search = true;  // Hybrid A* when no single curve is free
  HybridAStarConfig search;
};

struct PlanResult {
  bool ok = false;
  Path path;
  SE2 goal;
  bool reversed_in = false;
  std::string method;  // "reeds_shepp" or "hybrid_astar"
  int expansions = 0;
  std::string failure;
};

// Plans from `start` (rear axle) to `goal`, arriving in `final_direction` along a straight of
// length `approach` (0: none).
PlanResult plan_to_pose(const camera::VehicleGeometry& g, const SE2& start, const SE2& goal,
                        const CollisionChecker& checker, const PlannerConfig& config,
                        double approach = 0.0, Direction final_direction = Direction::kReverse);

// Plans into a bay, trying the allowed orientations and keeping the cheapest plan.
PlanResult plan_parking(const camera::VehicleGeometry& g, const SE2& start, const Bay& bay,
                        const Obstacles& obstacles, const PlannerConfig& config = {});

enum class Method { kPaper, kPlanner };
std::string method_name(Method m);

// The paper's routine when the bay is perpendicular, the vehicle drives along the row (heading
// within `max_heading_error` of it) toward the bay, still short of the routine's start point,
// and the routine's nominal sweep is free; the planner otherwise.
struct ChooserConfig {
  double max_heading_error = 0.1;  // rad
};
Method choose_method(const camera::VehicleGeometry& g, const SE2& start, const Bay& bay,
                     const Obstacles& obstacles, const ChooserConfig& config = {});

// The routine's nominal path from the point where it starts (for the chooser and for drawing).
Path routine_nominal_path(const camera::VehicleGeometry& g, const SE2& routine_start, int side,
                          double rear_travel);

// Where the routine starts for this bay: on the line along the row through the vehicle, facing
// along the row, with the bay's centre line the routine's start offset ahead; `side` +1 for a
// bay on the left.
SE2 routine_start_pose(const camera::VehicleGeometry& g, const SE2& now, const Bay& bay, int* side);

}  // namespace valet::motion
