#pragma once
// Rigid transform in 3-D. Naming: T_a_b maps points from frame b into frame a.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "valet/geometry/se2.h"

namespace valet::geometry {

class SE3 {
 public:
  SE3() = default;
  SE3(const Eigen::Quaterniond& q, const Eigen::Vector3d& t) : q_(q.normalized()), t_(t) {}
  SE3(const Eigen::Matrix3d& R, const Eigen::Vector3d& t)
      : q_(Eigen::Quaterniond(R).normalized()), t_(t) {}
  explicit SE3(const Eigen::Matrix4d& m)
      : SE3(Eigen::Matrix3d(m.topLeftCorner<3, 3>()), m.topRightCorner<3, 1>()) {}

  const Eigen::Quaterniond& quaternion() const { return q_; }
  Eigen::Matrix3d rotation() const { return q_.toRotationMatrix(); }
  const Eigen::Vector3d& translation() const { return t_; }
  Eigen::Matrix4d matrix() const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = rotation();
    m.topRightCorner<3, 1>() = t_;
    return m;
  }

  SE3 operator*(const SE3& o) const { return {q_ * o.q_, t_ + q_ * o.t_}; }
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return q_ * p + t_; }
  SE3 inverse() const {
    const Eigen::Quaterniond qi = q_.conjugate();
    return {qi, -(qi * t_)};
  }

  // Tangent vector ordered (translation, rotation): [rho; phi].
  static SE3 exp(const Eigen::Matrix<double, 6, 1>& xi);
  Eigen::Matrix<double, 6, 1> log() const;

 private:
  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  Eigen::Vector3d t_ = Eigen::Vector3d::Zero();
};

// A planar pose on the ground (z = 0, rotation about z).
inline SE3 se3_from_se2(const SE2& p) {
  return SE3(Eigen::Quaterniond(Eigen::AngleAxisd(p.theta(), Eigen::Vector3d::UnitZ())),
             Eigen::Vector3d(p.x(), p.y(), 0));
}

// so(3) helpers shared by SE3 and Sim3.
Eigen::Matrix3d hat(const Eigen::Vector3d& v);
Eigen::Quaterniond so3_exp(const Eigen::Vector3d& phi);
Eigen::Vector3d so3_log(const Eigen::Quaterniond& q);
// Left Jacobian of SO(3) and its inverse (the V matrix of SE(3)).
Eigen::Matrix3d so3_left_jacobian(const Eigen::Vector3d& phi);
Eigen::Matrix3d so3_left_jacobian_inverse(const Eigen::Vector3d& phi);

}  // namespace valet::geometry
