#pragma once
// The target views a LUT can be built for: the AVM bird's-eye image of the ground plane, ROI
// tables of it, the five-face cubemap of one camera and a plain perspective undistortion.
#include <array>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "valet/camera/rig.h"
#include "valet/surround/lut.h"

namespace valet::surround {

// The AVM image of the ground plane z = 0. Image up is vehicle forward (+x), image right is
// vehicle right (-y). Pixel centres sit at integer coordinates (like the camera models) and the
// vehicle-frame point `center` lands on pixel (width/2, height/2).
struct AvmGeometry {
  double extent_width = 10.0;   // lateral extent (image width), m
  double extent_height = 10.0;  // longitudinal extent (image height), m
  double ppm = 60.0;            // pixels per metre
  Eigen::Vector2d center{0.0, 0.0};  // vehicle (x, y) at the image centre, m

  int width() const;
  int height() const;
  Eigen::Vector2d to_pixel(const Eigen::Vector2d& ground_xy) const;
  Eigen::Vector2d to_ground(const Eigen::Vector2d& pixel) const;
  // "10x10 m at 60 px/m (600x600), centre (1.35, 0)".
  std::string describe() const;
};

// The default geometry of a rig: PS2.0's 10 m x 10 m at 60 px/m (600 x 600) around the vehicle's
// footprint centre for passenger cars; smaller vehicles (under 3 m long, e.g. the ride-on car)
// park in a lot scaled to their width and get a 600 x 600 image wide enough to reach across
// half their aisle and into the bays beside it (6.5 m at 92.3 px/m for the ride-on rig).
AvmGeometry default_avm_geometry(const camera::Rig& rig);

// The geometry a bay search uses: the default one, widened for any vehicle as for the small
// ones, to reach across half an aisle as wide as the vehicle's turning circle needs and half a
// bay depth beyond it. A passenger car's lot, generated that way, puts its bay entrances at the
// edge of PS2.0's 10 m; this gives 15 m at 40 px/m for the passenger rig, and the default for
// the ride-on.
AvmGeometry lot_avm_geometry(const camera::Rig& rig);

// How the ground is mapped into a camera.
enum class GroundMapping {
  kRigidPose,   // the 3-D extrinsics: consistent with everything else in the rig
  kHomography,  // RigCamera::ground_homography where present (reproduces imports exactly)
};

struct AvmOptions {
  AvmGeometry geometry;
  GroundMapping mapping = GroundMapping::kRigidPose;
  bool mask_vehicle = true;   // leave the vehicle's footprint empty
  double mask_margin = 0.10;  // grown by this much, m
  // Width of the seam blend, in degrees of difference between the two cameras' viewing angles
  // (the angle between a camera's horizontal heading and the direction to the ground point).
  double blend_band_deg = 20.0;
  // Each camera fades out over this margin before its coverage ends (field of view or image
  // border), so coverage holes never show as hard edges.
  double edge_fade_deg = 8.0;
  double edge_fade_px = 16.0;
  // The vehicle's own body hides ground beside it from some cameras (e.g. the front camera's
  // view past the front corners along the flanks). Modelled as a box over the footprint from
  // body_bottom_m up to 90 % of the lowest camera's height, each camera just outside it; ground
  // a camera sees only through the box comes from another camera.
  bool body_occlusion = true;
  double body_bottom_m = 0.10;
  // Only these cameras (empty: all the rig's cameras).
  std::vector<std::string> cameras;
};

// Maps a rig camera's homography convention: RigCamera::ground_homography maps vehicle ground
// points (x, y, 1), metres, to the camera's normalized image plane (x/z, y/z, 1), i.e. for a
// rigid pose H ∝ [r1 r2 t] of T_camera_vehicle.
std::optional<Eigen::Vector3d> ground_bearing(const camera::RigCamera& cam, GroundMapping mapping,
                                              const Eigen::Vector2d& ground_xy);

// One camera's view of one ground point: where it lands in the image and how much it counts.
struct AvmSample {
  int camera = 0;  // index into the list the sampler was made with
  Eigen::Vector2d pixel;
  double weight = 0;
};

// The per-point computation behind the AVM table, exposed so the exact same geometry and
// weights can be evaluated directly (e.g. by a benchmark that skips the table).
class AvmSampler {
 public:
  AvmSampler(const camera::Rig& rig, const AvmOptions& opt);
  const std::vector<const camera::RigCamera*>& cameras() const { return cams_; }
  // Fills up to kMaxContributors samples, strongest first; returns how many (0: not seen or
  // masked).
  int sample(const Eigen::Vector2d& ground_xy, std::array<AvmSample, kMaxContributors>* out) const;
  bool masked(const Eigen::Vector2d& ground_xy) const;

 private:
  AvmOptions opt_;
  std::vector<const camera::RigCamera*> cams_;
  std::vector<Eigen::Vector2d> cam_xy_, cam_heading_;
  std::vector<Eigen::Vector2d> footprint_;  // grown by the margin, counter-clockwise
  std::vector<Eigen::Vector3d> cam_pos_;
  std::vector<Eigen::Vector3d> body_lo_, body_hi_;  // per camera; empty: no occlusion
  bool hidden_by_body(std::size_t k, const Eigen::Vector2d& ground_xy) const;
};

// The description (LutHeader::description) a table built with these parameters carries, so a
// loaded table can be checked against what is asked for.
std::string describe_avm(const AvmOptions& opt, ViewKind kind = ViewKind::kAvm);

Lut build_avm_lut(const camera::Rig& rig, const AvmOptions& opt);
// Only the pixels inside `rois` (AVM pixel rectangles, clipped to the image); the output of
// apply() is still the full AVM image size with the ROI pixels filled.
Lut build_roi_lut(const camera::Rig& rig, const AvmOptions& opt, const std::vector<cv::Rect>& rois);
// The strips left and right of the vehicle where bays are searched: the full AVM height and
// `strip_width_m` outward from the footprint's sides (clipped to the image).
std::vector<cv::Rect> side_strip_rois(const camera::Rig& rig, const AvmGeometry& geometry,
                                      double strip_width_m = 3.0);

// The five-face cubemap of one camera, CubemapSLAM's layout: 90° pinhole faces in a 3 x 3 grid
// of face_size squares, unfolded around the front face:
//
//        .   up    .
//      left front right
//        .  down   .
//
// (the four corners stay empty). Face frames: z along the face's direction, x and y follow the
// unfolding so neighbouring faces meet without a seam.
enum class CubeFace : int { kFront = 0, kLeft = 1, kRight = 2, kUp = 3, kDown = 4 };
const char* cube_face_name(CubeFace face);

class Cubemap {
 public:
  explicit Cubemap(int face_size);
  int face_size() const { return face_; }
  int width() const { return 3 * face_; }
  int height() const { return 3 * face_; }
  // Rotation taking bearings in the face frame to the camera frame.
  const Eigen::Matrix3d& R_camera_face(CubeFace face) const { return R_[int(face)]; }
  cv::Rect face_rect(CubeFace face) const;
  // Face focal length and principal point (identical for all faces), pixels within a face.
  double focal() const { return face_ / 2.0; }
  double principal() const { return (face_ - 1) / 2.0; }
  // The face of a cubemap pixel; nullopt in the empty corners and outside.
  std::optional<CubeFace> face_at(const Eigen::Vector2d& px) const;
  // Unit bearing in the camera frame of a cubemap pixel; false in the corners.
  bool pixel_to_bearing(const Eigen::Vector2d& px, Eigen::Vector3d* bearing) const;
  // Cubemap pixel of a camera-frame bearing (on the face it points at); false when that face is
  // the missing back face.
  bool bearing_to_pixel(const Eigen::Vector3d& bearing, Eigen::Vector2d* px,
                        CubeFace* face = nullptr) const;

 private:
  int face_;
  std::array<Eigen::Matrix3d, 5> R_;
};

Lut build_cubemap_lut(const camera::Rig& rig, const std::string& camera, int face_size);
std::string describe_cubemap(const std::string& camera, int face_size);

// A virtual pinhole camera looking through one rig camera: K, size and its rotation.
struct PerspectiveView {
  int width = 640, height = 480;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d R_camera_view = Eigen::Matrix3d::Identity();
  // Centred principal point, focal length from the horizontal field of view.
  static PerspectiveView from_fov(int width, int height, double hfov_deg);
};

Lut build_perspective_lut(const camera::Rig& rig, const std::string& camera,
                          const PerspectiveView& view);
std::string describe_perspective(const std::string& camera, const PerspectiveView& view);

}  // namespace valet::surround
