#include "valet/slam/trajectory_eval.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "valet/common/error.h"

namespace valet::slam {

using geometry::SE3;
using geometry::Sim3;

std::vector<std::pair<StampedPose, StampedPose>> associate(const std::vector<StampedPose>& est,
                                                           const std::vector<StampedPose>& gt,
                                                           double max_dt) {
  std::vector<std::pair<StampedPose, StampedPose>> out;
  if (gt.empty()) return out;
  std::vector<StampedPose> g = gt;
  std::sort(g.begin(), g.end(), [](const auto& a, const auto& b) { return a.t < b.t; });
  for (const StampedPose& e : est) {
    auto it = std::lower_bound(g.begin(), g.end(), e.t,
                               [](const StampedPose& p, double t) { return p.t < t; });
    const StampedPose* best = nullptr;
    if (it != g.end()) best = &*it;
    if (it != g.begin() && (best == nullptr || std::abs((it - 1)->t - e.t) < std::abs(best->t - e.t))) {
      best = &*(it - 1);
    }
    if (best != nullptr && std::abs(best->t - e.t) <= max_dt) out.emplace_back(e, *best);
  }
  return out;
}

TrajectoryErrors evaluate_trajectory(const std::vector<StampedPose>& est,
                                     const std::vector<StampedPose>& gt, Alignment align,
                                     double rpe_delta, double max_dt) {
  const auto pairs = associate(est, gt, max_dt);
  if (pairs.size() < 3) {
    throw InputError("trajectory evaluation: only " + std::to_string(pairs.size()) +
                     " poses share timestamps with the ground truth (need 3)");
  }
  TrajectoryErrors r;
  r.matched = static_cast<int>(pairs.size());
  Eigen::Matrix3Xd src(3, pairs.size()), dst(3, pairs.size());
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    src.col(i) = pairs[i].first.T_world_body.translation();
    dst.col(i) = pairs[i].second.T_world_body.translation();
    if (i > 0) r.path_length += (dst.col(i) - dst.col(i - 1)).norm();
  }
  if (align != Alignment::kNone) r.alignment = Sim3::align(src, dst, align == Alignment::kSim3);
  r.scale = r.alignment.scale();
  r.scale_error_percent = std::abs(1.0 - r.scale) * 100.0;
  double sum2 = 0;
  std::vector<SE3> e_al(pairs.size());
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    const double e = (r.alignment * src.col(i) - dst.col(i)).norm();
    sum2 += e * e;
    r.ate_max = std::max(r.ate_max, e);
    const SE3& T = pairs[i].first.T_world_body;
    e_al[i] = SE3(r.alignment.quaternion() * T.quaternion(), r.alignment * T.translation());
  }
  r.ate_rmse = std::sqrt(sum2 / double(pairs.size()));
  r.ate_percent = r.path_length > 0 ? 100.0 * r.ate_rmse / r.path_length : 0.0;
  // RPE: from each pose to the first one at least rpe_delta further along the true path.
  std::vector<double> along(pairs.size(), 0.0);
  for (std::size_t i = 1; i < pairs.size(); ++i) {
    along[i] = along[i - 1] + (dst.col(i) - dst.col(i - 1)).norm();
  }
  double st = 0, sr = 0;
  int n = 0;
  for (std::size_t i = 0, j = 0; i < pairs.size(); ++i) {
    j = std::max(j, i);
    while (j < pairs.size() && along[j] - along[i] < rpe_delta) ++j;
    if (j >= pairs.size()) break;
    const SE3 dg = pairs[i].second.T_world_body.inverse() * pairs[j].second.T_world_body;
    const SE3 de = e_al[i].inverse() * e_al[j];
    const SE3 err = dg.inverse() * de;
    st += err.translation().squaredNorm();
    const double a = Eigen::AngleAxisd(err.quaternion()).angle() * 180.0 / M_PI;
    sr += a * a;
    ++n;
  }
  if (n > 0) {
    r.rpe_trans_rmse = std::sqrt(st / n);
    r.rpe_rot_rmse_deg = std::sqrt(sr / n);
  }
  return r;
}

std::vector<StampedPose> read_tum(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open trajectory");
  std::vector<StampedPose> out;
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ss(line);
    double v[8];
    for (double& x : v) {
      if (!(ss >> x)) {
        throw InputError(path + ":" + std::to_string(lineno) +
                         ": expected 't x y z qx qy qz qw'");
      }
    }
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (!std::isfinite(q.norm()) || q.norm() < 1e-6) {
      throw InputError(path + ":" + std::to_string(lineno) + ": invalid quaternion");
    }
    out.push_back({v[0], SE3(q.normalized(), Eigen::Vector3d(v[1], v[2], v[3]))});
  }
  return out;
}

void write_tum(const std::vector<StampedPose>& poses, const std::string& path) {
  std::ofstream out(path);
  if (!out) throw InputError(path + ": cannot write trajectory");
  out << "# t x y z qx qy qz qw\n" << std::setprecision(9);
  for (const StampedPose& p : poses) {
    const auto& t = p.T_world_body.translation();
    const auto& q = p.T_world_body.quaternion();
    out << std::fixed << std::setprecision(6) << p.t << ' ' << std::setprecision(9) << t.x() << ' '
        << t.y() << ' ' << t.z() << ' ' << q.x() << ' ' << q.y() << ' ' << q.z() << ' ' << q.w()
        << '\n';
  }
}

}  // namespace valet::slam
