#include "valet/slam/solvers.h"

#include <fmt/format.h>
#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <string>

#include <ceres/ceres.h>
#include <Eigen/SVD>
#include <opengv/absolute_pose/CentralAbsoluteAdapter.hpp>
#include <opengv/absolute_pose/methods.hpp>
#include <opengv/relative_pose/CentralRelativeAdapter.hpp>
#include <opengv/relative_pose/methods.hpp>
#include <opengv/sac/Ransac.hpp>
#include <opengv/sac_problems/absolute_pose/AbsolutePoseSacProblem.hpp>
#include <opengv/sac_problems/relative_pose/CentralRelativePoseSacProblem.hpp>

namespace valet::slam {

using geometry::SE3;
using geometry::Sim3;

namespace {

// Both views' tangent-plane residuals of a point in camera 1 (camera 1 at the origin).
struct TwoViewError {
  TwoViewError(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double sigma)
      : b1(a), b2(b), inv_sigma(1.0 / sigma) {
    u1 = a.unitOrthogonal();
    v1 = a.cross(u1);
    u2 = b.unitOrthogonal();
    v2 = b.cross(u2);
  }
  template <typename T>
  bool operator()(const T* q, const T* t, const T* X, T* r) const {
    using V = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Eigen::Quaternion<T>> Q(q);
    const Eigen::Map<const V> tt(t), XX(X);
    const V p1 = XX / ceres::sqrt(XX.squaredNorm());
    V p2 = Q * XX + tt;
    p2 = p2 / ceres::sqrt(p2.squaredNorm());
    r[0] = p1.dot(u1.cast<T>()) * T(inv_sigma);
    r[1] = p1.dot(v1.cast<T>()) * T(inv_sigma);
    r[2] = p2.dot(u2.cast<T>()) * T(inv_sigma);
    r[3] = p2.dot(v2.cast<T>()) * T(inv_sigma);
    return true;
  }
  Eigen::Vector3d b1, b2, u1, v1, u2, v2;
  double inv_sigma;
};

}  // namespace

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

std::optional<Eigen::Vector3d> triangulate(const SE3& T1, const Eigen::Vector3d& b1, const SE3& T2,
                                           const Eigen::Vector3d& b2, double max_cos_parallax) {
  const Eigen::Matrix3d R1 = T1.rotation(), R2 = T2.rotation();
  // Parallax between the two rays in the map frame.
  const Eigen::Vector3d r1 = R1.transpose() * b1, r2 = R2.transpose() * b2;
  if (r1.dot(r2) > max_cos_parallax) return std::nullopt;
  // Each view: b × (R X + t) = 0; two rows of the cross product along the tangent plane.
  Eigen::Matrix4d A;
  auto rows = [](const Eigen::Vector3d& b, const Eigen::Matrix3d& R, const Eigen::Vector3d& t,
                 Eigen::Matrix4d* M, int r) {
    // Orthonormal tangent basis of b.
    Eigen::Vector3d u = b.unitOrthogonal();
    Eigen::Vector3d v = b.cross(u);
    M->block<1, 3>(r, 0) = u.transpose() * R;
    (*M)(r, 3) = u.dot(t);
    M->block<1, 3>(r + 1, 0) = v.transpose() * R;
    (*M)(r + 1, 3) = v.dot(t);
  };
  rows(b1, R1, T1.translation(), &A, 0);
  rows(b2, R2, T2.translation(), &A, 2);
  Eigen::JacobiSVD<Eigen::Matrix4d> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector4d h = svd.matrixV().col(3);
  if (std::abs(h(3)) < 1e-12) return std::nullopt;
  const Eigen::Vector3d X = h.head<3>() / h(3);
  if ((T1 * X).dot(b1) <= 0 || (T2 * X).dot(b2) <= 0) return std::nullopt;
  return X;
}

void refine_two_view(const Bearings& b1, const Bearings& b2, const std::vector<int>& idx,
                     double sigma, SE3* T_21) {
  std::vector<int> active = idx;
  // Two passes: the second without the matches the first left beyond the chi-square gate.
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<Eigen::Vector3d> X;
    std::vector<int> used;
    for (int i : active) {
      if (auto p = triangulate(SE3(), b1[i], *T_21, b2[i], 0.9999999)) {
        X.push_back(*p);
        used.push_back(i);
      }
    }
    if (used.size() < 8) return;
    double q[4] = {T_21->quaternion().x(), T_21->quaternion().y(), T_21->quaternion().z(),
                   T_21->quaternion().w()};
    Eigen::Vector3d t = T_21->translation().normalized();
    ceres::Problem problem;
    const double huber = std::sqrt(5.991);
    for (std::size_t k = 0; k < used.size(); ++k) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<TwoViewError, 4, 4, 3, 3>(
                                   new TwoViewError(b1[used[k]], b2[used[k]], sigma)),
                               new ceres::HuberLoss(huber), q, t.data(), X[k].data());
    }
    problem.SetManifold(q, new ceres::EigenQuaternionManifold);
    problem.SetManifold(t.data(), new ceres::SphereManifold<3>);  // the scale is not observable
    ceres::Solver::Options o;
    o.max_num_iterations = 20;
    o.linear_solver_type = ceres::DENSE_SCHUR;
    o.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(o, &problem, &summary);
    *T_21 = SE3(Eigen::Quaterniond(q[3], q[0], q[1], q[2]), t.normalized());
    active.clear();
    const double gate = std::sqrt(5.991) * sigma;
    for (std::size_t k = 0; k < used.size(); ++k) {
      if (angle_between(X[k], b1[used[k]]) < gate &&
          angle_between(*T_21 * X[k], b2[used[k]]) < gate) {
        active.push_back(used[k]);
      }
    }
  }
}

namespace {

// Rotation R minimizing sum |b2_i - R b1_i|^2 over idx (Kabsch).
Eigen::Matrix3d kabsch(const Bearings& b1, const Bearings& b2, const std::vector<int>& idx) {
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (int i : idx) H += b2[i] * b1[i].transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

}  // namespace

int rotation_only_inliers(const Bearings& b1, const Bearings& b2, double max_angle_error,
                          int iterations, Eigen::Matrix3d* R_out) {
  const int n = static_cast<int>(std::min(b1.size(), b2.size()));
  if (n < 2) return 0;
  const double min_cos = std::cos(max_angle_error);
  auto count = [&](const Eigen::Matrix3d& R, std::vector<int>* in) {
    int c = 0;
    for (int i = 0; i < n; ++i) {
      if ((R * b1[i]).dot(b2[i]) >= min_cos) {
        ++c;
        if (in) in->push_back(i);
      }
    }
    return c;
  };
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> pick(0, n - 1);
  int best = count(Eigen::Matrix3d::Identity(), nullptr);
  Eigen::Matrix3d best_R = Eigen::Matrix3d::Identity();
  for (int it = 0; it < iterations; ++it) {
    const int a = pick(rng), b = pick(rng);
    if (a == b) continue;
    const Eigen::Matrix3d R = kabsch(b1, b2, {a, b});
    const int c = count(R, nullptr);
    if (c > best) {
      best = c;
      best_R = R;
    }
  }
  for (int round = 0; round < 2 && best >= 2; ++round) {
    std::vector<int> in;
    count(best_R, &in);
    const Eigen::Matrix3d R = kabsch(b1, b2, in);
    const int c = count(R, nullptr);
    if (c < best) break;
    best = c;
    best_R = R;
  }
  if (R_out) *R_out = best_R;
  return best;
}

std::optional<TwoViewResult> two_view(const Bearings& b1, const Bearings& b2,
                                      const TwoViewOptions& opt, std::string* why) {
  auto refuse = [&](std::string reason) -> std::optional<TwoViewResult> {
    if (why) *why = std::move(reason);
    return std::nullopt;
  };
  namespace gv = opengv;
  if (b1.size() < 8 || b1.size() != b2.size()) return refuse("too few correspondences");
  gv::bearingVectors_t f1(b1.begin(), b1.end()), f2(b2.begin(), b2.end());
  gv::relative_pose::CentralRelativeAdapter adapter(f1, f2);
  using Problem = gv::sac_problems::relative_pose::CentralRelativePoseSacProblem;
  auto problem = std::make_shared<Problem>(adapter, Problem::NISTER, /*randomSeed=*/false);
  gv::sac::Ransac<Problem> ransac;
  ransac.sac_model_ = problem;
  ransac.threshold_ = 1.0 - std::cos(opt.max_angle_error);
  ransac.max_iterations_ = opt.ransac_iterations;
  if (!ransac.computeModel() || static_cast<int>(ransac.inliers_.size()) < opt.min_inliers) {
    return refuse(fmt::format("{} RANSAC inliers", ransac.inliers_.size()));
  }
  // OpenGV's model is T_12 (camera 2 → camera 1).
  const Eigen::Matrix3d R12 = ransac.model_coefficients_.leftCols<3>();
  const Eigen::Vector3d t12 = ransac.model_coefficients_.col(3);
  if (t12.norm() < 1e-9) return refuse("no baseline");
  // Robust refinement on the RANSAC inliers: wrong matches near their epipolar line pass the
  // RANSAC test but must not pull the estimate.
  SE3 T_21 = SE3(R12, t12.normalized()).inverse();
  refine_two_view(b1, b2, ransac.inliers_, opt.max_angle_error / 4, &T_21);
  const SE3 T_12 = T_21.inverse();
  gv::transformation_t refined;
  refined.leftCols<3>() = T_12.rotation();
  refined.col(3) = T_12.translation();

  TwoViewResult res;
  res.T_21 = T_21;
  res.points.assign(b1.size(), Eigen::Vector3d::Zero());
  res.inlier.assign(b1.size(), false);
  std::vector<double> parallax;
  // Inliers again under the refined model.
  std::vector<int> inliers;
  problem->selectWithinDistance(refined, ransac.threshold_, inliers);
  for (int i : inliers) {
    auto X = triangulate(SE3(), b1[i], T_21, b2[i]);
    if (!X) continue;
    // Reprojection check in both views.
    if (angle_between(*X, b1[i]) > 2 * opt.max_angle_error ||
        angle_between(T_21 * *X, b2[i]) > 2 * opt.max_angle_error) {
      continue;
    }
    res.points[i] = *X;
    res.inlier[i] = true;
    ++res.num_triangulated;
    parallax.push_back(angle_between(*X, *X - T_12.translation()) * 180.0 / M_PI);
  }
  if (res.num_triangulated < opt.min_triangulated) {
    return refuse(fmt::format("{} triangulated", res.num_triangulated));
  }
  // Degenerate baseline: a rotation alone explains the matches about as well.
  Eigen::Matrix3d R_rot;
  res.rotation_inliers = rotation_only_inliers(b1, b2, opt.max_angle_error, 64, &R_rot);
  const double min_cos = std::cos(opt.max_angle_error);
  for (std::size_t i = 0; i < b1.size(); ++i) {
    if (res.inlier[i] && (R_rot * b1[i]).dot(b2[i]) < min_cos) ++res.parallax_inliers;
  }
  if (res.parallax_inliers < opt.min_triangulated) {
    return refuse(fmt::format("{} of {} inliers not explained by a rotation ({} are)",
                              res.parallax_inliers, res.num_triangulated, res.rotation_inliers));
  }
  // Where many points show no parallax (far away), the solution's rotation must explain them
  // too: a wrong rotation traded against the translation (small baselines) moves them along
  // their epipolar lines and gives them a parallax they do not have.
  if (res.rotation_inliers >= opt.min_triangulated) {
    const Eigen::Matrix3d R_21 = T_21.rotation();
    int explained = 0;
    for (std::size_t i = 0; i < b1.size(); ++i) explained += (R_21 * b1[i]).dot(b2[i]) >= min_cos;
    if (explained < opt.min_rotation_agreement * res.rotation_inliers) {
      return refuse(fmt::format("its rotation explains {} far matches of {}", explained,
                                res.rotation_inliers));
    }
  }
  std::sort(parallax.begin(), parallax.end(), std::greater<>());
  res.median_parallax_deg = parallax[parallax.size() / 2];
  if (parallax[opt.min_triangulated - 1] < opt.min_parallax_deg) {
    return refuse(fmt::format("parallax {:.2f} deg", parallax[opt.min_triangulated - 1]));
  }
  return res;
}

std::optional<AbsolutePoseResult> absolute_pose(const Bearings& bearings,
                                                const std::vector<Eigen::Vector3d>& points,
                                                double max_angle_error, int iterations,
                                                int min_inliers) {
  namespace gv = opengv;
  if (bearings.size() < 6 || bearings.size() != points.size()) return std::nullopt;
  gv::bearingVectors_t f(bearings.begin(), bearings.end());
  gv::points_t p(points.begin(), points.end());
  gv::absolute_pose::CentralAbsoluteAdapter adapter(f, p);
  using Problem = gv::sac_problems::absolute_pose::AbsolutePoseSacProblem;
  auto problem = std::make_shared<Problem>(adapter, Problem::KNEIP, /*randomSeed=*/false);
  gv::sac::Ransac<Problem> ransac;
  ransac.sac_model_ = problem;
  ransac.threshold_ = 1.0 - std::cos(max_angle_error);
  ransac.max_iterations_ = iterations;
  if (!ransac.computeModel() || static_cast<int>(ransac.inliers_.size()) < min_inliers) {
    return std::nullopt;
  }
  // Refine on the inliers. OpenGV's model is T_wc (camera orientation and position in the map).
  adapter.setR(ransac.model_coefficients_.leftCols<3>());
  adapter.sett(ransac.model_coefficients_.col(3));
  const gv::transformation_t refined =
      gv::absolute_pose::optimize_nonlinear(adapter, ransac.inliers_);
  std::vector<int> inliers;
  problem->selectWithinDistance(refined, ransac.threshold_, inliers);
  const SE3 T_wc(Eigen::Matrix3d(refined.leftCols<3>()), Eigen::Vector3d(refined.col(3)));
  AbsolutePoseResult res;
  res.T_cw = T_wc.inverse();
  res.inlier.assign(bearings.size(), false);
  for (int i : inliers) res.inlier[i] = true;
  res.num_inliers = static_cast<int>(inliers.size());
  return res;
}

std::optional<Sim3Result> sim3_ransac(const std::vector<Eigen::Vector3d>& p1,
                                      const std::vector<Eigen::Vector3d>& p2, const Bearings& b1,
                                      const Bearings& b2, double max_angle_error, int iterations,
                                      int min_inliers, uint32_t seed, bool fix_scale) {
  const int n = static_cast<int>(p1.size());
  if (n < 3) return std::nullopt;
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  auto classify = [&](const Sim3& S, std::vector<bool>* in) {
    const Sim3 Si = S.inverse();
    int count = 0;
    in->assign(n, false);
    for (int i = 0; i < n; ++i) {
      if (angle_between(S * p2[i], b1[i]) < max_angle_error &&
          angle_between(Si * p1[i], b2[i]) < max_angle_error) {
        (*in)[i] = true;
        ++count;
      }
    }
    return count;
  };
  auto fit = [&](const std::vector<int>& idx) {
    Eigen::Matrix3Xd src(3, idx.size()), dst(3, idx.size());
    for (std::size_t k = 0; k < idx.size(); ++k) {
      src.col(k) = p2[idx[k]];
      dst.col(k) = p1[idx[k]];
    }
    return Sim3::align(src, dst, !fix_scale);
  };
  Sim3Result best;
  for (int it = 0; it < iterations; ++it) {
    const int a = pick(rng), b = pick(rng), c = pick(rng);
    if (a == b || b == c || a == c) continue;
    const Sim3 S = fit({a, b, c});
    if (!std::isfinite(S.scale()) || S.scale() <= 0) continue;
    std::vector<bool> in;
    const int count = classify(S, &in);
    if (count > best.num_inliers) {
      best.S_12 = S;
      best.inlier = in;
      best.num_inliers = count;
    }
  }
  if (best.num_inliers < min_inliers) return std::nullopt;
  // Refit on all inliers, keep it if it does not lose inliers.
  std::vector<int> idx;
  for (int i = 0; i < n; ++i) {
    if (best.inlier[i]) idx.push_back(i);
  }
  const Sim3 S = fit(idx);
  std::vector<bool> in;
  const int count = classify(S, &in);
  if (count >= best.num_inliers) {
    best.S_12 = S;
    best.inlier = in;
    best.num_inliers = count;
  }
  return best;
}

}  // namespace valet::slam
