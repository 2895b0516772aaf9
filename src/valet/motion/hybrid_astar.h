#pragma once
// Hybrid A*: a search over (x, y, heading) cells with arcs at a few steering angles, forward and
// reverse, as edges; the Reeds-Shepp distance as heuristic; and an analytic expansion (a free
// Reeds-Shepp curve to the goal) tried as the search goes. For starts from which no single
// Reeds-Shepp curve is free.
#include <optional>

#include <Eigen/Core>

#include "valet/camera/rig.h"
#include "valet/motion/collision.h"
#include "valet/motion/path.h"

namespace valet::motion {

struct HybridAStarConfig {
  double xy_resolution = 0.0;  // m, 0: vehicle width / 6
  int heading_bins = 72;
  double step = 0.0;              // edge length, m, 0: 1.6 cells
  int steer_samples = 5;          // per direction, odd (includes straight)
  double reverse_cost = 1.5;      // multiplier on reversing distance
  double gear_change_cost = 0.0;  // m, 0: one vehicle length
  double steer_cost = 0.1;        // per metre at full lock
  double steer_change_cost = 0.1;
  int analytic_interval = 10;   // try a Reeds-Shepp shot every this many expansions
  int analytic_candidates = 3;  // shortest words tried per shot
  int max_expansions = 60000;
  double bound_margin = 0.0;      // m around start and goal, 0: 3 turning radii
  double heuristic_weight = 1.2;  // > 1 trades optimality for speed
};

struct SearchResult {
  bool ok = false;
  Path path;
  int expansions = 0;
};

// `radius`: the turning radius to plan with (not below the vehicle's); `sample_step` the spacing
// of the returned path's points.
SearchResult hybrid_astar(const SE2& start, const SE2& goal, const camera::VehicleGeometry& g,
                          const CollisionChecker& checker, double radius, double sample_step,
                          const HybridAStarConfig& config = {});

}  // namespace valet::motion
