#pragma once
// Closed-loop runs of the parking manoeuvres and the route following on any vehicle backend that
// reports a ground-truth pose (the simulator, or KinematicVehicle here), and a generator of
// parking cases for the offline evaluation.
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "valet/camera/rig.h"
#include "valet/motion/collision.h"
#include "valet/motion/planner.h"
#include "valet/motion/tracker.h"
#include "valet/vehicle/command.h"

namespace valet::motion {

// One closed-loop backend: the interface plus a way to let `dt` of time pass.
struct Backend {
  vehicle::VehicleInterface* vehicle = nullptr;
  std::function<void(double dt)> advance;
};

// The paper's success rule: every side of the footprint this far inside the bay. The paper's 18 cm
// was set for the paper-scale bay, where a centred car has 25 cm to spare on each side; for other
// bays it scales with the centred car's margin (0.72 of it).
double required_margin(const camera::VehicleGeometry& g, const Bay& bay);

// How far off the goal (m) a car parked in `bay` may stand before a correction is planned from
// inside the bay: a quarter of the slack between the goal's margin and the required one, and at
// least 2 cm (1 % of the length for vehicles under 2 m).
double correction_tolerance(const camera::VehicleGeometry& g, const SE2& goal, const Bay& bay);

struct ParkOptions {
  Method method = Method::kPlanner;
  PlannerConfig planner;
  TrackerConfig tracker;
  double dt = 0.02;                             // control period, s
  double time_limit = 120;                      // s
  double max_heading_error = 1.5 * M_PI / 180;  // rad, the target for a success
  double routine_steer_rate = 0.0;  // the routine's early straightening (0: the paper's rule)
  // Planner method: a second look at the bay once the car stands in it (the cameras see its
  // back from there, which from the aisle they may not). A bay returned in the same place (axis
  // within 5 degrees, centre within a quarter of its width across the axis and half a car
  // length along it) gives the bay planned for its depth: the car is corrected onto that bay,
  // and judged on it.
  std::function<std::optional<Bay>(const SE2& pose)> look_again;
  // With look_again: a first look this many vehicle lengths before the end of the last stretch
  // into the bay, where a back the car would cover at the goal is still in view, then one at
  // the goal (nearer the back, it overrides the first when it sees one); 0: at the goal only.
  double look_short = 0.25;
};

struct ParkResult {
  bool success = false;     // the paper's rule, no collision, and the heading target
  bool paper_rule = false;  // the paper's rule alone: inside by the margin, no collision
  bool planned = false;
  bool completed = false;   // the manoeuvre ran to its end (judged against the bay after that)
  std::string method;       // paper | planner
  std::string plan_method;  // reeds_shepp | hybrid_astar
  std::string failure;
  double lateral_error = 0, longitudinal_error = 0, heading_error = 0;  // m, m, rad
  double margin = 0;  // min distance footprint → bay border, m (negative: outside)
  double required_margin = 0;
  bool collision = false;
  double min_clearance = 0;  // to obstacles over the run, m
  double time = 0;           // s
  int gear_changes = 0;
  double path_length = 0;     // m, planned
  double plan_ms = 0;         // wall time of the planning call
  int replans = 0;            // corrections planned from inside the bay
  bool looked_again = false;  // the second look gave the bay its depth
  Bay bay;                    // the bay judged on (with that depth, or the one given)
};

ParkResult park(const camera::VehicleGeometry& g, const Backend& backend, const Bay& bay,
                const Obstacles& obstacles, const ParkOptions& options);

struct FollowOptions {
  double dt = 0.02;
  double time_limit = 300;
  double keyframe_spacing = 0.0;  // m between recorded keyframes, 0: 0.4 wheelbase
  double keyframe_turn = 0.15;    // rad: also a new keyframe after this heading change
  double speed = 0.4;             // m/s
  // After the keyframes, dock onto the start pose with a planned Reeds-Shepp / Hybrid A* path
  // and the tracker when the residual exceeds these (beyond the paper). Obstacles for it below.
  bool final_docking = true;
  double docking_distance = 0.01;             // m
  double docking_heading = 0.5 * M_PI / 180;  // rad
  Obstacles obstacles;
};

struct FollowResult {
  bool finished = false;
  int keyframes = 0;
  double distance_error = 0;           // m, rear axle at the end against the start
  double heading_error = 0;            // rad
  double keyframe_distance_error = 0;  // m, after the keyframes alone (the paper's method)
  double keyframe_heading_error = 0;   // rad
  bool docked = false;                 // the final docking ran
  double time = 0;                     // s
  int corrections = 0;                 // corrective reverse manoeuvres
  double route_radius = 0;             // the unreachable area's radius, m
};

// Records one lap driven by `drive_lap` as keyframes (ground-truth poses), then follows them
// back to the first keyframe with the RouteFollower.
FollowResult follow_and_return(const camera::VehicleGeometry& g, const Backend& backend,
                               const std::vector<Eigen::Vector2d>& lap_waypoints,
                               const FollowOptions& options);

// A generated parking case: a bay, the obstacles around it, a start pose in the aisle.
struct ParkCase {
  Bay bay;
  Obstacles obstacles;
  SE2 start;
};
// `aisle_factor` widens the aisle (the paper's routine sweeps wide on its forward arc).
ParkCase generate_case(const camera::VehicleGeometry& g, BayType type, std::uint64_t seed,
                       double aisle_factor = 1.0);

struct EvalSummary {
  int runs = 0, successes = 0, collisions = 0, planned = 0, hybrid = 0;
  int paper_rule_successes = 0;                          // without the heading target
  double max_plan_ms = 0, mean_plan_ms = 0;              // wall time of planning (planner method)
  double max_heading_error = 0, mean_heading_error = 0;  // rad, over successful-or-not runs
  double mean_margin = 0, min_margin = 0;
  double mean_time = 0, mean_gear_changes = 0;
  std::vector<std::string> failures;  // "seed: reason" for the failed runs
};

EvalSummary evaluate_parking(const camera::VehicleGeometry& g, BayType type, int count,
                             std::uint64_t seed, const ParkOptions& options,
                             double aisle_factor = 1.0);

}  // namespace valet::motion
