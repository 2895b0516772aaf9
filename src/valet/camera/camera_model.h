#pragma once
// One interface for every camera model. Camera frame: OpenCV (x right, y down, z forward).
// Pixels: (u, v) = (column, row), the centre of the top-left pixel is (0, 0).
#include <Eigen/Core>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace valet::camera {

using Jacobian23 = Eigen::Matrix<double, 2, 3>;

class CameraModel {
 public:
  CameraModel(int width, int height) : width_(width), height_(height) {}
  virtual ~CameraModel() = default;

  // Model name as written in rig files: "kannala_brandt", "ocam", "pinhole_radtan",
  // "double_sphere".
  virtual std::string model_name() const = 0;
  virtual std::unique_ptr<CameraModel> clone() const = 0;

  // Projects a point in the camera frame. Returns false when the point is outside the model's
  // field of view or its projection leaves the image (the pixel is still written where defined).
  // J, when given, receives d(pixel)/d(point).
  virtual bool project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel,
                       Jacobian23* J = nullptr) const = 0;

  // Unit bearing vector of a pixel. Returns false for pixels the model cannot invert or that lie
  // outside the field of view. Bearings with z <= 0 are valid for lenses wider than 180°.
  virtual bool unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const = 0;

  // Largest angle from the optical axis that the model accepts (half the field of view), rad.
  double max_angle() const { return max_angle_; }
  double fov_deg() const { return 2.0 * max_angle_ * 180.0 / M_PI; }
  void set_max_angle(double rad) { max_angle_ = rad; }

  int width() const { return width_; }
  int height() const { return height_; }
  bool in_image(const Eigen::Vector2d& px) const {
    return px.x() >= -0.5 && px.y() >= -0.5 && px.x() <= width_ - 0.5 && px.y() <= height_ - 0.5;
  }

  // 255 where a pixel unprojects to a bearing inside the field of view, else 0.
  cv::Mat valid_mask() const;

  // Parameters by name in the order of the rig file, e.g. {"fx", 300}, ...
  virtual std::vector<std::pair<std::string, double>> parameters() const = 0;

 protected:
  int width_;
  int height_;
  double max_angle_ = M_PI;  // models narrow this in their constructors
};

using CameraPtr = std::shared_ptr<const CameraModel>;

// Angle between a bearing and the optical axis (+z).
inline double angle_from_axis(const Eigen::Vector3d& p) {
  return std::atan2(p.head<2>().norm(), p.z());
}

}  // namespace valet::camera
