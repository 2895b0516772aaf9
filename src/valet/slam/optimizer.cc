#include "valet/slam/optimizer.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include <ceres/ceres.h>
#include <ceres/rotation.h>

namespace valet::slam {
namespace {

using geometry::SE3;
using geometry::Sim3;

// Rows of an orthonormal basis of the tangent plane at b.
Eigen::Matrix<double, 2, 3> tangent_basis(const Eigen::Vector3d& b) {
  const Eigen::Vector3d u = b.unitOrthogonal();
  const Eigen::Vector3d v = b.cross(u);
  Eigen::Matrix<double, 2, 3> B;
  B.row(0) = u.transpose();
  B.row(1) = v.transpose();
  return B;
}

template <typename T>
void tangent_residual(const Eigen::Matrix<double, 2, 3>& B, double inv_sigma,
                      const Eigen::Matrix<T, 3, 1>& p, T* r) {
  const Eigen::Matrix<T, 3, 1> d = p / ceres::sqrt(p.squaredNorm() + T(1e-18));
  r[0] = (T(B(0, 0)) * d(0) + T(B(0, 1)) * d(1) + T(B(0, 2)) * d(2)) * T(inv_sigma);
  r[1] = (T(B(1, 0)) * d(0) + T(B(1, 1)) * d(1) + T(B(1, 2)) * d(2)) * T(inv_sigma);
}

// Pose (quaternion x y z w, translation) and point.
struct BearingError {
  BearingError(const Eigen::Vector3d& b, double sigma)
      : B(tangent_basis(b)), inv_sigma(1 / sigma) {}
  template <typename T>
  bool operator()(const T* q, const T* t, const T* X, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Q(q);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> tt(t), XX(X);
    tangent_residual<T>(B, inv_sigma, Q * XX + tt, r);
    return true;
  }
  Eigen::Matrix<double, 2, 3> B;
  double inv_sigma;
};

// The camera's height above a floor point, against the map's floor height.
struct FloorHeightError {
  FloorHeightError(const Eigen::Vector3d& up, double h, double sigma)
      : up(up), h(h), inv(1 / sigma) {}
  template <typename T>
  bool operator()(const T* q, const T* t, const T* X, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Q(q);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> tt(t), XX(X);
    const Eigen::Matrix<T, 3, 1> pc = Q * XX + tt;
    const T height = -(T(up(0)) * pc(0) + T(up(1)) * pc(1) + T(up(2)) * pc(2));
    r[0] = (height - T(h)) * T(inv);
    return true;
  }
  Eigen::Vector3d up;
  double h, inv;
};

// Two keyframes' relative pose T_a_b = T_aw * T_bw^-1 against a measured one (odometry):
// E = Z^-1 * T_a_b, residual (t_E / sigma_t, 2 vec(q_E) / sigma_r).
struct RelativePoseError {
  RelativePoseError(const SE3& Z, double sigma_t, double sigma_r)
      : qz_inv(Z.quaternion().conjugate()), tz(Z.translation()), it(1 / sigma_t), ir(1 / sigma_r) {}
  template <typename T>
  bool operator()(const T* qa, const T* ta, const T* qb, const T* tb, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Qa(qa), Qb(qb);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> Ta(ta), Tb(tb);
    const Eigen::Quaternion<T> Qab = Qa * Qb.conjugate();
    const Eigen::Matrix<T, 3, 1> tab = Ta - Qab * Tb;
    const Eigen::Quaternion<T> Qz = qz_inv.cast<T>();
    const Eigen::Matrix<T, 3, 1> tE = Qz * (tab - tz.cast<T>());
    const Eigen::Quaternion<T> QE = Qz * Qab;
    const T sign = QE.w() < T(0) ? T(-1) : T(1);
    for (int k = 0; k < 3; ++k) {
      r[k] = tE(k) * T(it);
      r[3 + k] = T(2) * sign * QE.vec()(k) * T(ir);
    }
    return true;
  }
  Eigen::Quaterniond qz_inv;
  Eigen::Vector3d tz;
  double it, ir;
};

struct PoseParams {
  double q[4];
  double t[3];
  explicit PoseParams(const SE3& T) {
    const Eigen::Quaterniond& qq = T.quaternion();
    q[0] = qq.x();
    q[1] = qq.y();
    q[2] = qq.z();
    q[3] = qq.w();
    t[0] = T.translation().x();
    t[1] = T.translation().y();
    t[2] = T.translation().z();
  }
  SE3 pose() const {
    return SE3(Eigen::Quaterniond(q[3], q[0], q[1], q[2]), Eigen::Vector3d(t[0], t[1], t[2]));
  }
};

double obs_sigma(const BaOptions& opt, int octave) {
  const int l = std::clamp(octave, 0, static_cast<int>(opt.level_scale.size()) - 1);
  return opt.sigma_pixel_angle * opt.level_scale[l];
}

ceres::Solver::Options solver_options(int iterations, bool sparse) {
  ceres::Solver::Options o;
  o.max_num_iterations = iterations;
  o.linear_solver_type = sparse ? ceres::SPARSE_SCHUR : ceres::DENSE_QR;
  o.num_threads = 1;
  o.logging_type = ceres::SILENT;
  o.minimizer_progress_to_stdout = false;
  return o;
}

// Shared by local and global BA: optimizes the given keyframes (moving or fixed) and points.
// `lock` (when it owns the map mutex) is released for the solve and taken back for the
// write-back.
int bundle_adjust(Map& map, const std::set<int64_t>& moving, const std::set<int64_t>& fixed,
                  const std::set<int64_t>& points, const BaOptions& opt,
                  std::unique_lock<std::mutex>& lock) {
  std::map<int64_t, PoseParams> poses;
  for (int64_t id : moving) poses.emplace(id, PoseParams(map.keyframe(id)->T_cw));
  for (int64_t id : fixed) poses.emplace(id, PoseParams(map.keyframe(id)->T_cw));
  std::map<int64_t, Eigen::Vector3d> X;
  for (int64_t id : points) X[id] = map.point(id)->position;

  ceres::Problem problem;
  struct Obs {
    int64_t kf, pt;
    int idx;
  };
  std::vector<Obs> obs;
  const double huber = std::sqrt(kChi2Two);
  for (int64_t pid : points) {
    const MapPoint* p = map.point(pid);
    for (const auto& [kf_id, idx] : p->observations) {
      auto it = poses.find(kf_id);
      if (it == poses.end()) continue;
      const KeyFrame* kf = map.keyframe(kf_id);
      const double sigma = obs_sigma(opt, kf->features.keypoints[idx].octave);
      auto* cost = new ceres::AutoDiffCostFunction<BearingError, 2, 4, 3, 3>(
          new BearingError(kf->features.bearings[idx], sigma));
      problem.AddResidualBlock(cost, new ceres::HuberLoss(huber), it->second.q, it->second.t,
                               X[pid].data());
      obs.push_back({kf_id, pid, idx});
      if (opt.floor_height > 0 && !fixed.count(kf_id)) {
        const Eigen::Vector3d& b = kf->features.bearings[idx];
        const Eigen::Vector3d up = opt.up_in_camera.normalized();
        if (b.dot(-up) >= std::cos(opt.floor_cone_deg * M_PI / 180.0)) {
          const double height = -up.dot(kf->T_cw * p->position);
          if (std::abs(height - opt.floor_height) < opt.floor_gate * opt.floor_height) {
            auto* fc = new ceres::AutoDiffCostFunction<FloorHeightError, 1, 4, 3, 3>(
                new FloorHeightError(up, opt.floor_height, opt.floor_sigma * opt.floor_height));
            problem.AddResidualBlock(fc, new ceres::HuberLoss(1.0), it->second.q, it->second.t,
                                     X[pid].data());
          }
        }
      }
    }
  }
  if (obs.empty()) return 0;
  if (opt.odometry_sigma_frac > 0) {
    const KeyFrame* prev = nullptr;
    for (auto& [id, P] : poses) {  // by id: creation order
      const KeyFrame* kf = map.keyframe(id);
      if (!kf->odometry) continue;
      if (prev != nullptr && !(fixed.count(id) && fixed.count(prev->id))) {
        const SE3 Z = prev->odometry->inverse() * *kf->odometry;
        const double d = Z.translation().norm();
        if (d <= opt.odometry_max_gap) {
          const double st = std::max(opt.odometry_sigma_min, opt.odometry_sigma_frac * d);
          const double sr = opt.odometry_sigma_r + opt.odometry_sigma_r_per_unit * d;
          PoseParams& A = poses.at(prev->id);
          auto* cost = new ceres::AutoDiffCostFunction<RelativePoseError, 6, 4, 3, 4, 3>(
              new RelativePoseError(Z, st, sr));
          // Not robust: a failed odometry frame gives no pose at all, so every link is a
          // measurement, and a few wrong points must not drag a keyframe away from it.
          problem.AddResidualBlock(cost, nullptr, A.q, A.t, P.q, P.t);
        }
      }
      prev = kf;
    }
  }
  for (auto& [id, P] : poses) {
    if (!problem.HasParameterBlock(P.q)) continue;
    problem.SetManifold(P.q, new ceres::EigenQuaternionManifold);
    const bool is_fixed = fixed.count(id) || map.keyframe(id)->fixed;
    if (is_fixed) {
      problem.SetParameterBlockConstant(P.q);
      problem.SetParameterBlockConstant(P.t);
    }
  }
  // Dense Schur while the reduced camera system is small (local BA): no sparse bookkeeping.
  ceres::Solver::Options so = solver_options(opt.iterations, true);
  if (poses.size() <= 60) so.linear_solver_type = ceres::DENSE_SCHUR;
  ceres::Solver::Summary summary;
  if (lock.owns_lock()) lock.unlock();
  ceres::Solve(so, &problem, &summary);
  if (lock.mutex() != nullptr && !lock.owns_lock()) lock.lock();

  for (int64_t id : moving) {
    KeyFrame* kf = map.keyframe(id);
    if (kf != nullptr && !kf->fixed) kf->T_cw = poses.at(id).pose();
  }
  for (auto& [pid, x] : X) {
    if (MapPoint* p = map.point(pid)) p->position = x;
  }
  // Remove the observations that stayed outliers.
  int removed = 0;
  for (const Obs& o : obs) {
    const KeyFrame* kf = map.keyframe(o.kf);
    const MapPoint* p = map.point(o.pt);
    if (kf == nullptr || p == nullptr || kf->points[o.idx] != o.pt) continue;
    const double sigma = obs_sigma(opt, kf->features.keypoints[o.idx].octave);
    if (whitened_error2(kf->T_cw, p->position, kf->features.bearings[o.idx], sigma) > kChi2Two) {
      map.erase_observation(o.kf, o.idx);
      ++removed;
    }
  }
  for (int64_t pid : points) {
    if (map.point(pid) != nullptr) map.update_point_normal(pid);
  }
  return removed;
}

}  // namespace

double whitened_error2(const SE3& T_cw, const Eigen::Vector3d& X, const Eigen::Vector3d& b,
                       double sigma) {
  const Eigen::Vector3d p = T_cw * X;
  const double a = std::atan2(p.cross(b).norm(), p.dot(b));
  return (a * a) / (sigma * sigma);
}

namespace {

// Gauss-Newton on the pose with a left perturbation T <- exp(delta) T, Huber weights (IRLS).
// Hand-written rather than Ceres: a 6x6 system per iteration, exact Jacobians at every
// iterate, and no problem construction: a tracking frame costs well under a millisecond.
void gauss_newton_pose(const std::vector<PoseObservation>& obs, const std::vector<bool>& use,
                       SE3* T, bool robust, int iterations, const PosePrior* prior) {
  const double huber = std::sqrt(kChi2Two);
  for (int it = 0; it < iterations; ++it) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    if (prior != nullptr) {
      // e = log(exp(delta) T T_prior^-1) ~ e0 + delta for small errors.
      const Eigen::Matrix<double, 6, 1> e0 = (*T * prior->T_cw.inverse()).log();
      Eigen::Matrix<double, 6, 1> w;
      w << Eigen::Vector3d::Constant(1 / (prior->sigma_t * prior->sigma_t)),
          Eigen::Vector3d::Constant(1 / (prior->sigma_r * prior->sigma_r));
      H.diagonal() += w;
      g += w.cwiseProduct(e0);
    }
    const Eigen::Matrix3d R = T->rotation();
    const Eigen::Vector3d t = T->translation();
    for (std::size_t i = 0; i < obs.size(); ++i) {
      if (!use[i]) continue;
      const Eigen::Vector3d p = R * obs[i].point + t;
      const double n = p.norm();
      if (n < 1e-9) continue;
      const Eigen::Vector3d d = p / n;
      const Eigen::Matrix<double, 2, 3> B = tangent_basis(obs[i].bearing);
      const double inv = 1.0 / obs[i].sigma;
      const Eigen::Vector2d r = inv * (B * d);
      // d(d)/dp = (I - d d^T) / n; dp/d(delta) = [I, -[p]x].
      const Eigen::Matrix3d Dd = (Eigen::Matrix3d::Identity() - d * d.transpose()) / n;
      Eigen::Matrix<double, 3, 6> Jp;
      Jp.leftCols<3>() = Eigen::Matrix3d::Identity();
      Jp.rightCols<3>() = -geometry::hat(p);
      const Eigen::Matrix<double, 2, 6> J = inv * (B * Dd * Jp);
      double w = 1.0;
      if (robust) {
        const double e = r.norm();
        if (e > huber) w = huber / e;
      }
      // Points behind the bearing pull the wrong way: leave them to the classification.
      if (d.dot(obs[i].bearing) < 0) continue;
      H.noalias() += w * J.transpose() * J;
      g.noalias() += w * J.transpose() * r;
    }
    const Eigen::Matrix<double, 6, 1> delta = H.ldlt().solve(-g);
    if (!delta.allFinite()) break;
    *T = SE3::exp(delta) * *T;
    if (delta.norm() < 1e-9) break;
  }
}

}  // namespace

int optimize_pose(const std::vector<PoseObservation>& obs, SE3* T_cw, std::vector<bool>* inlier,
                  int rounds, int iterations, const PosePrior* prior) {
  const std::size_t n = obs.size();
  inlier->assign(n, true);
  if (n < 3) return 0;
  int count = 0;
  for (int round = 0; round < rounds; ++round) {
    // The last round is plain least squares on the inliers.
    gauss_newton_pose(obs, *inlier, T_cw, round + 1 < rounds, iterations, prior);
    count = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const bool ok =
          whitened_error2(*T_cw, obs[i].point, obs[i].bearing, obs[i].sigma) <= kChi2Two;
      (*inlier)[i] = ok;
      count += ok;
    }
    if (count < 10) break;
  }
  return count;
}

static std::unique_lock<std::mutex> lock_map(const BaOptions& opt) {
  return opt.map_mutex ? std::unique_lock<std::mutex>(*opt.map_mutex)
                       : std::unique_lock<std::mutex>();
}

int local_bundle_adjustment(Map& map, int64_t kf_id, const BaOptions& opt) {
  auto lock = lock_map(opt);
  if (map.keyframe(kf_id) == nullptr) return 0;
  std::set<int64_t> moving{kf_id};
  for (int64_t c : map.covisible(kf_id, opt.max_local_keyframes)) moving.insert(c);
  std::set<int64_t> points;
  for (int64_t id : moving) {
    for (int64_t pid : map.keyframe(id)->points) {
      if (pid != kNone) points.insert(pid);
    }
  }
  // Keyframes that see local points but are not local: fixed, most shared first.
  std::map<int64_t, int> others;
  for (int64_t pid : points) {
    for (const auto& [k, idx] : map.point(pid)->observations) {
      if (!moving.count(k)) ++others[k];
    }
  }
  std::vector<std::pair<int, int64_t>> ranked;
  for (const auto& [k, w] : others) ranked.emplace_back(-w, k);
  std::sort(ranked.begin(), ranked.end());
  std::set<int64_t> fixed;
  for (const auto& [w, k] : ranked) {
    if (static_cast<int>(fixed.size()) >= opt.max_fixed_keyframes) break;
    fixed.insert(k);
  }
  // Odometry links reach back: the keyframe made before each moving one holds it in place.
  if (opt.odometry_sigma_frac > 0) {
    for (int64_t id : std::set<int64_t>(moving)) {
      if (!map.keyframe(id)->odometry) continue;
      auto it = map.keyframes().find(id);
      if (it == map.keyframes().begin()) continue;
      --it;
      if (it->second->odometry && !moving.count(it->first)) fixed.insert(it->first);
    }
  }
  // Without a fixed keyframe the gauge is free: pin the oldest local one.
  if (fixed.empty()) {
    bool any_fixed = false;
    for (int64_t id : moving) any_fixed |= map.keyframe(id)->fixed;
    if (!any_fixed) {
      fixed.insert(*moving.begin());
      moving.erase(moving.begin());
    }
  }
  return bundle_adjust(map, moving, fixed, points, opt, lock);
}

int global_bundle_adjustment(Map& map, const BaOptions& opt) {
  auto lock = lock_map(opt);
  std::set<int64_t> moving, fixed, points;
  for (const auto& [id, kf] : map.keyframes()) moving.insert(id);
  if (!moving.empty()) {
    fixed.insert(*moving.begin());
    moving.erase(moving.begin());
  }
  for (const auto& [id, p] : map.points()) points.insert(id);
  return bundle_adjust(map, moving, fixed, points, opt, lock);
}

double map_cost(const Map& map, const BaOptions& opt) {
  double c = 0;
  for (const auto& [pid, p] : map.points()) {
    for (const auto& [kf_id, idx] : p->observations) {
      const KeyFrame* kf = map.keyframe(kf_id);
      c += whitened_error2(kf->T_cw, p->position, kf->features.bearings[idx],
                           obs_sigma(opt, kf->features.keypoints[idx].octave));
    }
  }
  return c;
}

namespace {

// Sim(3) relative-pose residual: log-ish of S_ij_meas^-1 * S_iw * S_jw^-1 as
// (translation, 2 * quaternion vector, log scale), each Sim3 as (q[4], t[3], log s[1]).
struct Sim3EdgeError {
  explicit Sim3EdgeError(const Sim3& S_ji) : S_ij_inv(S_ji) {}
  template <typename T>
  bool operator()(const T* qi, const T* ti, const T* si, const T* qj, const T* tj, const T* sj,
                  T* r) const {
    using Q = Eigen::Quaternion<T>;
    using V = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Q> Qi(qi), Qj(qj);
    const Eigen::Map<const V> Ti(ti), Tj(tj);
    const T s_i = ceres::exp(si[0]), s_j = ceres::exp(sj[0]);
    // S_wj = S_jw^-1.
    const Q Qwj = Qj.conjugate();
    const V Twj = -(Qwj * Tj) / s_j;
    const T s_wj = T(1) / s_j;
    // S_ij_est = S_iw * S_wj.
    const Q Qij = Qi * Qwj;
    const V Tij = Ti + s_i * (Qi * Twj);
    const T s_ij = s_i * s_wj;
    // E = S_ji_meas * S_ij_est.
    const Q Qm(T(S_ij_inv.quaternion().w()), T(S_ij_inv.quaternion().x()),
               T(S_ij_inv.quaternion().y()), T(S_ij_inv.quaternion().z()));
    const V Tm = S_ij_inv.translation().cast<T>();
    const T s_m = T(S_ij_inv.scale());
    Q Qe = Qm * Qij;
    const V Te = Tm + s_m * (Qm * Tij);
    const T s_e = s_m * s_ij;
    if (Qe.w() < T(0)) Qe.coeffs() = -Qe.coeffs();
    r[0] = Te(0);
    r[1] = Te(1);
    r[2] = Te(2);
    r[3] = T(2) * Qe.x();
    r[4] = T(2) * Qe.y();
    r[5] = T(2) * Qe.z();
    r[6] = ceres::log(s_e);
    return true;
  }
  Sim3 S_ij_inv;  // the measurement, inverted
};

struct SimParams {
  double q[4], t[3], s[1];
  explicit SimParams(const Sim3& S) {
    q[0] = S.quaternion().x();
    q[1] = S.quaternion().y();
    q[2] = S.quaternion().z();
    q[3] = S.quaternion().w();
    for (int k = 0; k < 3; ++k) t[k] = S.translation()(k);
    s[0] = std::log(S.scale());
  }
  Sim3 sim() const {
    return Sim3(std::exp(s[0]), Eigen::Quaterniond(q[3], q[0], q[1], q[2]),
                Eigen::Vector3d(t[0], t[1], t[2]));
  }
};

}  // namespace

void optimize_essential_graph(Map& map, int64_t fixed_kf,
                              const std::map<int64_t, Sim3>& non_corrected,
                              const std::map<int64_t, Sim3>& corrected,
                              const std::vector<LoopConnection>& new_links, int min_weight,
                              int iterations) {
  // Initial values: corrected poses where known, else the current ones.
  std::map<int64_t, SimParams> P;
  std::map<int64_t, Sim3> before;  // the measurement source: poses before correction
  for (const auto& [id, kf] : map.keyframes()) {
    const Sim3 cur(kf->T_cw);
    auto c = corrected.find(id);
    P.emplace(id, SimParams(c != corrected.end() ? c->second : cur));
    auto nc = non_corrected.find(id);
    before.emplace(id, nc != non_corrected.end() ? nc->second : cur);
  }
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  std::set<std::pair<int64_t, int64_t>> done;
  auto add_edge = [&](int64_t i, int64_t j, const Sim3& S_ij) {
    if (i == j || !P.count(i) || !P.count(j)) return;
    const auto key = std::minmax(i, j);
    if (!done.insert(key).second) return;
    auto* cost = new ceres::AutoDiffCostFunction<Sim3EdgeError, 7, 4, 3, 1, 4, 3, 1>(
        new Sim3EdgeError(S_ij.inverse()));
    SimParams& a = P.at(i);
    SimParams& b = P.at(j);
    problem.AddResidualBlock(cost, nullptr, a.q, a.t, a.s, b.q, b.t, b.s);
  };
  // New loop links: measured from the corrected poses.
  for (const LoopConnection& l : new_links) {
    auto a = corrected.find(l.a), b = corrected.find(l.b);
    const Sim3 Sa = a != corrected.end() ? a->second : P.at(l.a).sim();
    const Sim3 Sb = b != corrected.end() ? b->second : P.at(l.b).sim();
    add_edge(l.a, l.b, Sa * Sb.inverse());
  }
  for (const auto& [id, kf] : map.keyframes()) {
    const Sim3& Si = before.at(id);
    if (kf->parent != kNone) add_edge(id, kf->parent, Si * before.at(kf->parent).inverse());
    for (int64_t l : kf->loop_edges) {
      if (map.keyframe(l)) add_edge(id, l, Si * before.at(l).inverse());
    }
    for (const auto& [other, w] : kf->covisibility) {
      if (w >= min_weight) add_edge(id, other, Si * before.at(other).inverse());
    }
  }
  for (auto& [id, p] : P) {
    if (!problem.HasParameterBlock(p.q)) continue;
    problem.SetManifold(p.q, new ceres::EigenQuaternionManifold);
    if (id == fixed_kf) {
      problem.SetParameterBlockConstant(p.q);
      problem.SetParameterBlockConstant(p.t);
      problem.SetParameterBlockConstant(p.s);
    }
  }
  ceres::Solver::Options o = solver_options(iterations, false);
  o.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  ceres::Solver::Summary summary;
  ceres::Solve(o, &problem, &summary);

  // Points follow their reference keyframe: X' = S_new^-1 S_old X.
  std::map<int64_t, Sim3> old_pose;
  for (const auto& [id, kf] : map.keyframes()) {
    auto nc = non_corrected.find(id);
    old_pose.emplace(id, nc != non_corrected.end() ? nc->second : Sim3(kf->T_cw));
  }
  for (auto& [pid, pt] : map.points()) {
    const int64_t ref = pt->ref_keyframe;
    if (!P.count(ref)) continue;
    const Sim3 S_new = P.at(ref).sim();
    pt->position = S_new.inverse() * (old_pose.at(ref) * pt->position);
  }
  for (const auto& [id, kf] : map.keyframes()) {
    const Sim3 S = P.at(id).sim();
    kf->T_cw = SE3(S.quaternion(), S.translation() / S.scale());
  }
}

}  // namespace valet::slam
