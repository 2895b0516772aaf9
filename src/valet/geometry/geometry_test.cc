#include <gtest/gtest.h>

#include <random>

#include "valet/geometry/fit.h"
#include "valet/geometry/se2.h"
#include "valet/geometry/se3.h"
#include "valet/geometry/sim3.h"

namespace valet::geometry {
namespace {

Eigen::Matrix<double, 6, 1> random6(std::mt19937& rng, double s) {
  std::uniform_real_distribution<double> u(-s, s);
  Eigen::Matrix<double, 6, 1> v;
  for (int i = 0; i < 6; ++i) v(i) = u(rng);
  return v;
}

TEST(SE2, ComposeInverseAndPoints) {
  const SE2 a(1.0, 2.0, 0.5), b(-0.3, 0.7, 2.9);
  const SE2 ab = a * b;
  const Eigen::Vector2d p(0.4, -1.1);
  EXPECT_NEAR(((a * b) * p - a * (b * p)).norm(), 0.0, 1e-12);
  const SE2 id = ab * ab.inverse();
  EXPECT_NEAR(id.x(), 0.0, 1e-12);
  EXPECT_NEAR(id.y(), 0.0, 1e-12);
  EXPECT_NEAR(id.theta(), 0.0, 1e-12);
  EXPECT_NEAR(ab.theta(), wrap_angle(3.4), 1e-12);  // heading wraps into (-pi, pi]
  EXPECT_GT(ab.theta(), -M_PI);
}

TEST(SE2, ExpLogRoundTripAndArc) {
  // A unit-time twist of forward speed v and yaw rate w drives an arc of radius v/w.
  const SE2 arc = SE2::exp({2.0, 0.0, 0.5});
  const double r = 2.0 / 0.5;
  EXPECT_NEAR(arc.x(), r * std::sin(0.5), 1e-12);
  EXPECT_NEAR(arc.y(), r * (1 - std::cos(0.5)), 1e-12);
  for (const Eigen::Vector3d& xi : {Eigen::Vector3d(0.3, -0.2, 1.3), Eigen::Vector3d(1, 2, 1e-12)}) {
    EXPECT_NEAR((SE2::exp(xi).log() - xi).norm(), 0.0, 1e-9);
  }
}

TEST(SE3, GroupAxiomsAndExpLog) {
  std::mt19937 rng(7);
  for (int i = 0; i < 50; ++i) {
    const SE3 a = SE3::exp(random6(rng, 2.0));
    const SE3 b = SE3::exp(random6(rng, 2.0));
    const Eigen::Vector3d p(0.1 * i, -0.5, 2.0);
    EXPECT_NEAR(((a * b) * p - a * (b * p)).norm(), 0.0, 1e-9);
    EXPECT_NEAR(((a * a.inverse()).matrix() - Eigen::Matrix4d::Identity()).norm(), 0.0, 1e-9);
    const auto xi = random6(rng, 1.5);
    EXPECT_NEAR((SE3::exp(xi).log() - xi).norm(), 0.0, 1e-9);
  }
  // Small angles take the series branch.
  Eigen::Matrix<double, 6, 1> tiny;
  tiny << 1, 2, 3, 1e-12, -2e-12, 0;
  EXPECT_NEAR((SE3::exp(tiny).log() - tiny).norm(), 0.0, 1e-9);
}

TEST(SE3, ExpMatchesMatrixExponentialBySeries) {
  // exp of the 4x4 generator by a long Taylor series, independent of the closed form.
  Eigen::Matrix<double, 6, 1> xi;
  xi << 0.4, -0.3, 0.9, 0.7, -0.2, 0.5;
  Eigen::Matrix4d G = Eigen::Matrix4d::Zero();
  G.topLeftCorner<3, 3>() = hat(xi.tail<3>());
  G.topRightCorner<3, 1>() = xi.head<3>();
  Eigen::Matrix4d sum = Eigen::Matrix4d::Identity(), term = Eigen::Matrix4d::Identity();
  for (int k = 1; k < 40; ++k) {
    term = term * G / k;
    sum += term;
  }
  EXPECT_NEAR((SE3::exp(xi).matrix() - sum).norm(), 0.0, 1e-10);
}

TEST(Sim3, ExpMatchesSeriesAndInverts) {
  Eigen::Matrix<double, 7, 1> xi;
  xi << 0.4, -0.3, 0.9, 0.7, -0.2, 0.5, 0.3;
  Eigen::Matrix4d G = Eigen::Matrix4d::Zero();
  G.topLeftCorner<3, 3>() = hat(xi.segment<3>(3)) + xi(6) * Eigen::Matrix3d::Identity();
  G.topRightCorner<3, 1>() = xi.head<3>();
  Eigen::Matrix4d sum = Eigen::Matrix4d::Identity(), term = Eigen::Matrix4d::Identity();
  for (int k = 1; k < 40; ++k) {
    term = term * G / k;
    sum += term;
  }
  const Sim3 S = Sim3::exp(xi);
  EXPECT_NEAR((S.matrix() - sum).norm(), 0.0, 1e-10);
  EXPECT_NEAR((S.log() - xi).norm(), 0.0, 1e-9);
  EXPECT_NEAR(((S * S.inverse()).matrix() - Eigen::Matrix4d::Identity()).norm(), 0.0, 1e-10);
  const Eigen::Vector3d p(1, 2, 3);
  EXPECT_NEAR((S * p - (S.scale() * (S.rotation() * p) + S.translation())).norm(), 0.0, 1e-12);
  // sigma = 0 and theta = 0 branches.
  Eigen::Matrix<double, 7, 1> pure;
  pure << 1, 2, 3, 0, 0, 0, 0;
  EXPECT_NEAR((Sim3::exp(pure).translation() - Eigen::Vector3d(1, 2, 3)).norm(), 0.0, 1e-12);
  pure(6) = 0.2;
  EXPECT_NEAR((Sim3::exp(pure).log() - pure).norm(), 0.0, 1e-9);
}

TEST(Sim3, UmeyamaRecoversTransform) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 1);
  const Sim3 truth(2.5, so3_exp({0.3, -0.8, 0.2}), {1, -2, 0.5});
  Eigen::Matrix3Xd src(3, 30), dst(3, 30);
  for (int i = 0; i < 30; ++i) {
    src.col(i) = Eigen::Vector3d(n(rng), n(rng), n(rng));
    dst.col(i) = truth * Eigen::Vector3d(src.col(i));
  }
  const Sim3 est = Sim3::align(src, dst);
  EXPECT_NEAR(est.scale(), 2.5, 1e-9);
  EXPECT_NEAR((est.matrix() - truth.matrix()).norm(), 0.0, 1e-9);
  const Sim3 rigid = Sim3::align(src, dst, false);
  EXPECT_DOUBLE_EQ(rigid.scale(), 1.0);
}

TEST(Fit, CircleThroughThreePoints) {
  const Eigen::Vector2d c(1.5, -2.0);
  const double r = 3.2;
  auto on = [&](double a) { return Eigen::Vector2d(c + r * Eigen::Vector2d(std::cos(a), std::sin(a))); };
  const auto circle = circle_through(on(0.1), on(1.0), on(2.5));
  ASSERT_TRUE(circle.has_value());
  EXPECT_NEAR((circle->center - c).norm(), 0.0, 1e-9);
  EXPECT_NEAR(circle->radius, r, 1e-9);
  EXPECT_FALSE(circle_through({0, 0}, {1, 1}, {2, 2}).has_value());
}

TEST(Fit, Rigid2dRecoversAnExactMotion) {
  const SE2 T(0.3, -0.2, 0.4);
  std::vector<Eigen::Vector2d> a = {{0, 0}, {1, 0}, {0, 2}, {-1, 1}}, b;
  for (const auto& p : a) b.push_back(T * p);
  const SE2 f = fit_rigid_2d(a, b);
  EXPECT_NEAR(f.x(), 0.3, 1e-12);
  EXPECT_NEAR(f.y(), -0.2, 1e-12);
  EXPECT_NEAR(f.theta(), 0.4, 1e-12);
  EXPECT_THROW(fit_rigid_2d({a[0]}, {b[0]}), std::invalid_argument);
}

TEST(Fit, LineTotalLeastSquares) {
  std::vector<Eigen::Vector2d> pts;
  for (int i = 0; i < 20; ++i) pts.emplace_back(i, 0.5 * i + 1.0 + (i % 2 ? 0.01 : -0.01));
  const auto line = fit_line(pts);
  ASSERT_TRUE(line.has_value());
  EXPECT_NEAR(std::abs(line->direction.y() / line->direction.x()), 0.5, 1e-3);
  EXPECT_NEAR(line->distance({4, 3}), 0.0, 0.02);
  EXPECT_NEAR(line->rms, 0.01 * 2 / std::sqrt(5.0), 2e-3);
  EXPECT_FALSE(fit_line({{1, 1}}).has_value());
}

}  // namespace
}  // namespace valet::geometry
