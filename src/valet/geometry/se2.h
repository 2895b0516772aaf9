#pragma once
// Planar rigid transform (x, y, heading), used for the vehicle on the ground plane.
#include <Eigen/Core>
#include <cmath>

namespace valet::geometry {

// Wraps an angle to (-pi, pi].
inline double wrap_angle(double a) {
  a = std::remainder(a, 2.0 * M_PI);
  return a <= -M_PI ? a + 2.0 * M_PI : a;
}

class SE2 {
 public:
  SE2() = default;
  SE2(double x, double y, double theta) : t_(x, y), theta_(wrap_angle(theta)) {}

  double x() const { return t_.x(); }
  double y() const { return t_.y(); }
  double theta() const { return theta_; }
  const Eigen::Vector2d& translation() const { return t_; }
  Eigen::Matrix2d rotation() const {
    const double c = std::cos(theta_), s = std::sin(theta_);
    return (Eigen::Matrix2d() << c, -s, s, c).finished();
  }
  Eigen::Matrix3d matrix() const {
    Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
    m.topLeftCorner<2, 2>() = rotation();
    m.topRightCorner<2, 1>() = t_;
    return m;
  }

  SE2 operator*(const SE2& o) const {
    const Eigen::Vector2d t = t_ + rotation() * o.t_;
    return {t.x(), t.y(), theta_ + o.theta_};
  }
  Eigen::Vector2d operator*(const Eigen::Vector2d& p) const { return rotation() * p + t_; }
  SE2 inverse() const {
    const Eigen::Vector2d t = -(rotation().transpose() * t_);
    return {t.x(), t.y(), -theta_};
  }

  // Group exponential of (vx, vy, omega): the pose reached by a constant twist over unit time.
  static SE2 exp(const Eigen::Vector3d& xi);
  Eigen::Vector3d log() const;

 private:
  Eigen::Vector2d t_ = Eigen::Vector2d::Zero();
  double theta_ = 0.0;
};

inline SE2 SE2::exp(const Eigen::Vector3d& xi) {
  const double w = xi.z();
  double a, b;  // V = [[a, -b], [b, a]]
  if (std::abs(w) < 1e-9) {
    a = 1.0 - w * w / 6.0;
    b = w / 2.0;
  } else {
    a = std::sin(w) / w;
    b = (1.0 - std::cos(w)) / w;
  }
  return {a * xi.x() - b * xi.y(), b * xi.x() + a * xi.y(), w};
}

inline Eigen::Vector3d SE2::log() const {
  const double w = theta_;
  double a, b;
  if (std::abs(w) < 1e-9) {
    a = 1.0 - w * w / 6.0;
    b = w / 2.0;
  } else {
    a = std::sin(w) / w;
    b = (1.0 - std::cos(w)) / w;
  }
  const double det = a * a + b * b;
  return {(a * t_.x() + b * t_.y()) / det, (-b * t_.x() + a * t_.y()) / det, w};
}

}  // namespace valet::geometry
