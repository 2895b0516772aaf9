#pragma once
// Which ground points an AVM image shows: the rule behind the "visible bays" ground truth of
// the slot evaluation (docs/perception.md). PS2.0 labels only the marking points an image
// shows; a simulated lot knows every bay, including those no camera sees. A ground point is
// visible when
//   (1) it lies inside the AVM image at least `border_m` from every edge,
//   (2) it is outside the own-car mask and some camera covers it, and
//   (3) it is not hidden by an upright box (a parked car, a pillar, a wall): it is outside
//       every box's footprint, and the cameras whose rays to it pass through a box carry less
//       than `max_hidden_weight` of its AVM blend weight (the AVM paints a box standing up as
//       its shadow on the ground seen from the camera, smeared outward).
// Purely geometric: the rig, the AVM's own blending weights and the boxes, never the image.
#include <Eigen/Core>
#include <vector>

#include "valet/camera/rig.h"
#include "valet/geometry/se3.h"
#include "valet/surround/views.h"

namespace valet::surround {

// An upright box: a rectangle on the ground (centre, heading from +x, half sizes) from z0 to
// z1, metres, in the world frame.
struct UprightBox {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double heading = 0;
  Eigen::Vector2d half = Eigen::Vector2d::Zero();
  double z0 = 0, z1 = 0;
};

struct VisibilityOptions {
  double border_m = 0.5;           // (1)
  double max_hidden_weight = 0.5;  // (3)
};

enum class GroundVisibility {
  kVisible,
  kOutside,   // outside the image or within border_m of its edge
  kOwnCar,    // under the own-car mask, or no camera covers it
  kOccluded,  // inside a box's footprint, or hidden from the cameras that image it
};
const char* ground_visibility_name(GroundVisibility v);

// Whether the segment from `a` to `b` (world frame) passes through the box.
bool segment_hits_box(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const UprightBox& box);

class AvmVisibility {
 public:
  // `avm`: the AVM the detector ran on (geometry and blending as built by build_avm_lut).
  AvmVisibility(const camera::Rig& rig, const AvmOptions& avm, VisibilityOptions opt = {});
  // `ground_w`: a ground point in the world frame; `T_world_vehicle`: the vehicle's pose;
  // `boxes`: world-frame boxes.
  GroundVisibility classify(const Eigen::Vector2d& ground_w, const geometry::SE3& T_world_vehicle,
                            const std::vector<UprightBox>& boxes) const;

 private:
  AvmOptions avm_;
  VisibilityOptions opt_;
  AvmSampler sampler_;
  std::vector<Eigen::Vector3d> cam_pos_;  // vehicle frame, in sampler camera order
};

}  // namespace valet::surround
