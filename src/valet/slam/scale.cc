#include "valet/slam/scale.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <set>

#include <Eigen/Eigenvalues>

namespace valet::slam {

std::optional<double> scale_from_distance(const SE3& T1_cw, const SE3& T2_cw, double metres) {
  const double d = (T1_cw.inverse().translation() - T2_cw.inverse().translation()).norm();
  if (!(d > 1e-9) || !(metres > 0)) return std::nullopt;
  return metres / d;
}

namespace {

// RANSAC plane (normal within the allowed deviation of `up`) through `pts`, refined by least
// squares on its inliers. Returns the inlier count (0: none found).
int fit_floor(const std::vector<Eigen::Vector3d>& pts, const Eigen::Vector3d& up, double thr,
              double min_cos_normal, int iterations, std::mt19937& rng, Eigen::Vector3d* normal,
              double* offset) {
  if (pts.size() < 3) return 0;
  std::uniform_int_distribution<int> pick(0, static_cast<int>(pts.size()) - 1);
  int best = 0;
  Eigen::Vector3d bn = up;
  double bo = 0;
  for (int it = 0; it < iterations; ++it) {
    const Eigen::Vector3d& a = pts[pick(rng)];
    const Eigen::Vector3d& b = pts[pick(rng)];
    const Eigen::Vector3d& c = pts[pick(rng)];
    Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.norm() < 1e-12) continue;
    n.normalize();
    if (n.dot(up) < 0) n = -n;
    if (n.dot(up) < min_cos_normal) continue;
    const double off = -n.dot(a);
    int count = 0;
    for (const auto& p : pts) count += std::abs(n.dot(p) + off) < thr;
    if (count > best) {
      best = count;
      bn = n;
      bo = off;
    }
  }
  if (best < 3) return 0;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  int n_in = 0;
  for (const auto& p : pts) {
    if (std::abs(bn.dot(p) + bo) < thr) {
      mean += p;
      ++n_in;
    }
  }
  mean /= n_in;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) {
    if (std::abs(bn.dot(p) + bo) < thr) C += (p - mean) * (p - mean).transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  Eigen::Vector3d n = es.eigenvectors().col(0);
  if (n.dot(up) < 0) n = -n;
  *normal = n;
  *offset = -n.dot(mean);
  return best;
}

}  // namespace

std::optional<FloorScale> scale_from_floor(const Map& map, const FloorScaleOptions& opt) {
  if (map.num_keyframes() == 0) return std::nullopt;
  const Eigen::Vector3d up_c = opt.up_in_camera.normalized();
  const double max_cos = std::cos(opt.max_angle_from_down_deg * M_PI / 180.0);
  const double min_cos_normal = std::cos(opt.max_normal_deviation_deg * M_PI / 180.0);
  std::mt19937 rng(opt.seed);
  // Per keyframe: the floor it sees below itself (points within the cone around straight
  // down), a local plane, and its height above it. Local planes follow a map that is not
  // perfectly flat after drift correction; the median over keyframes rejects the odd bad fit.
  FloorScale out;
  std::vector<double> heights;
  std::set<int64_t> candidates, inliers;
  Eigen::Vector3d normal_sum = Eigen::Vector3d::Zero();
  for (const auto& [id, kf] : map.keyframes()) {
    const Eigen::Vector3d up = kf->T_cw.rotation().transpose() * up_c;
    const Eigen::Vector3d c = kf->center();
    std::vector<Eigen::Vector3d> pts;
    std::vector<int64_t> ids;
    std::vector<double> drop;
    for (int64_t pid : kf->points) {
      const MapPoint* p = map.point(pid);
      if (p == nullptr) continue;
      if ((kf->T_cw * p->position).normalized().dot(-up_c) < max_cos) continue;
      pts.push_back(p->position);
      ids.push_back(pid);
      drop.push_back(up.dot(c - p->position));
    }
    if (static_cast<int>(pts.size()) < opt.min_inliers) continue;
    candidates.insert(ids.begin(), ids.end());
    std::nth_element(drop.begin(), drop.begin() + drop.size() / 2, drop.end());
    const double guess = drop[drop.size() / 2];
    if (!(guess > 0)) continue;
    Eigen::Vector3d n = up;
    double off = 0;
    const int count = fit_floor(pts, up, opt.inlier_ratio * guess, min_cos_normal,
                                opt.iterations, rng, &n, &off);
    if (count < opt.min_inliers) continue;
    const double h = n.dot(c) + off;
    if (!(h > 0)) continue;
    heights.push_back(h);
    normal_sum += n;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (std::abs(n.dot(pts[i]) + off) < opt.inlier_ratio * guess) inliers.insert(ids[i]);
    }
  }
  out.candidates = static_cast<int>(candidates.size());
  out.inliers = static_cast<int>(inliers.size());
  out.keyframes = static_cast<int>(heights.size());
  if (heights.size() < 3) return std::nullopt;
  std::nth_element(heights.begin(), heights.begin() + heights.size() / 2, heights.end());
  out.height_map_units = heights[heights.size() / 2];
  out.scale = opt.camera_height / out.height_map_units;
  out.normal = normal_sum.normalized();
  out.offset = 0.0;
  return out;
}

}  // namespace valet::slam
