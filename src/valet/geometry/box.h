#pragma once
// Line against axis-aligned box: the slab test shared by the AVM's own-body occlusion, the
// SLAM own-body mask and the AVM visibility rule.
#include <algorithm>
#include <cmath>

#include <Eigen/Core>

namespace valet::geometry {

// Whether o + t d meets the box [lo, hi] for some t in [*t0, *t1]; on success *t0, *t1 narrow
// to the part inside. A direction component parallel to a slab (|d_i| < 1e-12) needs o inside
// it.
inline bool clip_to_box(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                        const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double* t0,
                        double* t1) {
  for (int i = 0; i < 3; ++i) {
    if (std::abs(d[i]) < 1e-12) {
      if (o[i] < lo[i] || o[i] > hi[i]) return false;
      continue;
    }
    double a = (lo[i] - o[i]) / d[i], b = (hi[i] - o[i]) / d[i];
    if (a > b) std::swap(a, b);
    *t0 = std::max(*t0, a);
    *t1 = std::min(*t1, b);
    if (*t0 > *t1) return false;
  }
  return true;
}

}  // namespace valet::geometry
