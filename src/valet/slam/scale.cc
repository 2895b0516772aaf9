#include "valet/slam/scale.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include <Eigen/Eigenvalues>

namespace valet::slam {

std::optional<double> scale_from_distance(const SE3& T1_cw, const SE3& T2_cw, double metres) {
  const double d = (T1_cw.inverse().translation() - T2_cw.inverse().translation()).norm();
  if (!(d > 1e-9) || !(metres > 0)) return std::nullopt;
  return metres / d;
}

std::optional<FloorScale> scale_from_floor(const Map& map, const FloorScaleOptions& opt) {
  if (map.num_keyframes() == 0) return std::nullopt;
  const Eigen::Vector3d up_c = opt.up_in_camera.normalized();
  // The rig's up direction seen from every keyframe, averaged in the map frame.
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  for (const auto& [id, kf] : map.keyframes()) up += kf->T_cw.rotation().transpose() * up_c;
  if (up.norm() < 1e-9) return std::nullopt;
  up.normalize();
  // Candidates: points some keyframe sees below it, close to straight down (the floor right in
  // front of the car, not walls or parked cars further away).
  const double max_cos = std::cos(opt.max_angle_from_down_deg * M_PI / 180.0);
  std::vector<Eigen::Vector3d> cand;
  for (const auto& [id, p] : map.points()) {
    for (const auto& [kf_id, idx] : p->observations) {
      const KeyFrame* kf = map.keyframe(kf_id);
      if (kf != nullptr && (kf->T_cw * p->position).normalized().dot(-up_c) >= max_cos) {
        cand.push_back(p->position);
        break;
      }
    }
  }
  FloorScale best;
  best.candidates = static_cast<int>(cand.size());
  if (static_cast<int>(cand.size()) < opt.min_inliers) return std::nullopt;
  // Threshold in map units from a first guess of the camera height: the median drop from the
  // keyframes to the candidates along the rig's up direction.
  std::vector<double> cam_h;
  for (const auto& [id, kf] : map.keyframes()) cam_h.push_back(up.dot(kf->center()));
  std::vector<double> drop;
  const double mean_cam_h =
      std::accumulate(cam_h.begin(), cam_h.end(), 0.0) / static_cast<double>(cam_h.size());
  for (const auto& X : cand) drop.push_back(mean_cam_h - up.dot(X));
  std::nth_element(drop.begin(), drop.begin() + drop.size() / 2, drop.end());
  const double guess = std::abs(drop[drop.size() / 2]);
  if (!(guess > 0)) return std::nullopt;
  const double thr = opt.inlier_ratio * guess;
  const double min_cos_normal = std::cos(opt.max_normal_deviation_deg * M_PI / 180.0);

  std::mt19937 rng(opt.seed);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(cand.size()) - 1);
  std::vector<char> inl, best_inl;
  for (int it = 0; it < opt.iterations; ++it) {
    const Eigen::Vector3d& a = cand[pick(rng)];
    const Eigen::Vector3d& b = cand[pick(rng)];
    const Eigen::Vector3d& c = cand[pick(rng)];
    Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.norm() < 1e-12) continue;
    n.normalize();
    if (n.dot(up) < 0) n = -n;
    if (n.dot(up) < min_cos_normal) continue;
    const double off = -n.dot(a);
    int count = 0;
    inl.assign(cand.size(), 0);
    for (std::size_t i = 0; i < cand.size(); ++i) {
      if (std::abs(n.dot(cand[i]) + off) < thr) {
        inl[i] = 1;
        ++count;
      }
    }
    if (count > best.inliers) {
      best.inliers = count;
      best.normal = n;
      best.offset = off;
      best_inl = inl;
    }
  }
  if (best.inliers < opt.min_inliers) return std::nullopt;
  // Least-squares plane through the inliers (smallest principal direction).
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < cand.size(); ++i) {
    if (best_inl[i]) mean += cand[i];
  }
  mean /= best.inliers;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < cand.size(); ++i) {
    if (best_inl[i]) C += (cand[i] - mean) * (cand[i] - mean).transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  Eigen::Vector3d n = es.eigenvectors().col(0);
  if (n.dot(up) < 0) n = -n;
  best.normal = n;
  best.offset = -n.dot(mean);
  double h = 0;
  for (const auto& [id, kf] : map.keyframes()) h += n.dot(kf->center()) + best.offset;
  h /= static_cast<double>(map.num_keyframes());
  if (!(h > 0)) return std::nullopt;
  best.height_map_units = h;
  best.scale = opt.camera_height / h;
  return best;
}

}  // namespace valet::slam
