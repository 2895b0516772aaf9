#include "valet/surround/visibility.h"

#include <algorithm>
#include <cmath>

#include "valet/geometry/box.h"

namespace valet::surround {

const char* ground_visibility_name(GroundVisibility v) {
  switch (v) {
    case GroundVisibility::kVisible:
      return "visible";
    case GroundVisibility::kOutside:
      return "border";
    case GroundVisibility::kOwnCar:
      return "own-car";
    case GroundVisibility::kOccluded:
      return "occluded";
  }
  return "visible";
}

bool segment_hits_box(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const UprightBox& box) {
  // Into the box's frame (rotation about z), then a slab test on t in [0, 1].
  const double c = std::cos(box.heading), s = std::sin(box.heading);
  auto local = [&](const Eigen::Vector3d& p) {
    const double dx = p.x() - box.center.x(), dy = p.y() - box.center.y();
    return Eigen::Vector3d(c * dx + s * dy, -s * dx + c * dy, p.z());
  };
  const Eigen::Vector3d la = local(a), d = local(b) - la;
  const Eigen::Vector3d lo(-box.half.x(), -box.half.y(), box.z0);
  const Eigen::Vector3d hi(box.half.x(), box.half.y(), box.z1);
  double t0 = 0.0, t1 = 1.0;
  return geometry::clip_to_box(la, d, lo, hi, &t0, &t1);
}

AvmVisibility::AvmVisibility(const camera::Rig& rig, const AvmOptions& avm, VisibilityOptions opt)
    : avm_(avm), opt_(opt), sampler_(rig, avm) {
  for (const camera::RigCamera* c : sampler_.cameras()) {
    cam_pos_.push_back(c->T_vehicle_camera.translation());
  }
}

GroundVisibility AvmVisibility::classify(const Eigen::Vector2d& ground_w,
                                         const geometry::SE3& T_world_vehicle,
                                         const std::vector<UprightBox>& boxes) const {
  const Eigen::Vector3d gw(ground_w.x(), ground_w.y(), 0.0);
  const Eigen::Vector3d gv = T_world_vehicle.inverse() * gw;
  const AvmGeometry& g = avm_.geometry;
  const Eigen::Vector2d px = g.to_pixel(gv.head<2>());
  const double m = opt_.border_m * g.ppm;
  // Pixel centres at integer coordinates: the image spans [-0.5, size - 0.5].
  if (px.x() < m - 0.5 || px.y() < m - 0.5 || px.x() > g.width() - 0.5 - m ||
      px.y() > g.height() - 0.5 - m) {
    return GroundVisibility::kOutside;
  }
  std::array<AvmSample, kMaxContributors> samples;
  const int n = sampler_.sample(gv.head<2>(), &samples);
  if (n == 0) return GroundVisibility::kOwnCar;
  // Inside a footprint: the box stands on the point (or hangs over it).
  for (const UprightBox& b : boxes) {
    const double c = std::cos(b.heading), s = std::sin(b.heading);
    const Eigen::Vector2d d = ground_w - b.center;
    if (std::abs(c * d.x() + s * d.y()) <= b.half.x() &&
        std::abs(-s * d.x() + c * d.y()) <= b.half.y()) {
      return GroundVisibility::kOccluded;
    }
  }
  double total = 0, hidden = 0;
  for (int k = 0; k < n; ++k) {
    const double w = samples[k].weight;
    total += w;
    const Eigen::Vector3d cam = T_world_vehicle * cam_pos_[samples[k].camera];
    for (const UprightBox& b : boxes) {
      if (segment_hits_box(cam, gw, b)) {
        hidden += w;
        break;
      }
    }
  }
  if (total <= 0) return GroundVisibility::kOwnCar;
  return hidden >= opt_.max_hidden_weight * total ? GroundVisibility::kOccluded
                                                  : GroundVisibility::kVisible;
}

}  // namespace valet::surround
