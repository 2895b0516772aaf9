#pragma once
// Similarity transform: p' = s R p + t. Maps between a SLAM map of unknown scale and metric frames.
#include "valet/geometry/se3.h"

namespace valet::geometry {

class Sim3 {
 public:
  Sim3() = default;
  Sim3(double scale, const Eigen::Quaterniond& q, const Eigen::Vector3d& t)
      : s_(scale), q_(q.normalized()), t_(t) {}
  explicit Sim3(const SE3& T) : s_(1.0), q_(T.quaternion()), t_(T.translation()) {}

  double scale() const { return s_; }
  const Eigen::Quaterniond& quaternion() const { return q_; }
  Eigen::Matrix3d rotation() const { return q_.toRotationMatrix(); }
  const Eigen::Vector3d& translation() const { return t_; }
  Eigen::Matrix4d matrix() const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = s_ * rotation();
    m.topRightCorner<3, 1>() = t_;
    return m;
  }

  Sim3 operator*(const Sim3& o) const { return {s_ * o.s_, q_ * o.q_, t_ + s_ * (q_ * o.t_)}; }
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return s_ * (q_ * p) + t_; }
  Sim3 inverse() const {
    const Eigen::Quaterniond qi = q_.conjugate();
    return {1.0 / s_, qi, -(qi * t_) / s_};
  }

  // Tangent vector [rho (3); phi (3); sigma = log s].
  static Sim3 exp(const Eigen::Matrix<double, 7, 1>& xi);
  Eigen::Matrix<double, 7, 1> log() const;

  // Least-squares similarity (Umeyama 1991) with dst_i ≈ S * src_i; with_scale=false gives SE(3).
  static Sim3 align(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale = true);

 private:
  double s_ = 1.0;
  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  Eigen::Vector3d t_ = Eigen::Vector3d::Zero();
};

}  // namespace valet::geometry
