#include "valet/motion/planner.h"

#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include "valet/motion/parking_routine.h"
#include "valet/motion/reeds_shepp.h"

namespace valet::motion {
namespace {

double plan_cost(const Path& p, double gear_change_cost) {
  return p.length() + gear_change_cost * p.gear_changes();
}

Path straight(const SE2& from, double length, Direction dir, double step) {
  Path p;
  PathSegment seg;
  seg.direction = dir;
  const int n = std::max(1, static_cast<int>(std::ceil(length / step)));
  for (int i = 0; i <= n; ++i) {
    const double s = length * i / n;
    seg.points.push_back({arc_step(from, sign(dir) * s, 0.0), 0.0, s});
  }
  p.segments.push_back(std::move(seg));
  return p;
}

// The goal with the most room around it, up to `want` (as free_margin grows the footprint): the
// centred one unless something stands in the bay (a pillar at its corner, a neighbour over the
// line); then, of the poses up to 0.5 m across and along the bay in 2 cm steps with every side
// still inside the lines by 0.8 of the centred car's margin, the least moved one within 1 cm of
// the most room, if that is 2 cm more than the centred one leaves. Where the centred goal
// collides and those poses leave less than half the room wanted (a kerb behind a bay planned
// deeper than it is), any pose inside the lines may do: a plan in, and the look from inside
// the bay corrects its depth.
SE2 roomiest_goal(const camera::VehicleGeometry& g, const Bay& bay, bool reversed,
                  const Obstacles& obstacles, double want, double* room) {
  const SE2 centred = bay_goal(g, bay, reversed);
  *room = free_margin(g, obstacles, centred, want);
  if (*room >= want) return centred;
  struct Option {
    SE2 pose;
    double room = 0, shift = 0;
  };
  auto search = [&](double keep) -> std::optional<Option> {
    const double step = 0.02;
    const int n = 25;  // 0.5 m each way
    std::vector<Option> options;
    double most = 0;
    for (int i = -n; i <= n; ++i) {
      for (int j = -n; j <= n; ++j) {
        const SE2 c = centred * SE2(i * step, j * step, 0.0);
        if (bay_margin(g, c, bay) < keep) continue;
        options.push_back({c, free_margin(g, obstacles, c, want), std::hypot(i, j) * step});
        most = std::max(most, options.back().room);
      }
    }
    if (most <= 0) return std::nullopt;
    const Option* best = nullptr;
    for (const Option& o : options) {
      if (o.room >= most - 0.01 && (!best || o.shift < best->shift)) best = &o;
    }
    return *best;
  };
  std::optional<Option> pick = search(0.8 * bay_margin(g, centred, bay));
  if (*room > 0) {
    if (!pick || pick->room < *room + 0.02) return centred;
  } else if (!pick || pick->room < 0.5 * want) {
    const auto inside = search(0.0);
    if (inside && (!pick || inside->room > pick->room + 0.02)) pick = inside;
  }
  if (!pick) return centred;
  *room = pick->room;
  return pick->pose;
}

}  // namespace

std::string method_name(Method m) { return m == Method::kPaper ? "paper" : "planner"; }

PlanResult plan_to_pose(const camera::VehicleGeometry& g, const SE2& start, const SE2& goal,
                        const CollisionChecker& checker, const PlannerConfig& cfg, double approach,
                        Direction final_direction) {
  PlanResult res;
  res.goal = goal;
  const double step = cfg.sample_step > 0 ? cfg.sample_step : 0.04 * g.wheelbase;
  const double gcc = cfg.gear_change_cost > 0 ? cfg.gear_change_cost : g.length;
  const double radius = cfg.radius_factor * g.min_turning_radius();
  // The straight ends at the goal; plan to where it begins.
  const SE2 pre = approach > 0 ? arc_step(goal, -sign(final_direction) * approach, 0.0) : goal;
  Path tail;
  if (approach > 0) {
    tail = straight(pre, approach, final_direction, step);
    if (checker.collides(tail, step)) {
      res.failure = "the final straight into the bay is blocked";
      return res;
    }
  }
  auto join = [&](Path head) {
    for (const auto& s : tail.segments) head.segments.push_back(s);
    return normalize(head);
  };
  if (checker.collides(start)) {
    res.failure = "the start pose collides";
    return res;
  }
  // Every word, cheapest first: the first free one is the best single curve.
  for (const auto& w : reeds_shepp_candidates(start, pre, radius, gcc)) {
    Path head = sample_word(start, w, radius, step);
    if (checker.collides(head, step)) continue;
    res.path = join(head);
    res.ok = true;
    res.method = "reeds_shepp";
    return res;
  }
  if (!cfg.use_search) {
    res.failure = "no Reeds-Shepp curve is free";
    return res;
  }
  HybridAStarConfig sc = cfg.search;
  if (sc.gear_change_cost <= 0) sc.gear_change_cost = gcc;
  const SearchResult sr = hybrid_astar(start, pre, g, checker, radius, step, sc);
  res.expansions = sr.expansions;
  if (!sr.ok) {
    res.failure = "Hybrid A* found no path";
    return res;
  }
  res.path = join(sr.path);
  res.ok = true;
  res.method = "hybrid_astar";
  return res;
}

PlanResult plan_parking(const camera::VehicleGeometry& g, const SE2& start, const Bay& bay,
                        const Obstacles& obstacles, const PlannerConfig& cfg) {
  const double margin = cfg.safety_margin < 0   ? 0.0
                        : cfg.safety_margin > 0 ? cfg.safety_margin
                                                : 0.04 * g.length;
  const double gcc = cfg.gear_change_cost > 0 ? cfg.gear_change_cost : g.length;
  double approach = cfg.approach < 0 ? 0.7 * g.length : cfg.approach;
  // Little room to straighten in a parallel bay: a short straight, if it fits.
  if (bay.type == BayType::kParallel) approach = std::min(approach, 0.25 * g.length);
  PlanResult best;
  best.failure = "no orientation allowed";
  double best_cost = std::numeric_limits<double>::infinity();
  // Reversing in first: on equal cost it wins (the paper's way, and the usual one).
  for (bool reversed : {true, false}) {
    if (reversed ? !cfg.allow_reverse_in : !cfg.allow_forward_in) continue;
    // A bay may leave its parked car less room than the margin (a 5.1 m bay against a kerb
    // leaves a 4.7 m car 0.1 m): the margin is then 0.8 of what the goal leaves, grown as the
    // checker grows the footprint (a pillar at a corner is nearer the grown corner).
    double room = 0;
    const SE2 goal = roomiest_goal(g, bay, reversed, obstacles, margin / 0.8, &room);
    const CollisionChecker checker(g, obstacles, room > 0 ? std::min(margin, 0.8 * room) : margin);
    const Direction fin =
        (bay.type == BayType::kParallel || reversed) ? Direction::kReverse : Direction::kForward;
    // A shorter final straight when something stands in front of the bay.
    PlanResult r;
    for (double a : {approach, 0.5 * approach, 0.0}) {
      r = plan_to_pose(g, start, goal, checker, cfg, a, fin);
      if (r.ok || r.failure != "the final straight into the bay is blocked") break;
    }
    if (!r.ok) {
      if (!best.ok) best.failure = r.failure;
      continue;
    }
    r.reversed_in = reversed;
    const double c = plan_cost(r.path, gcc);
    if (c < best_cost) {
      best_cost = c;
      best = r;
    }
  }
  return best;
}

SE2 routine_start_pose(const camera::VehicleGeometry& g, const SE2& now, const Bay& bay,
                       int* side) {
  const RoutineGeometry rg = routine_geometry(g);
  // Along the row: square to the bay's axis, the way round nearer the vehicle's heading.
  const Eigen::Vector2d ax = bay.axis();
  Eigen::Vector2d h(-ax.y(), ax.x());
  if (h.dot(Eigen::Vector2d(std::cos(now.theta()), std::sin(now.theta()))) < 0) h = -h;
  const SE2 on_row(now.x(), now.y(), std::atan2(h.y(), h.x()));
  const Eigen::Vector2d rel = bay.center() - now.translation();
  *side = (h.x() * rel.y() - h.y() * rel.x()) > 0 ? 1 : -1;
  const double ahead = rel.dot(h) - rg.start_offset;
  return arc_step(on_row, ahead, 0.0);
}

Path routine_nominal_path(const camera::VehicleGeometry& g, const SE2& s0, int side,
                          double rear_travel) {
  const RoutineGeometry rg = routine_geometry(g);
  const double step = 0.04 * g.wheelbase;
  Path p;
  auto arc = [&](const SE2& from, double len, Direction dir, double kappa) {
    PathSegment seg;
    seg.direction = dir;
    const int n = std::max(1, static_cast<int>(std::ceil(len / step)));
    for (int i = 0; i <= n; ++i) {
      const double s = len * i / n;
      seg.points.push_back({arc_step(from, sign(dir) * s, kappa), kappa, s});
    }
    p.segments.push_back(seg);
    return seg.points.back().pose;
  };
  const SE2 a = arc(s0, rg.forward_distance, Direction::kForward, -side / rg.turn_radius);
  const SE2 b = arc(a, M_PI / 6 * rg.turn_radius, Direction::kReverse, side / rg.turn_radius);
  arc(b, rear_travel, Direction::kReverse, 0.0);
  return normalize(p);
}

Method choose_method(const camera::VehicleGeometry& g, const SE2& start, const Bay& bay,
                     const Obstacles& obstacles, const ChooserConfig& cfg) {
  if (bay.type != BayType::kPerpendicular) return Method::kPlanner;
  // Driving along the row: the heading is square to the bay's axis.
  const Eigen::Vector2d h(std::cos(start.theta()), std::sin(start.theta()));
  if (std::abs(h.dot(bay.axis())) > std::sin(cfg.max_heading_error)) return Method::kPlanner;
  int side = 0;
  const SE2 s0 = routine_start_pose(g, start, bay, &side);
  if ((s0.translation() - start.translation()).dot(h) < 0) return Method::kPlanner;  // too late
  // The routine ends square to the aisle on its starting line; it then reverses straight in.
  const SE2 goal = bay_goal(g, bay, true);
  const Path nominal = routine_nominal_path(g, s0, side, 0.0);
  const SE2 end = nominal.end();
  const double rear = (end.translation() - goal.translation()).norm();
  const Path full = routine_nominal_path(g, s0, side, rear);
  const CollisionChecker checker(g, obstacles, 0.0);
  if (checker.collides(full, 0.04 * g.wheelbase)) return Method::kPlanner;
  // And it must actually end in this bay, centred to within a quarter of the slack.
  const double slack = bay_margin(g, goal, bay);
  if (bay_margin(g, full.end(), bay) < 0.5 * slack) return Method::kPlanner;
  return Method::kPaper;
}

}  // namespace valet::motion
