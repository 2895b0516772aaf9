#include "valet/camera/camera_model.h"

namespace valet::camera {

cv::Mat CameraModel::valid_mask() const {
  cv::Mat mask(height_, width_, CV_8U, cv::Scalar(0));
  Eigen::Vector3d bearing;
  for (int v = 0; v < height_; ++v) {
    auto* row = mask.ptr<uchar>(v);
    for (int u = 0; u < width_; ++u) {
      if (unproject(Eigen::Vector2d(u, v), &bearing)) row[u] = 255;
    }
  }
  return mask;
}

}  // namespace valet::camera
