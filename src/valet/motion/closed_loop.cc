#include "valet/motion/closed_loop.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>

#include "valet/motion/kinematic_vehicle.h"
#include "valet/motion/parking_routine.h"
#include "valet/motion/route_follower.h"

namespace valet::motion {
namespace {

constexpr double kPaperMarginFraction = 0.18 / 0.25;

Path polyline_path(const std::vector<Eigen::Vector2d>& pts, Direction dir, double step) {
  Path p;
  PathSegment seg;
  seg.direction = dir;
  double s = 0;
  for (size_t i = 0; i + 1 < pts.size(); ++i) {
    const Eigen::Vector2d d = pts[i + 1] - pts[i];
    const double len = d.norm();
    if (len < 1e-9) continue;
    const double th = std::atan2(d.y(), d.x()) + (dir == Direction::kReverse ? M_PI : 0.0);
    const int n = std::max(1, static_cast<int>(std::ceil(len / step)));
    for (int j = (seg.points.empty() ? 0 : 1); j <= n; ++j) {
      const Eigen::Vector2d q = pts[i] + d * (static_cast<double>(j) / n);
      seg.points.push_back({SE2(q.x(), q.y(), th), 0.0, s + len * j / n});
    }
    s += len;
  }
  p.segments.push_back(std::move(seg));
  return p;
}

// Runs a controller until it reports done, the time limit passes, or forever is avoided.
struct Runner {
  const camera::VehicleGeometry& g;
  const Backend& b;
  double dt;
  double t = 0;
  int gear_changes = 0;
  int last_dir = 0;

  vehicle::VehicleState state() const { return b.vehicle->state(); }
  void drive(const DriveCommand& c) {
    b.vehicle->send(to_vehicle_command(c, t));
    b.advance(dt);
    t += dt;
    const double v = b.vehicle->state().speed;
    if (std::abs(v) > 1e-3) {
      const int d = v > 0 ? 1 : -1;
      if (last_dir != 0 && d != last_dir) ++gear_changes;
      last_dir = d;
    }
  }
  void settle() {
    DriveCommand stop;
    stop.brake = 1.0;
    for (int i = 0; i < 500 && std::abs(state().speed) > 1e-4; ++i) drive(stop);
  }
};

// A second look's bay is the bay looked at: its axis within 5 degrees, its centre within a
// quarter of the width across the axis and half a car length along it.
bool same_bay(const Bay& a, const Bay& b, double car_length) {
  const Eigen::Vector2d ax = a.axis(), d = b.center() - a.center();
  // Read from inside, a bay may come with its entrance at the back: the same rectangle.
  return std::abs(ax.dot(b.axis())) >= std::cos(5.0 * M_PI / 180.0) &&
         std::abs(ax.x() * d.y() - ax.y() * d.x()) <= 0.25 * a.entrance_width() &&
         std::abs(ax.dot(d)) <= 0.5 * car_length;
}

// a with the axis and depth b gives it: b's corners renumbered to match a's (entrance first,
// the same side first; read from inside a bay may come the other way round), a turned about its
// entrance's middle to b's axis and its back moved along it to b's. The entrance stays a's:
// from inside, the car covers it.
Bay with_depth_of(const Bay& a, const Bay& b) {
  static constexpr int kOrders[4][4] = {{0, 1, 2, 3}, {1, 0, 3, 2}, {2, 3, 0, 1}, {3, 2, 1, 0}};
  Bay best = b;
  double best_d = std::numeric_limits<double>::infinity();
  for (const auto& o : kOrders) {
    Bay c = b;
    double d = 0;
    for (int i = 0; i < 4; ++i) {
      c.corners[i] = b.corners[o[i]];
      d += (c.corners[i] - a.corners[i]).norm();
    }
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  Bay out = with_axis(a, best.axis());
  const Eigen::Vector2d ax = out.axis();
  const double deeper = ax.dot(best.back_mid() - out.back_mid());
  out.corners[2] += deeper * ax;
  out.corners[3] += deeper * ax;
  return out;
}

}  // namespace

double required_margin(const camera::VehicleGeometry& g, const Bay& bay) {
  return kPaperMarginFraction * bay_margin(g, bay_goal(g, bay, true), bay);
}

double correction_tolerance(const camera::VehicleGeometry& g, const SE2& goal, const Bay& bay) {
  return std::max(std::min(0.01 * g.length, 0.02),
                  0.25 * (bay_margin(g, goal, bay) - required_margin(g, bay)));
}

ParkResult park(const camera::VehicleGeometry& g, const Backend& backend, const Bay& bay,
                const Obstacles& obstacles, const ParkOptions& opt) {
  ParkResult res;
  res.method = method_name(opt.method);
  res.bay = bay;
  res.required_margin = required_margin(g, bay);
  Runner run{g, backend, opt.dt};
  const CollisionChecker exact(g, obstacles, 0.0);
  res.min_clearance = exact.clearance(run.state().pose);
  int tick = 0;
  auto watch = [&]() {
    const SE2 p = run.state().pose;
    if (exact.collides(p)) res.collision = true;
    if (++tick % 10 == 0) res.min_clearance = std::min(res.min_clearance, exact.clearance(p));
  };
  auto track = [&](const Path& path) {
    PathTracker tr(g, path, opt.tracker);
    while (!tr.done() && run.t < opt.time_limit && !run.state().fault) {
      const auto s = run.state();
      run.drive(tr.update(s.pose, s.speed, s.steering, opt.dt));
      watch();
    }
    return tr.done() && !run.state().fault;
  };

  bool ok = false;
  if (opt.method == Method::kPlanner) {
    const auto t0 = std::chrono::steady_clock::now();
    const PlanResult plan = plan_parking(g, run.state().pose, bay, obstacles, opt.planner);
    res.plan_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    res.planned = plan.ok;
    res.plan_method = plan.method;
    if (!plan.ok) {
      res.failure = "planning: " + plan.failure;
    } else {
      res.path_length = plan.path.length();
      SE2 goal = plan.goal;
      auto look = [&] {
        run.settle();
        if (const auto seen = opt.look_again(run.state().pose);
            seen && same_bay(bay, *seen, g.length)) {
          res.bay = with_depth_of(bay, *seen);
          res.looked_again = true;
          res.required_margin = required_margin(g, res.bay);
          goal = bay_goal(g, res.bay, plan.reversed_in);
        }
      };
      PlannerConfig fix = opt.planner;
      fix.safety_margin = -1.0;  // the car is already between its neighbours
      fix.allow_forward_in = !plan.reversed_in;
      fix.allow_reverse_in = plan.reversed_in;
      // A first look short of the goal: a back line the goal is too deep for would be under
      // the car's blind footprint by the time it stands there.
      Path first = plan.path, rest_of_plan;
      const double short_m = opt.look_short * g.length;
      const bool early =
          opt.look_again && short_m > 0 && first.segments.back().length() > 2.0 * short_m;
      if (early) {
        const auto [head, tail] = split_last_segment(plan.path, short_m);
        first = head;
        rest_of_plan = tail;
      }
      ok = track(first);
      if (ok && early) {
        look();
        // Planned afresh onto the goal the look gives; where no plan is found, the rest of the
        // first path takes the car in (onto the goal planned from the aisle).
        const PlanResult rest = plan_parking(g, run.state().pose, res.bay, obstacles, fix);
        ok = track(rest.ok ? rest.path : rest_of_plan);
      }
      if (!ok && res.failure.empty()) res.failure = "tracking timed out";
      // The look from the goal: nearer the back, it overrides the first when it sees one.
      if (ok && opt.look_again) look();
      // Short segments (parallel bays) leave tracking errors no time to decay: re-plan from
      // where the car stands, up to twice, while it is off by more than a quarter of the slack.
      const double tol = correction_tolerance(g, goal, res.bay);
      for (int k = 0; k < 2 && ok; ++k) {
        run.settle();
        const SE2 here = run.state().pose;
        const double off = (here.translation() - goal.translation()).norm();
        const double dth = std::abs(geometry::wrap_angle(here.theta() - goal.theta()));
        if (off <= tol && dth <= 0.5 * opt.max_heading_error) break;
        const PlanResult again = plan_parking(g, here, res.bay, obstacles, fix);
        if (!again.ok) break;
        ok = track(again.path);
        ++res.replans;
      }
    }
  } else {
    // Drive along the row to where the routine starts, then hand over to the routine.
    int side = 0;
    const SE2 s0 = routine_start_pose(g, run.state().pose, bay, &side);
    const SE2 here = run.state().pose;
    const SE2 line_start(here.x(), here.y(), s0.theta());
    const Eigen::Vector2d h(std::cos(s0.theta()), std::sin(s0.theta()));
    const double ahead = (s0.translation() - here.translation()).dot(h);
    res.planned = true;
    ok = true;
    if (ahead < -0.1 * g.length) {  // a few centimetres late: start from here
      ok = false;
      res.failure = "routine: the bay is too close, its start point is behind";
    } else if (ahead > 1e-3) {
      Path approach;
      PathSegment seg;
      const int n = std::max(1, static_cast<int>(std::ceil(ahead / 0.02)));
      for (int i = 0; i <= n; ++i) {
        const double s = ahead * i / n;
        seg.points.push_back({arc_step(line_start, s, 0.0), 0.0, s});
      }
      approach.segments.push_back(seg);
      ok = track(approach);
    }
    ParkingRoutine routine(g, side > 0 ? Side::kLeft : Side::kRight, 0.0, 0.0, [&] {
      RoutineConfig rc;
      rc.gap_threshold = 0.5 * (bay.depth() - g.length);
      rc.steer_rate = opt.routine_steer_rate;
      return rc;
    }());
    while (ok && !routine.done() && !routine.failed() && run.t < opt.time_limit &&
           !run.state().fault) {
      const auto s = run.state();
      RoutineInputs in;
      in.pose = s.pose;
      in.speed = s.speed;
      in.steering = s.steering;
      // The side camera facing the bay sees its split lines; reference slope 0 (parallel).
      const double slope = bay_line_slope(s.pose, bay);
      if (side > 0)
        in.left_slope = slope;
      else
        in.right_slope = slope;
      in.rear_gap = rear_gap(g, s.pose, bay);
      run.drive(routine.update(in));
      watch();
    }
    if (routine.failed()) res.failure = std::string("routine: ") + routine.failure();
    ok = ok && routine.done();
    if (!ok && res.failure.empty() && !run.state().fault) res.failure = "routine timed out";
  }
  run.settle();
  watch();
  if (run.state().fault) {
    res.collision = true;  // the backend stopped the vehicle (the simulator on contact)
    ok = false;
    if (res.failure.empty()) res.failure = "vehicle fault: " + run.state().fault_reason;
  }
  res.completed = ok;
  const SE2 fin = run.state().pose;
  const BayError e = bay_error(g, fin, res.bay);
  res.lateral_error = e.lateral;
  res.longitudinal_error = e.longitudinal;
  res.heading_error = e.heading;
  res.margin = bay_margin(g, fin, res.bay);
  res.time = run.t;
  res.gear_changes = run.gear_changes;
  res.paper_rule = ok && !res.collision && res.margin >= res.required_margin;
  res.success = res.paper_rule && std::abs(res.heading_error) <= opt.max_heading_error;
  if (ok && !res.success) {
    res.failure = res.collision                      ? "collision"
                  : res.margin < res.required_margin ? "not far enough inside the bay"
                                                     : "heading error too large";
  }
  return res;
}

FollowResult follow_and_return(const camera::VehicleGeometry& g, const Backend& backend,
                               const std::vector<Eigen::Vector2d>& lap, const FollowOptions& opt) {
  FollowResult res;
  Runner run{g, backend, opt.dt};
  const SE2 start = run.state().pose;
  const double spacing = opt.keyframe_spacing > 0 ? opt.keyframe_spacing : 0.4 * g.wheelbase;

  // Lap: start → waypoints → start, tracked by pure pursuit; keyframes from the ground truth.
  std::vector<Eigen::Vector2d> pts{start.translation()};
  for (const auto& w : lap) pts.push_back(w);
  pts.push_back(start.translation());
  // Pure pursuit rounds the polyline's corners like a driver (rear-wheel feedback would try to
  // follow the sharp corners exactly).
  TrackerConfig tc;
  tc.law = TrackingLaw::kPurePursuit;
  tc.max_speed = opt.speed;
  tc.final_speed = opt.speed;
  tc.lookahead_min = 1.5 * g.wheelbase + 0.5 * g.width;
  PathTracker lap_tracker(g, polyline_path(pts, Direction::kForward, 0.02), tc);
  std::vector<Keyframe> kfs{{0, Eigen::Vector3d(start.x(), start.y(), 0.0)}};
  SE2 last_kf = start;
  while (!lap_tracker.done() && run.t < opt.time_limit) {
    const auto s = run.state();
    run.drive(lap_tracker.update(s.pose, s.speed, s.steering, opt.dt));
    const SE2 p = run.state().pose;
    if ((p.translation() - last_kf.translation()).norm() >= spacing ||
        std::abs(geometry::wrap_angle(p.theta() - last_kf.theta())) >= opt.keyframe_turn) {
      kfs.push_back({static_cast<long>(kfs.size()), Eigen::Vector3d(p.x(), p.y(), 0.1)});
      last_kf = p;
    }
  }
  run.settle();
  res.keyframes = static_cast<int>(kfs.size());

  // After loop closure: follow keyframes 1..n, then back to keyframe 0, the start.
  auto ground = project_keyframes(kfs, MapConvention::kZUp);
  std::vector<Eigen::Vector2d> route(ground.begin() + 1, ground.end());
  // Drop the lap's last keyframes that crowd the start, then end on the start itself.
  while (!route.empty() && (route.back() - ground.front()).norm() < 0.5 * spacing) route.pop_back();
  route.push_back(ground.front());
  RouteFollowerConfig rc;
  rc.speed = opt.speed;
  // The loop goes on past the start: its first keyframes guide the final approach.
  rc.stop_index = static_cast<int>(route.size()) - 1;
  for (size_t i = 1; i < ground.size() && i < 6; ++i) route.push_back(ground[i]);
  RouteFollower follower(route, g, rc);
  res.route_radius = follower.unreachable_radius();
  bool correcting = false;
  const double t0 = run.t;
  while (!follower.finished() && run.t - t0 < opt.time_limit) {
    const auto s = run.state();
    const FollowCommand fc = follower.update(s.pose);
    const bool now = fc.mode == FollowCommand::Mode::kCorrecting;
    if (now && !correcting) ++res.corrections;
    correcting = now;
    DriveCommand d;
    d.steering = fc.steering;
    d.speed = fc.speed;
    d.direction = fc.direction;
    d.brake = fc.mode == FollowCommand::Mode::kFinished ? 1.0 : 0.0;
    run.drive(d);
  }
  run.settle();
  res.finished = follower.finished();
  SE2 fin = run.state().pose;
  res.keyframe_distance_error = (fin.translation() - start.translation()).norm();
  res.keyframe_heading_error = geometry::wrap_angle(fin.theta() - start.theta());
  if (opt.final_docking && res.finished && !run.state().fault &&
      (res.keyframe_distance_error > opt.docking_distance ||
       std::abs(res.keyframe_heading_error) > opt.docking_heading)) {
    // Arrive driving forward along a short straight, as the car stood at the start.
    const CollisionChecker checker(g, opt.obstacles, 0.02 * g.length);
    PlannerConfig pc;
    PlanResult plan = plan_to_pose(g, fin, start, checker, pc, 0.5 * g.length, Direction::kForward);
    if (!plan.ok) plan = plan_to_pose(g, fin, start, checker, pc, 0.0, Direction::kForward);
    if (plan.ok) {
      PathTracker tr(g, plan.path, TrackerConfig{});
      while (!tr.done() && run.t - t0 < opt.time_limit && !run.state().fault) {
        const auto s = run.state();
        run.drive(tr.update(s.pose, s.speed, s.steering, opt.dt));
      }
      run.settle();
      res.docked = true;
      fin = run.state().pose;
    }
  }
  res.distance_error = (fin.translation() - start.translation()).norm();
  res.heading_error = geometry::wrap_angle(fin.theta() - start.theta());
  res.time = run.t - t0;
  return res;
}

ParkCase generate_case(const camera::VehicleGeometry& g, BayType type, std::uint64_t seed,
                       double aisle_factor) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  auto uni = [&](double a, double b) { return a + (b - a) * u01(rng); };
  // Bays sized from the car: at the ride-on's scale a centred car has 25 cm each side (the
  // paper's 18 cm rule then leaves 7 cm of play); a full-size car keeps the same proportions of
  // its width.
  const double s = g.width / 0.75;
  const double slack = 0.25 * s;
  ParkCase c;
  c.bay.type = type;
  c.bay.id = static_cast<int>(seed % 100000);
  const double side = u01(rng) < 0.5 ? 1.0 : -1.0;  // bays on the left or the right of the aisle
  double along = 0, depth = 0, aisle = 0, slant = 0;
  switch (type) {
    case BayType::kPerpendicular:
      along = g.width + 2 * slack;
      depth = g.length + 2 * slack;
      aisle = 1.25 * g.length + uni(0.0, 0.5) * g.length;
      break;
    case BayType::kParallel:
      along = g.length + uni(0.6, 1.0) * g.length;
      depth = g.width + 2 * slack;
      aisle = 1.2 * g.length;
      break;
    case BayType::kAngled:
      slant = uni(45.0, 60.0) * M_PI / 180;  // split lines against the row
      along = (g.width + 2 * slack) / std::sin(slant);
      depth = g.length + 2 * slack + (g.width + 2 * slack) / std::tan(slant);
      aisle = 1.0 * g.length + uni(0.0, 0.4) * g.length;
      break;
  }
  const double base_aisle = aisle;  // the start's offset does not grow with a wider aisle
  aisle *= aisle_factor;
  // The row runs along +x on the line y = 0; bays extend to `side`.
  const Eigen::Vector2d ex(1, 0);
  const Eigen::Vector2d in = type == BayType::kAngled
                                 ? Eigen::Vector2d(std::cos(slant), side * std::sin(slant))
                                 : Eigen::Vector2d(0, side);
  auto bay_at = [&](int k) {
    Bay b;
    b.type = type;
    const Eigen::Vector2d e0 = ex * (k * along), e1 = ex * ((k + 1) * along);
    const Eigen::Vector2d back = in * depth;
    // Entrance corners, then the back corners going round.
    b.corners = {e0, e1, e1 + back, e0 + back};
    if (side < 0) b.corners = {e1, e0, e0 + back, e1 + back};
    return b;
  };
  const Bay target = bay_at(0);
  c.bay.corners = target.corners;
  // Neighbours: a car in each with probability 0.6, a little off centre.
  for (int k = -3; k <= 3; ++k) {
    if (k == 0 || u01(rng) > 0.6) continue;
    const Bay nb = bay_at(k);
    const SE2 pose = bay_goal(g, nb, u01(rng) < 0.5);
    const Eigen::Vector2d ctr = pose * Eigen::Vector2d(g.footprint_center_x(), 0) +
                                Eigen::Vector2d(uni(-0.3, 0.3), uni(-0.3, 0.3)) * slack;
    c.obstacles.add_box(ctr, pose.theta() + uni(-0.03, 0.03), g.length, g.width);
  }
  // The far side of the aisle: a wall (or a row of parked cars' fronts).
  const double far = -side * aisle;
  c.obstacles.segments.push_back(
      {Eigen::Vector2d(-12 * along, far), Eigen::Vector2d(12 * along, far)});
  // Start in the aisle, heading along the row toward the bay, short of it.
  const double y0 = -side * uni(0.35, 0.6) * base_aisle;
  const double x0 = -uni(1.5, 3.0) * g.length - (type == BayType::kParallel ? along : 0.0);
  c.start = SE2(x0, y0, uni(-4.0, 4.0) * M_PI / 180);
  return c;
}

EvalSummary evaluate_parking(const camera::VehicleGeometry& g, BayType type, int count,
                             std::uint64_t seed, const ParkOptions& opt, double aisle_factor) {
  EvalSummary sum;
  sum.min_margin = std::numeric_limits<double>::infinity();
  for (int i = 0; i < count; ++i) {
    const std::uint64_t case_seed = seed * 1000003ULL + static_cast<std::uint64_t>(i);
    const ParkCase pc = generate_case(g, type, case_seed, aisle_factor);
    KinematicVehicle car(g, pc.start);
    Backend b{&car, [&car](double dt) { car.step(dt); }};
    const ParkResult r = park(g, b, pc.bay, pc.obstacles, opt);
    ++sum.runs;
    if (r.success) ++sum.successes;
    if (r.paper_rule) ++sum.paper_rule_successes;
    sum.max_plan_ms = std::max(sum.max_plan_ms, r.plan_ms);
    sum.mean_plan_ms += r.plan_ms / count;
    if (r.collision) ++sum.collisions;
    if (r.planned) ++sum.planned;
    if (r.plan_method == "hybrid_astar") ++sum.hybrid;
    sum.max_heading_error = std::max(sum.max_heading_error, std::abs(r.heading_error));
    sum.mean_heading_error += std::abs(r.heading_error) / count;
    sum.mean_margin += r.margin / count;
    sum.min_margin = std::min(sum.min_margin, r.margin);
    sum.mean_time += r.time / count;
    sum.mean_gear_changes += static_cast<double>(r.gear_changes) / count;
    if (!r.success) sum.failures.push_back(std::to_string(case_seed) + ": " + r.failure);
  }
  return sum;
}

}  // namespace valet::motion
