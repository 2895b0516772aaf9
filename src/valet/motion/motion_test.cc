#include <gtest/gtest.h>

#include <cmath>

#include "valet/camera/rig.h"
#include "valet/motion/arrow_driver.h"
#include "valet/motion/closed_loop.h"
#include "valet/motion/collision.h"
#include "valet/motion/kinematic_vehicle.h"
#include "valet/motion/parking_routine.h"
#include "valet/motion/planner.h"
#include "valet/motion/route_follower.h"
#include "valet/motion/tracker.h"

namespace valet::motion {
namespace {

camera::VehicleGeometry rideon() {
  camera::VehicleGeometry g;
  g.length = 1.2;
  g.width = 0.75;
  g.wheelbase = 0.8;
  g.track = 0.62;
  g.front_overhang = 0.22;
  g.rear_overhang = 0.18;
  g.max_steer = 25 * M_PI / 180;
  return g;
}

// A bay `width` x `depth` m with its entrance on y = 0, going in along +y.
Bay rect_bay(double width, double depth) {
  Bay b;
  b.corners = {Eigen::Vector2d(0, 0), Eigen::Vector2d(width, 0), Eigen::Vector2d(width, depth),
               Eigen::Vector2d(0, depth)};
  return b;
}

// ---- route following -------------------------------------------------------------------------

TEST(RouteFollowing, ProjectionSortsByIdAndDropsHeight) {
  std::vector<Keyframe> k{{2, {1, -5, 3}}, {0, {0, 7, 0}}, {1, {2, 0, 1}}};
  const auto cam = project_keyframes(k, MapConvention::kCameraYDown);
  ASSERT_EQ(cam.size(), 3u);
  EXPECT_EQ(cam[0], Eigen::Vector2d(0, 0));   // id 0, its height 7 ignored
  EXPECT_EQ(cam[1], Eigen::Vector2d(1, -2));  // z forward, -x left
  EXPECT_EQ(cam[2], Eigen::Vector2d(3, -1));
  const auto up = project_keyframes(k, MapConvention::kZUp);
  EXPECT_EQ(up[2], Eigen::Vector2d(1, -5));
}

TEST(RouteFollowing, TurningRadiusIsTheSmallestCircle) {
  std::vector<Eigen::Vector2d> pts;
  for (int i = 0; i < 6; ++i) pts.emplace_back(i * 0.5, 0.0);  // straight: no circle
  for (int i = 1; i <= 6; ++i) {
    const double a = i * 0.2;
    pts.emplace_back(2.5 + 2.0 * std::sin(a), 2.0 - 2.0 * std::cos(a));  // radius 2
  }
  EXPECT_NEAR(route_turning_radius(pts), 2.0, 1e-9);
  EXPECT_GT(mean_spacing(pts), 0.39);
  EXPECT_TRUE(std::isinf(route_turning_radius({{0, 0}, {1, 0}, {2, 0}})));
}

TEST(RouteFollowing, UnreachableAreaIsTheTwoTouchingCircles) {
  EXPECT_TRUE(in_unreachable_area({0.1, 0.5}, 1.0));
  // Within the arrival tolerance of a reachable point it does not count.
  EXPECT_TRUE(in_unreachable_area({0.3, 0.06}, 1.7));
  EXPECT_FALSE(in_unreachable_area({0.3, 0.06}, 1.7, 0.3));
  EXPECT_TRUE(in_unreachable_area({0.3, 0.9}, 1.7, 0.3));
  EXPECT_TRUE(in_unreachable_area({0.1, -0.5}, 1.0));
  EXPECT_FALSE(in_unreachable_area({2.0, 0.0}, 1.0));  // straight ahead
  EXPECT_FALSE(in_unreachable_area({0.5, 2.5}, 1.0));  // beyond the circle
}

TEST(RouteFollowing, PassedAndReachedKeyframesAreSkipped) {
  const auto g = rideon();
  std::vector<Eigen::Vector2d> pts;
  for (int i = 0; i < 10; ++i) pts.emplace_back(i * 0.4, 0.0);
  RouteFollower f(pts, g);
  EXPECT_NEAR(f.arrival_radius(), 0.4, 1e-12);
  // Standing at x = 1.3: keyframes 0..3 are behind (passed), 4 is at 0.3 m < 0.4 (reached).
  const FollowCommand c = f.update(SE2(1.3, 0, 0));
  EXPECT_EQ(c.target, 5);
  EXPECT_EQ(c.mode, FollowCommand::Mode::kDriving);
  EXPECT_EQ(c.direction, Direction::kForward);
  EXPECT_NEAR(c.steering, 0.0, 1e-9);
}

TEST(RouteFollowing, KeyframeInUnreachableAreaOnTheLeftReversesToTheRight) {
  const auto g = rideon();
  // Keyframes 1 m apart, the second sharply to the left of the vehicle.
  std::vector<Eigen::Vector2d> pts{{0, 0}, {0.5, 1.3}};
  for (int i = 1; i <= 8; ++i) pts.emplace_back(0.5, 1.3 + 0.3 * i);
  RouteFollower f(pts, g);
  const double r = f.unreachable_radius();
  EXPECT_GE(r, g.min_turning_radius());
  FollowCommand c = f.update(SE2(0.0, 0.0, 0.0));  // keyframe 0 reached at once
  EXPECT_EQ(c.target, 1);
  EXPECT_EQ(c.mode, FollowCommand::Mode::kCorrecting);
  EXPECT_EQ(c.direction, Direction::kReverse);
  EXPECT_LT(c.steering, 0.0);  // wheels to the right
  // Mirrored: to the right → wheels left.
  std::vector<Eigen::Vector2d> mirrored;
  for (const auto& p : pts) mirrored.emplace_back(p.x(), -p.y());
  RouteFollower m(mirrored, g);
  c = m.update(SE2(0.0, 0.0, 0.0));
  EXPECT_EQ(c.mode, FollowCommand::Mode::kCorrecting);
  EXPECT_GT(c.steering, 0.0);
  // Reversing like this swings the nose toward the keyframe until it leaves the area.
  KinematicVehicle car(g, SE2(0, 0, 0));
  RouteFollower f2(pts, g);
  int reversing = 0;
  for (int i = 0; i < 3000 && !f2.finished(); ++i) {
    c = f2.update(car.pose());
    if (c.mode == FollowCommand::Mode::kCorrecting) ++reversing;
    DriveCommand d{c.steering, c.speed, c.direction,
                   c.mode == FollowCommand::Mode::kFinished ? 1.0 : 0.0};
    car.send(to_vehicle_command(d, 0));
    car.step(0.02);
  }
  EXPECT_GT(reversing, 0);
  EXPECT_TRUE(f2.finished());
  EXPECT_LT((car.pose().translation() - pts.back()).norm(), 0.1);
}

// A keyframe the car falls back into the unreachable area of on every approach (beside the line
// it comes back on) is given up after max_corrections reverses, for the next one.
TEST(RouteFollowing, KeyframeUnreachableOnEveryApproachIsGivenUp) {
  const auto g = rideon();
  std::vector<Eigen::Vector2d> pts{{0, 0}, {0.3, 0.5}};
  for (int i = 0; i < 9; ++i) pts.emplace_back(1.5 + 0.3 * i, 0.5);
  RouteFollowerConfig cfg;
  RouteFollower f(pts, g, cfg);
  ASSERT_LT(f.arrival_radius(), 0.5);
  const SE2 beside(0, 0, 0), back(-2.0, 0.5, 0);  // keyframe 1 in the area / straight ahead
  for (int k = 0; k < cfg.max_corrections; ++k) {
    FollowCommand c = f.update(beside);
    EXPECT_EQ(c.target, 1);
    EXPECT_EQ(c.mode, FollowCommand::Mode::kCorrecting) << k;
    c = f.update(back);
    EXPECT_EQ(c.mode, FollowCommand::Mode::kDriving) << k;
  }
  const FollowCommand c = f.update(beside);
  EXPECT_EQ(c.target, 2);
  EXPECT_EQ(c.mode, FollowCommand::Mode::kDriving);
  EXPECT_EQ(c.direction, Direction::kForward);
}

TEST(RouteFollowing, FollowAndReturnAtPaperScale) {
  const auto g = rideon();
  KinematicVehicle car(g, SE2(0, 0, 0));
  Backend b{&car, [&car](double dt) { car.step(dt); }};
  // A lap with a long straight into the start, as a driver would close a loop.
  const std::vector<Eigen::Vector2d> lap{{4, 0},  {7, 0.5},  {8, 2.5},  {7, 4.5},  {4, 5},
                                         {-4, 5}, {-7, 4.5}, {-8, 2.5}, {-7, 0.5}, {-5, 0}};
  const FollowResult r = follow_and_return(g, b, lap, {});
  EXPECT_TRUE(r.finished);
  EXPECT_GT(r.keyframes, 20);
  EXPECT_LT(r.distance_error, 0.03);
  EXPECT_LT(std::abs(r.heading_error), 2.0 * M_PI / 180);
  // On this lap the keyframes alone already meet the targets (a long straight into the start).
  EXPECT_LT(r.keyframe_distance_error, 0.03);
  EXPECT_LT(std::abs(r.keyframe_heading_error), 2.0 * M_PI / 180);
}

// ---- before loop closure -----------------------------------------------------------------------

TEST(ArrowDriver, TurnsNinetyDegreesAndIgnoresArrowsWhileTurning) {
  const auto g = rideon();
  ArrowDriver d(g);
  KinematicVehicle car(g, SE2(0, 0, 0.05));
  auto step = [&](ArrowCommand a) {
    const auto o = d.update(car.pose().theta(), a);
    car.send(to_vehicle_command({o.steering, o.speed, Direction::kForward, 0.0}, 0));
    car.step(0.02);
    return o;
  };
  auto o = step(ArrowCommand::kNone);
  EXPECT_TRUE(o.arrows_enabled);
  EXPECT_EQ(o.steering, 0.0);  // holds the first heading
  ArrowDriver hold(g);
  hold.update(0.0, ArrowCommand::kNone);
  EXPECT_LT(hold.update(0.1, ArrowCommand::kNone).steering, 0.0);  // drifted left: steer right
  o = step(ArrowCommand::kLeft);
  EXPECT_EQ(d.state(), ArrowDriver::State::kTurningLeft);
  EXPECT_FALSE(o.arrows_enabled);
  EXPECT_GT(o.steering, 0.0);
  for (int i = 0; i < 5; ++i) step(ArrowCommand::kRight);  // ignored mid-turn
  EXPECT_EQ(d.state(), ArrowDriver::State::kTurningLeft);
  for (int i = 0; i < 2000 && d.state() != ArrowDriver::State::kStraight; ++i) {
    step(ArrowCommand::kNone);
  }
  EXPECT_EQ(d.turns(), 1);
  for (int i = 0; i < 300; ++i) o = step(ArrowCommand::kNone);
  EXPECT_TRUE(o.arrows_enabled);
  EXPECT_NEAR(geometry::wrap_angle(car.pose().theta() - (0.05 + M_PI / 2)), 0.0, 0.02);
}

// ---- the paper's routine ------------------------------------------------------------------------

TEST(ParkingRoutine, ForwardDistanceComesFromTheGeometry) {
  const auto g = rideon();
  const RoutineGeometry r = routine_geometry(g);
  EXPECT_NEAR(r.turn_radius, 0.8 / std::tan(25 * M_PI / 180), 1e-12);
  EXPECT_NEAR(r.forward_distance, 1.80, 0.01);  // the paper's "approximately 1.8 m"
  camera::VehicleGeometry big = g;
  big.wheelbase = 2.8;
  big.max_steer = 35 * M_PI / 180;
  EXPECT_NEAR(routine_geometry(big).forward_distance, M_PI / 3 * 2.8 / std::tan(big.max_steer),
              1e-12);
}

TEST(ParkingRoutine, StepsInOrderIntoBaysOnEitherSide) {
  const auto g = rideon();
  for (std::uint64_t seed : {1000003ULL, 1000005ULL}) {  // one left, one right bay
    ParkCase pc = generate_case(g, BayType::kPerpendicular, seed, 2.5);
    KinematicVehicle car(g, pc.start);
    Backend b{&car, [&car](double dt) { car.step(dt); }};
    ParkOptions o;
    o.method = Method::kPaper;
    o.max_heading_error = 3 * M_PI / 180;
    const ParkResult r = park(g, b, pc.bay, pc.obstacles, o);
    EXPECT_FALSE(r.collision) << seed;
    EXPECT_GT(r.margin, 0.0) << seed;
    EXPECT_LT(std::abs(r.heading_error), 3 * M_PI / 180) << seed;
    EXPECT_EQ(r.gear_changes, 1) << seed;  // forward arc, then reverse
    // Straightening early by the wheels' return time removes most of the heading error.
    KinematicVehicle car2(g, pc.start);
    Backend b2{&car2, [&car2](double dt) { car2.step(dt); }};
    o.routine_steer_rate = 1.0;  // KinematicVehicle's steering rate
    const ParkResult r2 = park(g, b2, pc.bay, pc.obstacles, o);
    EXPECT_LT(std::abs(r2.heading_error), 0.6 * std::abs(r.heading_error)) << seed;
    EXPECT_GE(r2.margin, r2.required_margin) << seed;
  }
}

TEST(ParkingRoutine, StraightensOnSlopeMatchAndStopsOnGap) {
  const auto g = rideon();
  ParkingRoutine r(g, Side::kLeft, 0.0, 0.0);
  RoutineInputs in;
  in.steering = -r.geometry().turn_radius;  // nonsense until the wheels are there
  DriveCommand c = r.update(in);
  EXPECT_EQ(r.step(), ParkingRoutine::Step::kSteerAway);
  EXPECT_LT(c.steering, 0.0);  // away from a bay on the left
  in.steering = -g.max_steer;
  c = r.update(in);
  EXPECT_EQ(r.step(), ParkingRoutine::Step::kForward);
  in.pose = SE2(5, -5, -1.2);  // far past the destination
  r.update(in);
  EXPECT_EQ(r.step(), ParkingRoutine::Step::kReverseTurn);
  in.steering = g.max_steer;
  in.left_slope = 0.2;
  c = r.update(in);  // settles: wheels at the bay side
  c = r.update(in);
  EXPECT_EQ(c.direction, Direction::kReverse);
  EXPECT_GT(c.steering, 0.0);
  in.left_slope = -0.01;  // crossed the recorded slope between frames
  c = r.update(in);
  EXPECT_EQ(r.step(), ParkingRoutine::Step::kReverseStraight);
  EXPECT_EQ(c.steering, 0.0);
  in.rear_gap = 0.5;
  r.update(in);
  EXPECT_EQ(r.step(), ParkingRoutine::Step::kReverseStraight);
  in.rear_gap = 0.05;
  c = r.update(in);
  EXPECT_TRUE(r.done());
  EXPECT_EQ(c.brake, 1.0);
}

// ---- collision, planner, tracker
// -----------------------------------------------------------------

TEST(Collision, FootprintAgainstBoxesAndSegments) {
  const auto g = rideon();
  Obstacles o;
  o.add_box({3, 0}, 0.3, 1, 1);
  o.segments.push_back({Eigen::Vector2d(-1, 1), Eigen::Vector2d(1, 1)});
  CollisionChecker c(g, o, 0.0);
  EXPECT_FALSE(c.collides(SE2(0, 0, 0)));
  EXPECT_TRUE(c.collides(SE2(1.8, 0, 0)));  // nose in the box
  EXPECT_TRUE(c.collides(SE2(0, 0.7, 0)));  // left side over the segment
  EXPECT_NEAR(c.clearance(SE2(0, 0, 0)), 1.0 - 0.375, 1e-9);
  const Bay bay = rect_bay(1.25, 1.7);
  const SE2 goal = bay_goal(g, bay, true);
  EXPECT_NEAR(goal.theta(), -M_PI / 2, 1e-12);
  EXPECT_NEAR(bay_margin(g, goal, bay), 0.25, 1e-9);
  EXPECT_NEAR(required_margin(g, bay), 0.18, 1e-9);  // the paper's rule at paper scale
}

// An angled bay's axis read from inside: the entrance stays (it runs along the row), the back
// stays as far across it; turned rigidly, the entrance would turn too.
TEST(Collision, AxisSwungKeepsTheEntranceAndTheDepthAcross) {
  auto dir = [](double deg) {
    return Eigen::Vector2d(std::cos(deg * M_PI / 180), std::sin(deg * M_PI / 180));
  };
  Bay b;
  b.type = BayType::kAngled;
  const Eigen::Vector2d c0(0, 0), c1(3, 0);
  const double along = 5.0 / std::sin(55 * M_PI / 180);
  b.corners = {c0, c1, c1 + along * dir(55), c0 + along * dir(55)};
  EXPECT_NEAR(b.depth_across(), 5.0, 1e-9);
  const Bay s = with_axis_swung(b, 2.0 * dir(58));
  EXPECT_NEAR((s.corners[0] - c0).norm(), 0.0, 1e-9);
  EXPECT_NEAR((s.corners[1] - c1).norm(), 0.0, 1e-9);
  EXPECT_NEAR(s.axis().dot(dir(58)), 1.0, 1e-9);
  EXPECT_NEAR(s.depth_across(), 5.0, 1e-9);
  const Bay r = with_axis(b, dir(58));
  EXPECT_GT((r.corners[1] - c1).norm(), 0.05);
  // Read from inside: the angled bay swings, a perpendicular one turns rigidly.
  EXPECT_NEAR((with_axis_seen(b, dir(58)).corners[1] - c1).norm(), 0.0, 1e-9);
  Bay p = b;
  p.type = BayType::kPerpendicular;
  EXPECT_NEAR((with_axis_seen(p, dir(58)).corners[1] - r.corners[1]).norm(), 0.0, 1e-9);
}

TEST(Collision, FreeMarginCountsTheGrownCorner) {
  const auto g = rideon();  // footprint x in [-0.18, 1.02], y in [-0.375, 0.375] at the origin
  Obstacles o;
  // A post 0.2 m off the front-left corner along the diagonal: the footprint grown by m reaches
  // it, with its square corner, at m = 0.2 / sqrt(2).
  const Eigen::Vector2d corner(1.02, 0.375);
  const Eigen::Vector2d post = corner + 0.2 * Eigen::Vector2d(1, 1).normalized();
  o.polygons.push_back({post, post + Eigen::Vector2d(0.1, 0), post + Eigen::Vector2d(0.1, 0.1),
                        post + Eigen::Vector2d(0, 0.1)});
  EXPECT_NEAR(CollisionChecker(g, o, 0.0).clearance(SE2(0, 0, 0)), 0.2, 1e-9);
  EXPECT_NEAR(free_margin(g, o, SE2(0, 0, 0), 0.5), 0.2 / std::sqrt(2.0), 2e-3);
  EXPECT_DOUBLE_EQ(free_margin(g, o, SE2(0, 0, 0), 0.1), 0.1);      // free at the most asked for
  EXPECT_DOUBLE_EQ(free_margin(g, o, SE2(0.2, 0.2, 0), 0.5), 0.0);  // on the post
}

TEST(Planner, HybridAStarTurnsAroundInANarrowCorridor) {
  const auto g = rideon();
  Obstacles o;  // 2 m wide: no single Reeds-Shepp curve turns the car round
  o.segments.push_back({Eigen::Vector2d(-10, 1.0), Eigen::Vector2d(10, 1.0)});
  o.segments.push_back({Eigen::Vector2d(-10, -1.0), Eigen::Vector2d(10, -1.0)});
  CollisionChecker ck(g, o, 0.02);
  const PlanResult r = plan_to_pose(g, SE2(0, 0, 0), SE2(0.3, 0, M_PI), ck, {});
  ASSERT_TRUE(r.ok) << r.failure;
  EXPECT_EQ(r.method, "hybrid_astar");
  EXPECT_GE(r.path.gear_changes(), 2);
  EXPECT_FALSE(ck.collides(r.path, 0.02));
  EXPECT_NEAR((r.path.end().translation() - Eigen::Vector2d(0.3, 0)).norm(), 0.0, 1e-6);
  EXPECT_NEAR(geometry::wrap_angle(r.path.end().theta() - M_PI), 0.0, 1e-6);
}

TEST(Planner, FreeCurveWhenOneExistsElseHybridAStar) {
  const auto g = rideon();
  const Bay bay = rect_bay(1.25, 1.7);
  Obstacles open;
  PlannerConfig reverse_only;
  reverse_only.allow_forward_in = false;
  PlanResult r = plan_parking(g, SE2(-3, -1, 0), bay, open, reverse_only);
  ASSERT_TRUE(r.ok) << r.failure;
  EXPECT_EQ(r.method, "reeds_shepp");
  EXPECT_TRUE(r.reversed_in);
  EXPECT_NEAR((r.path.end().translation() - bay_goal(g, bay, true).translation()).norm(), 0.0,
              1e-6);
  // The last stretch is the straight into the bay, reversing.
  EXPECT_EQ(r.path.segments.back().direction, Direction::kReverse);
  EXPECT_NEAR(r.path.segments.back().points.back().kappa, 0.0, 1e-12);
}

TEST(Tracker, StopsOnTheEndOfAReversePath) {
  const auto g = rideon();
  const Bay bay = rect_bay(1.25, 1.7);
  const PlanResult r = plan_parking(g, SE2(-2.5, -1.2, 0.05), bay, {});
  ASSERT_TRUE(r.ok);
  for (TrackingLaw law : {TrackingLaw::kRearWheelFeedback, TrackingLaw::kPurePursuit}) {
    KinematicVehicle car(g, SE2(-2.5, -1.2, 0.05));
    TrackerConfig tc;
    tc.law = law;
    tc.max_steer_rate = 1.5;
    PathTracker t(g, r.path, tc);
    for (int i = 0; i < 5000 && !t.done(); ++i) {
      car.send(to_vehicle_command(t.update(car.pose(), car.speed(), car.steering(), 0.02), 0));
      car.step(0.02);
    }
    ASSERT_TRUE(t.done());
    EXPECT_LT((car.pose().translation() - r.goal.translation()).norm(), 0.05);
    EXPECT_LT(std::abs(geometry::wrap_angle(car.pose().theta() - r.goal.theta())),
              2.0 * M_PI / 180);
  }
}

TEST(Evaluation, PlannerParksEveryBayTypeOnASmallSample) {
  const auto g = rideon();
  for (BayType t : {BayType::kPerpendicular, BayType::kParallel, BayType::kAngled}) {
    const EvalSummary s = evaluate_parking(g, t, 8, 42, {});
    EXPECT_EQ(s.successes, s.runs)
        << bay_type_name(t) << ": " << (s.failures.empty() ? "" : s.failures[0]);
    EXPECT_EQ(s.collisions, 0);
    EXPECT_LE(s.max_heading_error, 1.5 * M_PI / 180);
  }
}

TEST(Path, SplitLastSegmentKeepsThePathWhole) {
  Path p;
  PathSegment a, b;
  a.direction = Direction::kForward;
  b.direction = Direction::kReverse;
  const SE2 start(1.0, 2.0, 0.3);
  for (int i = 0; i <= 50; ++i) a.points.push_back({arc_step(start, 0.02 * i, 0.0), 0.0, 0.02 * i});
  const SE2 mid = a.points.back().pose;
  for (int i = 0; i <= 150; ++i) {
    b.points.push_back({arc_step(mid, -0.02 * i, 0.2), 0.2, 0.02 * i});
  }
  p.segments = {a, b};
  const auto [head, tail] = split_last_segment(p, 1.0);
  ASSERT_EQ(head.segments.size(), 2u);
  ASSERT_EQ(tail.segments.size(), 1u);
  EXPECT_NEAR(head.segments.back().length(), 2.0, 0.021);
  EXPECT_NEAR(head.length() + tail.length(), p.length(), 1e-9);
  EXPECT_EQ(tail.segments[0].direction, Direction::kReverse);
  EXPECT_NEAR(tail.segments[0].points.front().s, 0.0, 1e-12);
  const SE2 h = head.end(), t0 = tail.segments[0].points.front().pose;
  EXPECT_LT((h.translation() - t0.translation()).norm(), 1e-12);
  EXPECT_LT((tail.end().translation() - p.end().translation()).norm(), 1e-12);
  // Longer than the segment: its first two points stay, the rest is the tail.
  const auto [h2, t2] = split_last_segment(p, 10.0);
  EXPECT_EQ(h2.segments.back().points.size(), 2u);
  EXPECT_NEAR(h2.length() + t2.length(), p.length(), 1e-9);
}

camera::VehicleGeometry passenger() {
  camera::VehicleGeometry g;
  g.length = 4.7;
  g.width = 1.85;
  g.wheelbase = 2.8;
  g.track = 1.6;
  g.front_overhang = 0.95;
  g.rear_overhang = 0.95;
  g.max_steer = 35 * M_PI / 180;
  return g;
}

// park() on the kinematic vehicle from the case's start into `planned`: the result, and the
// pose the car ends at.
std::pair<ParkResult, SE2> park_kinematic(const camera::VehicleGeometry& g, const ParkCase& pc,
                                          const Bay& planned, const ParkOptions& o) {
  KinematicVehicle car(g, pc.start);
  Backend b{&car, [&car](double dt) { car.step(dt); }};
  const ParkResult r = park(g, b, planned, pc.obstacles, o);
  return {r, car.state().pose};
}

// The bay planned for is 0.35 m shallower than the painted one (its back unseen from the aisle):
// centred in it, the car ends outside the painted bay's margin. A second look from inside gives
// the depth, read the other way round (entrance at the back), and the car is corrected onto it.
TEST(Park, SecondLookFromInsideTheBayGivesItsDepth) {
  const auto g = passenger();
  ParkCase pc = generate_case(g, BayType::kPerpendicular, 1000003ULL);
  const Bay painted = pc.bay;
  const Bay planned = with_back_at(painted, painted.depth() - 0.35);
  auto run = [&](const ParkOptions& o) {
    const auto [r, fin] = park_kinematic(g, pc, planned, o);
    return std::make_pair(r, bay_margin(g, fin, painted));
  };
  ParkOptions o;
  o.look_short = 0;  // at the goal only (EarlyLookSeesABackTheGoalWouldCover: before it too)
  const auto [blind, blind_margin] = run(o);
  ASSERT_TRUE(blind.completed) << blind.failure;
  EXPECT_FALSE(blind.looked_again);
  EXPECT_LT(blind_margin, required_margin(g, painted));
  int looks = 0;
  o.look_again = [&](const SE2&) -> std::optional<Bay> {
    ++looks;
    Bay flipped = painted;
    flipped.corners = {painted.corners[2], painted.corners[3], painted.corners[0],
                       painted.corners[1]};
    return flipped;
  };
  const auto [seen, seen_margin] = run(o);
  EXPECT_EQ(looks, 1);
  ASSERT_TRUE(seen.looked_again) << seen.failure;
  for (int i = 0; i < 4; ++i) EXPECT_LT((seen.bay.corners[i] - painted.corners[i]).norm(), 1e-9);
  EXPECT_GE(seen.replans, 1);
  EXPECT_GE(seen_margin, required_margin(g, painted));
  EXPECT_TRUE(seen.success) << seen.failure;
  // A look at some other bay (a car length along the row) is not taken.
  o.look_again = [&](const SE2&) -> std::optional<Bay> {
    Bay other = painted;
    const Eigen::Vector2d along = (painted.corners[1] - painted.corners[0]).normalized();
    for (auto& c : other.corners) c += g.length * along;
    return other;
  };
  const auto [other, other_margin] = run(o);
  EXPECT_FALSE(other.looked_again);
  EXPECT_NEAR(other_margin, blind_margin, 0.02);
}

// The bay planned for is deeper than the painted one: at the goal the car's rear stands 0.1 m
// from the painted back, where the cameras cannot see it (the blind region under and just
// behind the car, 0.3 m here). A first look short of the goal still sees it.
TEST(Park, EarlyLookSeesABackTheGoalWouldCover) {
  const auto g = passenger();
  ParkCase pc = generate_case(g, BayType::kPerpendicular, 1000003ULL);
  const Bay painted = pc.bay;
  const double extra = painted.depth() - g.length - 0.2;
  ASSERT_GT(extra, 0.2);
  const Bay planned = with_back_at(painted, painted.depth() + extra);
  int looks = 0, seen_looks = 0;
  ParkOptions o;
  o.look_again = [&](const SE2& pose) -> std::optional<Bay> {
    ++looks;
    // The car backs in: its rear is rear_overhang behind the axle, against the heading.
    const Eigen::Vector2d back(-std::cos(pose.theta()), -std::sin(pose.theta()));
    const double behind = back.dot(painted.back_mid() - pose.translation()) - g.rear_overhang;
    if (behind < 0.3) return std::nullopt;
    ++seen_looks;
    return painted;
  };
  auto run = [&](double look_short) {
    looks = seen_looks = 0;
    o.look_short = look_short;
    const auto [r, fin] = park_kinematic(g, pc, planned, o);
    return std::make_pair(r, bay_margin(g, fin, painted));
  };
  const auto [late, late_margin] = run(0.0);
  ASSERT_TRUE(late.completed) << late.failure;
  EXPECT_EQ(looks, 1);
  EXPECT_EQ(seen_looks, 0);
  EXPECT_FALSE(late.looked_again);
  EXPECT_LT(late_margin, required_margin(g, painted));
  const auto [early, early_margin] = run(0.25);
  ASSERT_TRUE(early.completed) << early.failure;
  EXPECT_EQ(looks, 2);       // short of the goal, and at it
  EXPECT_EQ(seen_looks, 2);  // the corrected goal leaves the back in view
  EXPECT_TRUE(early.looked_again);
  EXPECT_GE(early_margin, required_margin(g, painted));
  EXPECT_TRUE(early.success) << early.failure;
}

// The bay planned for has its axis 3 degrees off the painted one (the looks from the aisle saw
// it obliquely); the look from inside gives the painted axis, and the car ends square in it.
TEST(Park, LookFromInsideTurnsTheBayToTheAxisSeen) {
  const auto g = passenger();
  ParkCase pc = generate_case(g, BayType::kPerpendicular, 1000003ULL);
  const Bay painted = pc.bay;
  const Eigen::Rotation2Dd off(3.0 * M_PI / 180.0);
  const Bay planned = with_axis(painted, off * painted.axis());
  EXPECT_NEAR(std::acos(planned.axis().dot(painted.axis())), 3.0 * M_PI / 180.0, 1e-9);
  EXPECT_LT((planned.entrance_mid() - painted.entrance_mid()).norm(), 1e-9);
  auto run = [&](bool look) {
    ParkOptions o;
    if (look) o.look_again = [&](const SE2&) -> std::optional<Bay> { return painted; };
    const auto [r, fin] = park_kinematic(g, pc, planned, o);
    const Eigen::Vector2d h(std::cos(fin.theta()), std::sin(fin.theta()));
    return std::make_pair(r, std::acos(std::min(1.0, std::abs(h.dot(painted.axis())))));
  };
  const auto [blind, blind_off] = run(false);
  ASSERT_TRUE(blind.completed) << blind.failure;
  EXPECT_GT(blind_off, 2.0 * M_PI / 180.0);
  const auto [seen, seen_off] = run(true);
  ASSERT_TRUE(seen.completed) << seen.failure;
  EXPECT_TRUE(seen.looked_again);
  EXPECT_LT(seen_off, 0.75 * M_PI / 180.0);
  EXPECT_LT(std::acos(std::min(1.0, seen.bay.axis().dot(painted.axis()))), 1e-6);
}

// A bay that leaves its parked car less room than the planning margin (a kerb just behind it)
// is still planned for: the margin shrinks to what the goal leaves.
TEST(Planner, BayTighterThanTheMarginIsPlannedWithTheRoomItLeaves) {
  const auto g = passenger();
  ParkCase pc = generate_case(g, BayType::kPerpendicular, 1000003ULL);
  const Eigen::Vector2d ax = pc.bay.axis();
  const double d = pc.bay.depth();
  Bay tight = pc.bay;
  tight.corners[2] -= (d - 4.9) * ax;  // 0.1 m each end for the 4.7 m car
  tight.corners[3] -= (d - 4.9) * ax;
  // A kerb 0.1 m thick right behind the bay's back.
  const Eigen::Vector2d across = (tight.corners[1] - tight.corners[0]).normalized();
  Obstacles obs = pc.obstacles;
  const Eigen::Vector2d b0 = tight.corners[3] - 2.0 * across, b1 = tight.corners[2] + 2.0 * across;
  obs.polygons.push_back({b0 + 0.02 * ax, b1 + 0.02 * ax, b1 + 0.12 * ax, b0 + 0.12 * ax});
  PlannerConfig cfg;
  const PlanResult r = plan_parking(g, pc.start, tight, obs, cfg);
  EXPECT_TRUE(r.ok) << r.failure;
  const CollisionChecker exact(g, obs, 0.0);
  EXPECT_FALSE(exact.collides(r.path, 0.02));
}

// The passenger car reversed into a 2.5 x 5.0 m bay off an open aisle (y < 0) whose centred goal
// stands in an obstacle: the plan must be free of it. Returns the goal's move from the centred one.
Eigen::Vector2d goal_move_around(const Obstacles& obs, const Bay& bay, double* end_margin,
                                 double* centred_margin) {
  const auto g = passenger();
  const CollisionChecker exact(g, obs, 0.0);
  const SE2 centred = bay_goal(g, bay, true);
  EXPECT_TRUE(exact.collides(centred)) << "the test no longer builds the case it guards";
  PlannerConfig cfg;
  cfg.allow_forward_in = false;
  const PlanResult r = plan_parking(g, SE2(-6, -3, 0), bay, obs, cfg);
  EXPECT_TRUE(r.ok) << r.failure;
  if (!r.ok) return Eigen::Vector2d::Zero();
  EXPECT_FALSE(exact.collides(r.path, 0.02));
  *end_margin = bay_margin(g, r.path.end(), bay);
  *centred_margin = bay_margin(g, centred, bay);
  return r.path.end().translation() - centred.translation();
}

// A pillar 0.8 m square on the bay's back corner, a quarter of it inside the bay: the centred
// car's rear corner stands in it. The goal moves across, away from it, still well inside.
TEST(Planner, PillarInTheBaysCornerMovesTheGoalAcross) {
  const Bay bay = rect_bay(2.5, 5.0);
  Obstacles obs;
  obs.add_box(bay.corners[2], 0.0, 0.8, 0.8);
  double end_margin = 0, centred_margin = 0;
  const Eigen::Vector2d shift = goal_move_around(obs, bay, &end_margin, &centred_margin);
  EXPECT_LT(shift.x(), -0.05);
  EXPECT_LT(std::abs(shift.y()), 0.05);
  EXPECT_GE(end_margin, 0.8 * centred_margin - 1e-9);
}

// A bay planned 5.0 m deep with a wall 4.75 m in (the cameras' nominal depth, a shallower bay):
// the centred car stands 0.1 m in the wall, and keeping 0.8 of its margin frees nothing. Any
// pose inside the lines will do: the goal moves out towards the entrance, and a plan is found.
TEST(Planner, WallInsideABayPlannedTooDeepMovesTheGoalOut) {
  const Bay bay = rect_bay(2.5, 5.0);
  Obstacles obs;
  obs.add_box({1.25, 4.75 + 0.2}, 0.0, 6.0, 0.4);
  double end_margin = 0, centred_margin = 0;
  const Eigen::Vector2d shift = goal_move_around(obs, bay, &end_margin, &centred_margin);
  EXPECT_LT(shift.y(), -0.08);
  EXPECT_GE(end_margin, 0.0);
}

TEST(Chooser, PaperRoutineOnlyWhereItFits) {
  const auto g = rideon();
  const ParkCase wide = generate_case(g, BayType::kPerpendicular, 1000003ULL, 2.5);
  EXPECT_EQ(choose_method(g, wide.start, wide.bay, wide.obstacles), Method::kPaper);
  const ParkCase narrow = generate_case(g, BayType::kPerpendicular, 1000003ULL, 1.0);
  EXPECT_EQ(choose_method(g, narrow.start, narrow.bay, narrow.obstacles), Method::kPlanner);
  const ParkCase par = generate_case(g, BayType::kParallel, 1000003ULL, 2.5);
  EXPECT_EQ(choose_method(g, par.start, par.bay, par.obstacles), Method::kPlanner);
}

}  // namespace
}  // namespace valet::motion
