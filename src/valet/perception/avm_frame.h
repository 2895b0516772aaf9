#pragma once
// How an AVM image maps to the ground: pixels per metre and which vehicle-frame point sits at
// the image centre. Same convention as surround::AvmGeometry (image up = vehicle +x, image
// right = vehicle -y, pixel centres at integer coordinates) but free of the rig, so the
// detectors run on any bird's-eye image such as PS2.0's.
#include <Eigen/Core>

namespace valet::perception {

struct AvmFrame {
  int width = 600;
  int height = 600;
  double px_per_m = 60.0;
  Eigen::Vector2d center{0.0, 0.0};  // vehicle (x, y) at pixel (width/2, height/2), m

  Eigen::Vector2d to_vehicle(const Eigen::Vector2d& px) const {
    return {center.x() + (height / 2.0 - px.y()) / px_per_m,
            center.y() - (px.x() - width / 2.0) / px_per_m};
  }
  Eigen::Vector2d to_pixel(const Eigen::Vector2d& xy) const {
    return {width / 2.0 - (xy.y() - center.y()) * px_per_m,
            height / 2.0 - (xy.x() - center.x()) * px_per_m};
  }
  double px(double metres) const { return metres * px_per_m; }
};

}  // namespace valet::perception
