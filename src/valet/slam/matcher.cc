#include "valet/slam/matcher.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace valet::slam {
namespace {

// Keeps, for every b, the match with the smallest distance.
std::vector<Match> one_to_one(std::vector<Match> m) {
  std::sort(m.begin(), m.end(), [](const Match& x, const Match& y) {
    return x.distance != y.distance ? x.distance < y.distance : x.a < y.a;
  });
  std::vector<Match> out;
  std::vector<char> used_a, used_b;
  int max_a = 0, max_b = 0;
  for (const Match& x : m) {
    max_a = std::max(max_a, x.a + 1);
    max_b = std::max(max_b, x.b + 1);
  }
  used_a.assign(max_a, 0);
  used_b.assign(max_b, 0);
  for (const Match& x : m) {
    if (used_a[x.a] || used_b[x.b]) continue;
    used_a[x.a] = used_b[x.b] = 1;
    out.push_back(x);
  }
  std::sort(out.begin(), out.end(), [](const Match& x, const Match& y) { return x.a < y.a; });
  return out;
}

}  // namespace

std::vector<Match> match_in_window(const Features& a, const Features& b, double radius,
                                   double ratio, int max_distance,
                                   const std::vector<cv::Point2f>* centers) {
  std::vector<Match> m;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const cv::KeyPoint& k = a.keypoints[i];
    const cv::Point2f c = centers ? (*centers)[i] : k.pt;
    const auto cand = b.in_radius({c.x, c.y}, radius, std::max(0, k.octave - 1), k.octave + 1);
    int best = std::numeric_limits<int>::max(), second = best, best_j = -1;
    for (int j : cand) {
      const int d = hamming(a.descriptor(i), b.descriptor(j));
      if (d < best) {
        second = best;
        best = d;
        best_j = j;
      } else if (d < second) {
        second = d;
      }
    }
    if (best_j >= 0 && best <= max_distance && best < ratio * second) {
      m.push_back({static_cast<int>(i), best_j, best});
    }
  }
  return one_to_one(std::move(m));
}

std::vector<Match> match_descriptors(const cv::Mat& da, const cv::Mat& db, double ratio,
                                     int max_distance) {
  std::vector<Match> m;
  for (int i = 0; i < da.rows; ++i) {
    const uint8_t* d1 = da.ptr<uint8_t>(i);
    int best = std::numeric_limits<int>::max(), second = best, best_j = -1;
    for (int j = 0; j < db.rows; ++j) {
      const int d = hamming(d1, db.ptr<uint8_t>(j));
      if (d < best) {
        second = best;
        best = d;
        best_j = j;
      } else if (d < second) {
        second = d;
      }
    }
    if (best_j >= 0 && best <= max_distance && best < ratio * second)
      m.push_back({i, best_j, best});
  }
  return one_to_one(std::move(m));
}

int match_by_projection(const Map& map, const std::vector<int64_t>& point_ids,
                        const geometry::SE3& T_cw, const ImageGeometry& geom,
                        const ScalePyramid& pyr, const Features& f, std::vector<int64_t>* matched,
                        const ProjectionOptions& opt, std::vector<int64_t>* in_view) {
  int n = 0;
  const Eigen::Vector3d center = T_cw.inverse().translation();
  std::vector<int> best_dist(f.size(), std::numeric_limits<int>::max());
  for (int64_t pid : point_ids) {
    const MapPoint* p = map.point(pid);
    if (p == nullptr) continue;
    const Eigen::Vector3d pc = T_cw * p->position;
    Eigen::Vector2d px;
    if (pc.norm() < 1e-9 || !geom.bearing_to_pixel(pc.normalized(), &px)) continue;
    const Eigen::Vector3d ray = (p->position - center).normalized();
    if (ray.dot(p->normal) < opt.min_view_cos) continue;
    if (in_view) in_view->push_back(pid);
    const double r = opt.radius * pyr.scale[std::min<std::size_t>(2, pyr.scale.size() - 1)];
    int best = std::numeric_limits<int>::max(), second = best, best_i = -1;
    for (int i : f.in_radius(px, r)) {
      if ((*matched)[i] != kNone) continue;
      const int d = hamming(p->descriptor.ptr<uint8_t>(0), f.descriptor(i));
      if (d < best) {
        second = best;
        best = d;
        best_i = i;
      } else if (d < second) {
        second = d;
      }
    }
    if (best_i < 0 || best > opt.max_distance || best > opt.ratio * second) continue;
    if (best >= best_dist[best_i]) continue;
    best_dist[best_i] = best;
    (*matched)[best_i] = pid;
    ++n;
  }
  // A keypoint claimed by two points keeps the better one; the loser was overwritten above.
  return n;
}

std::vector<Match> match_for_triangulation(const KeyFrame& k1, const KeyFrame& k2,
                                           double max_epipolar_angle, double ratio) {
  // Essential matrix from the poses: a bearing b1 maps to the plane normal n = E b1 in view 2.
  const geometry::SE3 T21 = k2.T_cw * k1.T_cw.inverse();
  const Eigen::Matrix3d E = geometry::hat(T21.translation().normalized()) * T21.rotation();
  const double max_sin = std::sin(max_epipolar_angle);
  std::vector<int> free2;
  for (std::size_t j = 0; j < k2.features.size(); ++j) {
    if (k2.points[j] == kNone) free2.push_back(static_cast<int>(j));
  }
  std::vector<Match> m;
  for (std::size_t i = 0; i < k1.features.size(); ++i) {
    if (k1.points[i] != kNone) continue;
    const Eigen::Vector3d n = E * k1.features.bearings[i];
    const double nn = n.norm();
    if (nn < 1e-12) continue;
    const Eigen::Vector3d rb1 = T21.rotation() * k1.features.bearings[i];
    int best = std::numeric_limits<int>::max(), second = best, best_j = -1;
    const uint8_t* d1 = k1.features.descriptor(i);
    for (int j : free2) {
      const Eigen::Vector3d& b2 = k2.features.bearings[j];
      if (std::abs(b2.dot(n)) / nn > max_sin) continue;
      // The rays must diverge forwards: b2 rotated back must not point behind b1's ray.
      if (rb1.dot(b2) < 0.0) continue;
      const int d = hamming(d1, k2.features.descriptor(j));
      if (d < best) {
        second = best;
        best = d;
        best_j = j;
      } else if (d < second) {
        second = d;
      }
    }
    if (best_j >= 0 && best <= kMatchLow && best < ratio * second) {
      m.push_back({static_cast<int>(i), best_j, best});
    }
  }
  return one_to_one(std::move(m));
}

}  // namespace valet::slam
