#include <gtest/gtest.h>

#include <cmath>

#include "valet/sim/sim_vehicle.h"
#include "valet/vehicle/command.h"

namespace valet::sim {
namespace {

using vehicle::Gear;
using vehicle::VehicleCommand;

camera::VehicleGeometry car() {
  camera::VehicleGeometry g;
  g.length = 1.2;
  g.width = 0.75;
  g.wheelbase = 0.8;
  g.front_overhang = 0.22;
  g.rear_overhang = 0.18;
  g.max_steer = 25 * M_PI / 180;
  return g;
}

VehicleCommand cmd(double steer, double speed, Gear gear, double brake = 0) {
  VehicleCommand c;
  c.steering = steer;
  c.speed = speed;
  c.gear = gear;
  c.brake = brake;
  return c;
}

TEST(SimVehicle, ConstantSteeringArcHasBicycleRadius) {
  const double delta = 0.3;
  SimVehicle v(car(), limits_for(car()), geometry::SE2());
  v.send(cmd(delta, 0.5, Gear::kForward));
  v.step(3.0);  // steering and speed settle
  std::vector<Eigen::Vector2d> p;
  for (int i = 0; i < 3; ++i) {
    p.push_back(v.pose().translation());
    v.step(1.0);
  }
  // Circumradius of three points on the arc.
  const double a = (p[1] - p[0]).norm(), b = (p[2] - p[1]).norm(), c = (p[2] - p[0]).norm();
  const Eigen::Vector2d u = p[1] - p[0], w = p[2] - p[0];
  const double area2 = std::abs(u.x() * w.y() - u.y() * w.x());
  const double radius = a * b * c / (2 * area2);
  EXPECT_NEAR(radius, car().wheelbase / std::tan(delta), 1e-6);
  EXPECT_NEAR(v.steering(), delta, 1e-12);
}

TEST(SimVehicle, RespectsSteeringRateAndAcceleration) {
  const VehicleLimits lim = limits_for(car());
  SimVehicle v(car(), lim, geometry::SE2());
  v.send(cmd(10.0, 100.0, Gear::kForward));  // far beyond the limits
  v.step(0.2);
  EXPECT_NEAR(v.steering(), lim.max_steer_rate * 0.2, 1e-9);
  EXPECT_NEAR(v.speed(), lim.max_accel * 0.2, 1e-9);
  v.step(20.0);
  EXPECT_NEAR(v.steering(), lim.max_steer, 1e-12);
  EXPECT_NEAR(v.speed(), lim.max_speed, 1e-9);
  // Full brake: decelerates at max_decel.
  const double s0 = v.speed();
  v.send(cmd(0, 1.0, Gear::kForward, 1.0));
  v.step(0.1);
  EXPECT_NEAR(v.speed(), s0 - lim.max_decel * 0.1, 1e-9);
}

TEST(SimVehicle, ReversesAndParks) {
  SimVehicle v(car(), limits_for(car()), geometry::SE2(5, 5, 0));
  v.send(cmd(0, 0.3, Gear::kReverse));
  v.step(3.0);
  EXPECT_NEAR(v.speed(), -0.3, 1e-9);
  EXPECT_LT(v.pose().x(), 5.0);
  EXPECT_NEAR(v.pose().y(), 5.0, 1e-9);
  EXPECT_EQ(v.state().gear, Gear::kReverse);
  v.send(cmd(0, 0.3, Gear::kPark));
  v.step(2.0);
  EXPECT_EQ(v.speed(), 0.0);
  const double x = v.pose().x();
  v.step(1.0);
  EXPECT_EQ(v.pose().x(), x);
  // Reversing with left steering turns the heading clockwise (negative yaw rate).
  SimVehicle r(car(), limits_for(car()), geometry::SE2());
  r.send(cmd(0.3, 0.3, Gear::kReverse));
  r.step(3.0);
  EXPECT_LT(r.pose().theta(), 0.0);
}

TEST(SimVehicle, StopsAtObstacleAndReportsCollision) {
  // A wall 2 m ahead of the rear axle, across the path.
  Obstacle wall{Eigen::Vector2d(2.0, -2), Eigen::Vector2d(2.2, -2), Eigen::Vector2d(2.2, 2),
                Eigen::Vector2d(2.0, 2)};
  SimVehicle v(car(), limits_for(car()), geometry::SE2(), {wall});
  v.send(cmd(0, 0.5, Gear::kForward));
  for (int i = 0; i < 100 && !v.state().fault; ++i) v.step(0.1);
  const auto s = v.state();
  EXPECT_TRUE(s.fault);
  EXPECT_EQ(s.fault_reason, "collision");
  // The bumper stopped just short of the wall.
  const double bumper = v.pose().x() + car().wheelbase + car().front_overhang;
  EXPECT_LT(bumper, 2.0);
  EXPECT_GT(bumper, 1.98);
  EXPECT_FALSE(v.collides(v.pose()));
}

TEST(SimVehicle, PolygonOverlap) {
  const Eigen::Vector2d a[4] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  const Eigen::Vector2d b[4] = {{0.9, 0.9}, {2, 0.9}, {2, 2}, {0.9, 2}};
  const Eigen::Vector2d c[4] = {{1.1, 0}, {2, 0}, {2, 1}, {1.1, 1}};
  // A diamond whose bounding box overlaps the square but which does not.
  const Eigen::Vector2d d[4] = {{1.6, 0.5}, {2.2, 1.1}, {1.6, 1.7}, {1.0, 1.1}};
  EXPECT_TRUE(polygons_overlap(a, 4, b, 4));
  EXPECT_FALSE(polygons_overlap(a, 4, c, 4));
  EXPECT_FALSE(polygons_overlap(a, 4, d, 4));
}

TEST(RouteFollower, DrivesALoopCloseToTheRoute) {
  const std::vector<Eigen::Vector2d> loop{{0, 0}, {10, 0}, {10, 8}, {0, 8}};
  RouteFollower f(loop, 1.4, 0.6);
  SimVehicle v(car(), limits_for(car()), geometry::SE2(1, 0, 0));
  double worst = 0;
  for (int i = 0; i < 2000 && f.progress() < f.loop_length(); ++i) {
    v.send(f.command(v.pose(), car().wheelbase, car().max_steer, v.time()));
    v.step(0.05);
    const Eigen::Vector2d p = v.pose().translation();
    // Distance to the nearest side of the rectangle.
    const double d =
        std::min({std::abs(p.y()), std::abs(p.y() - 8), std::abs(p.x()), std::abs(p.x() - 10)});
    worst = std::max(worst, d);
  }
  EXPECT_GE(f.progress(), f.loop_length());
  EXPECT_LT(worst, 1.2);  // corners are cut by about the turning radius
  EXPECT_LT((v.pose().translation() - Eigen::Vector2d(1, 0)).norm(), 1.0);
}

TEST(VehicleCommand, GearNames) {
  Gear g;
  for (Gear x : {Gear::kPark, Gear::kReverse, Gear::kNeutral, Gear::kForward}) {
    ASSERT_TRUE(vehicle::parse_gear(vehicle::gear_name(x), &g));
    EXPECT_EQ(g, x);
  }
  EXPECT_FALSE(vehicle::parse_gear("drive", &g));
}

}  // namespace
}  // namespace valet::sim
