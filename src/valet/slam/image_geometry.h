#pragma once
// Where SLAM's bearings come from: an image plus the geometry that maps its pixels to unit
// bearing vectors in the camera frame (OpenCV axes) and back. Everything downstream of feature
// extraction works on bearings only, so any image source works: the five-face cubemap of a
// fisheye (CubemapSLAM's choice), or the raw fisheye image itself.
#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "valet/camera/camera_model.h"
#include "valet/camera/rig.h"

namespace valet::slam {

class ImageGeometry {
 public:
  virtual ~ImageGeometry() = default;
  virtual int width() const = 0;
  virtual int height() const = 0;
  // Regions over which features are spread evenly (the cubemap faces, or the whole image).
  virtual const std::vector<cv::Rect>& regions() const = 0;
  // 255 where a pixel carries image content (inside the source camera's field of view).
  virtual const cv::Mat& mask() const = 0;
  virtual bool pixel_to_bearing(const Eigen::Vector2d& px, Eigen::Vector3d* bearing) const = 0;
  // False when the bearing falls outside the image or on a masked pixel.
  virtual bool bearing_to_pixel(const Eigen::Vector3d& bearing, Eigen::Vector2d* px) const = 0;
  // Angle one level-0 pixel subtends near the centre of a region, rad (sets residual sigmas).
  virtual double pixel_angle() const = 0;
};

// The five-face cubemap of one camera in CubemapSLAM's unfolded layout (3 x 3 grid of
// face_size squares, corners empty):
//        .   up    .
//      left front right
//        .  down   .
// Faces are 90° pinholes with focal face_size / 2; face frames follow the unfolding so that
// neighbouring faces meet without a seam (same convention as surround::Cubemap).
class CubemapGeometry final : public ImageGeometry {
 public:
  enum Face { kFront = 0, kLeft = 1, kRight = 2, kUp = 3, kDown = 4 };

  // `source`: the camera the cubemap is rendered from; its field of view sets the mask (nullptr:
  // every face pixel is valid, e.g. for synthetic tests).
  explicit CubemapGeometry(int face_size, const camera::CameraModel* source = nullptr);

  int width() const override { return 3 * face_; }
  int height() const override { return 3 * face_; }
  const std::vector<cv::Rect>& regions() const override { return rects_; }
  const cv::Mat& mask() const override { return mask_; }
  bool pixel_to_bearing(const Eigen::Vector2d& px, Eigen::Vector3d* bearing) const override;
  bool bearing_to_pixel(const Eigen::Vector3d& bearing, Eigen::Vector2d* px) const override;
  double pixel_angle() const override { return 2.0 / face_; }

  int face_size() const { return face_; }
  const Eigen::Matrix3d& R_camera_face(int face) const { return R_[face]; }
  // Removes from the mask every pixel whose bearing (camera frame) `hidden` says is not the
  // world, e.g. the vehicle's own body (see mask_own_body).
  void mask_out(const std::function<bool(const Eigen::Vector3d&)>& hidden);
  // Face of a cubemap pixel, -1 in the corners and outside.
  int face_at(const Eigen::Vector2d& px) const;

 private:
  int face_;
  double f_, c_;
  std::array<Eigen::Matrix3d, 5> R_;
  std::vector<cv::Rect> rects_;
  cv::Mat mask_;
};

// The raw image of a camera model used directly (no cubemap): one region, the model's own
// projection. Works for any lens the model handles, beyond 180° included.
class CameraGeometry final : public ImageGeometry {
 public:
  explicit CameraGeometry(camera::CameraPtr camera);
  int width() const override { return cam_->width(); }
  int height() const override { return cam_->height(); }
  const std::vector<cv::Rect>& regions() const override { return rects_; }
  const cv::Mat& mask() const override { return mask_; }
  bool pixel_to_bearing(const Eigen::Vector2d& px, Eigen::Vector3d* bearing) const override;
  bool bearing_to_pixel(const Eigen::Vector3d& bearing, Eigen::Vector2d* px) const override;
  double pixel_angle() const override { return pixel_angle_; }

 private:
  camera::CameraPtr cam_;
  std::vector<cv::Rect> rects_;
  cv::Mat mask_;
  double pixel_angle_;
};

// Renders the cubemap of a camera image with cv::remap (a small stand-in for the surround
// module's LUT so SLAM does not depend on it; same layout and face frames).
class CubemapRenderer {
 public:
  CubemapRenderer(const camera::CameraModel& source, int face_size);
  const CubemapGeometry& geometry() const { return geometry_; }
  // Grey cubemap of a grey or BGR image of the source camera's size.
  cv::Mat render(const cv::Mat& image) const;

 private:
  CubemapGeometry geometry_;
  cv::Mat map1_, map2_;
  int src_w_, src_h_;
};

// Whether a camera-frame bearing of `cam` sees the vehicle's own body: a box over the footprint
// from the floor up to just below the camera, pulled in behind the camera. Features there move
// with the camera, and to SLAM they look like points at infinity that do not turn with the
// world: they hold the estimate still.
bool sees_own_body(const camera::RigCamera& cam, const camera::VehicleGeometry& g,
                   const Eigen::Vector3d& bearing);

// The cubemap geometry SLAM tracks a rig camera on: masked by the lens's field of view and by
// the vehicle's own body.
std::shared_ptr<CubemapGeometry> rig_cubemap_geometry(const camera::Rig& rig,
                                                      const std::string& camera, int face_size);

}  // namespace valet::slam
