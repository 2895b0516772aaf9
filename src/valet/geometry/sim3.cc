#include "valet/geometry/sim3.h"

#include <Eigen/SVD>
#include <cmath>

namespace valet::geometry {
namespace {

// The matrix W with t = W rho in exp([rho, phi, sigma]) (closed form of the integral
// ∫0^1 e^{sigma u} R(u phi) du).
Eigen::Matrix3d sim3_w(const Eigen::Vector3d& phi, double sigma) {
  const double theta = phi.norm();
  const Eigen::Matrix3d O = hat(phi);
  const Eigen::Matrix3d O2 = O * O;
  const double s = std::exp(sigma);
  constexpr double kEps = 1e-7;
  double A, B, C;
  if (std::abs(sigma) < kEps) {
    C = 1.0;
    if (theta < kEps) {
      A = 0.5;
      B = 1.0 / 6.0;
    } else {
      const double t2 = theta * theta;
      A = (1.0 - std::cos(theta)) / t2;
      B = (theta - std::sin(theta)) / (t2 * theta);
    }
  } else {
    C = (s - 1.0) / sigma;
    if (theta < kEps) {
      const double s2 = sigma * sigma;
      A = ((sigma - 1.0) * s + 1.0) / s2;
      B = (s * 0.5 * s2 + s - 1.0 - sigma * s) / (s2 * sigma);
    } else {
      const double t2 = theta * theta;
      const double a = s * std::sin(theta);
      const double b = s * std::cos(theta);
      const double c = t2 + sigma * sigma;
      A = (a * sigma + (1.0 - b) * theta) / (theta * c);
      B = (C - ((b - 1.0) * sigma + a * theta) / c) / t2;
    }
  }
  return A * O + B * O2 + C * Eigen::Matrix3d::Identity();
}

}  // namespace

Sim3 Sim3::exp(const Eigen::Matrix<double, 7, 1>& xi) {
  const Eigen::Vector3d rho = xi.segment<3>(0);
  const Eigen::Vector3d phi = xi.segment<3>(3);
  const double sigma = xi(6);
  return {std::exp(sigma), so3_exp(phi), sim3_w(phi, sigma) * rho};
}

Eigen::Matrix<double, 7, 1> Sim3::log() const {
  Eigen::Matrix<double, 7, 1> xi;
  const Eigen::Vector3d phi = so3_log(q_);
  const double sigma = std::log(s_);
  xi.segment<3>(0) = sim3_w(phi, sigma).inverse() * t_;
  xi.segment<3>(3) = phi;
  xi(6) = sigma;
  return xi;
}

Sim3 Sim3::align(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale) {
  const Eigen::Index n = src.cols();
  const Eigen::Vector3d mu_s = src.rowwise().mean();
  const Eigen::Vector3d mu_d = dst.rowwise().mean();
  const Eigen::Matrix3Xd xs = src.colwise() - mu_s;
  const Eigen::Matrix3Xd xd = dst.colwise() - mu_d;
  const Eigen::Matrix3d sigma = xd * xs.transpose() / static_cast<double>(n);
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sigma, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) S(2, 2) = -1;
  const Eigen::Matrix3d R = svd.matrixU() * S * svd.matrixV().transpose();
  double s = 1.0;
  if (with_scale) {
    const double var_s = xs.squaredNorm() / static_cast<double>(n);
    s = var_s > 0 ? (svd.singularValues().asDiagonal() * S).trace() / var_s : 1.0;
  }
  const Eigen::Vector3d t = mu_d - s * R * mu_s;
  return {s, Eigen::Quaterniond(R), t};
}

}  // namespace valet::geometry
