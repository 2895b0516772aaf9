#include "valet/slam/image_geometry.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "valet/geometry/box.h"

namespace valet::slam {
namespace {

Eigen::Matrix3d columns(const Eigen::Vector3d& x, const Eigen::Vector3d& y,
                        const Eigen::Vector3d& z) {
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = z;
  return R;
}

}  // namespace

CubemapGeometry::CubemapGeometry(int face_size, const camera::CameraModel* source)
    : face_(face_size), f_(face_size / 2.0), c_((face_size - 1) / 2.0) {
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(),
                        Z = Eigen::Vector3d::UnitZ();
  R_[kFront] = Eigen::Matrix3d::Identity();
  R_[kLeft] = columns(Z, Y, -X);  // moving right on the face turns towards the front
  R_[kRight] = columns(-Z, Y, X);
  R_[kUp] = columns(X, Z, -Y);  // moving down on the face turns towards the front
  R_[kDown] = columns(X, -Z, Y);
  rects_ = {cv::Rect(face_, face_, face_, face_), cv::Rect(0, face_, face_, face_),
            cv::Rect(2 * face_, face_, face_, face_), cv::Rect(face_, 0, face_, face_),
            cv::Rect(face_, 2 * face_, face_, face_)};
  mask_ = cv::Mat::zeros(height(), width(), CV_8UC1);
  for (int f = 0; f < 5; ++f) {
    const cv::Rect& r = rects_[f];
    for (int y = r.y; y < r.y + r.height; ++y) {
      auto* row = mask_.ptr<uint8_t>(y);
      for (int x = r.x; x < r.x + r.width; ++x) {
        bool ok = true;
        if (source != nullptr) {
          Eigen::Vector3d b;
          Eigen::Vector2d src;
          ok = pixel_to_bearing({double(x), double(y)}, &b) && source->project(b, &src);
        }
        row[x] = ok ? 255 : 0;
      }
    }
  }
}

void CubemapGeometry::mask_out(const std::function<bool(const Eigen::Vector3d&)>& hidden) {
  for (int y = 0; y < mask_.rows; ++y) {
    auto* row = mask_.ptr<uint8_t>(y);
    for (int x = 0; x < mask_.cols; ++x) {
      Eigen::Vector3d b;
      if (row[x] != 0 && pixel_to_bearing({double(x), double(y)}, &b) && hidden(b)) row[x] = 0;
    }
  }
}

bool sees_own_body(const camera::RigCamera& cam, const camera::VehicleGeometry& g,
                   const Eigen::Vector3d& bearing) {
  const Eigen::Vector3d o = cam.T_vehicle_camera.translation();
  const Eigen::Vector3d d = cam.T_vehicle_camera.rotation() * bearing;
  const double m = 0.02 * g.width;  // the camera sits just outside the body
  Eigen::Vector3d lo(-g.rear_overhang, -g.width / 2, 0.0);
  Eigen::Vector3d hi(g.wheelbase + g.front_overhang, g.width / 2, 0.95 * o.z());
  // Pull the face nearest to the camera in behind it.
  const double dist[4] = {std::abs(o.x() - lo.x()), std::abs(hi.x() - o.x()),
                          std::abs(o.y() - lo.y()), std::abs(hi.y() - o.y())};
  const int k = static_cast<int>(std::min_element(dist, dist + 4) - dist);
  if (k == 0) lo.x() = std::max(lo.x(), o.x() + m);
  if (k == 1) hi.x() = std::min(hi.x(), o.x() - m);
  if (k == 2) lo.y() = std::max(lo.y(), o.y() + m);
  if (k == 3) hi.y() = std::min(hi.y(), o.y() - m);
  // The ray o + s d, s > 0, against the box.
  double s0 = 0, s1 = 1e9;
  return geometry::clip_to_box(o, d, lo, hi, &s0, &s1) && s1 > 0;
}

std::shared_ptr<CubemapGeometry> rig_cubemap_geometry(const camera::Rig& rig,
                                                      const std::string& camera, int face_size) {
  const camera::RigCamera& cam = rig.camera(camera);
  auto g = std::make_shared<CubemapGeometry>(face_size, cam.model.get());
  g->mask_out([&](const Eigen::Vector3d& b) { return sees_own_body(cam, rig.vehicle, b); });
  return g;
}

int CubemapGeometry::face_at(const Eigen::Vector2d& px) const {
  const int x = static_cast<int>(std::floor(px.x() + 0.5));
  const int y = static_cast<int>(std::floor(px.y() + 0.5));
  for (int f = 0; f < 5; ++f) {
    if (rects_[f].contains(cv::Point(x, y))) return f;
  }
  return -1;
}

bool CubemapGeometry::pixel_to_bearing(const Eigen::Vector2d& px, Eigen::Vector3d* bearing) const {
  const int f = face_at(px);
  if (f < 0) return false;
  const Eigen::Vector3d d((px.x() - rects_[f].x - c_) / f_, (px.y() - rects_[f].y - c_) / f_, 1.0);
  *bearing = (R_[f] * d).normalized();
  return true;
}

bool CubemapGeometry::bearing_to_pixel(const Eigen::Vector3d& b, Eigen::Vector2d* px) const {
  // The face is the one whose axis has the largest component of the bearing.
  const double ax = std::abs(b.x()), ay = std::abs(b.y());
  int f;
  if (b.z() >= ax && b.z() >= ay) {
    f = kFront;
  } else if (ax >= ay && ax >= -b.z()) {
    f = b.x() < 0 ? kLeft : kRight;
  } else if (ay >= -b.z()) {
    f = b.y() < 0 ? kUp : kDown;
  } else {
    return false;  // the missing back face
  }
  const Eigen::Vector3d d = R_[f].transpose() * b;
  if (d.z() <= 0) return false;
  const double u = f_ * d.x() / d.z() + c_, v = f_ * d.y() / d.z() + c_;
  if (u < -0.5 || v < -0.5 || u > face_ - 0.5 || v > face_ - 0.5) return false;
  *px = {u + rects_[f].x, v + rects_[f].y};
  const int xi = std::clamp(static_cast<int>(std::lround(px->x())), 0, width() - 1);
  const int yi = std::clamp(static_cast<int>(std::lround(px->y())), 0, height() - 1);
  return mask_.at<uint8_t>(yi, xi) != 0;
}

CameraGeometry::CameraGeometry(camera::CameraPtr camera)
    : cam_(std::move(camera)), rects_{cv::Rect(0, 0, cam_->width(), cam_->height())} {
  mask_ = cam_->valid_mask();
  // Angle of one pixel at the principal region: unproject two neighbouring pixels at the centre.
  Eigen::Vector3d a, b;
  const Eigen::Vector2d c(cam_->width() / 2.0, cam_->height() / 2.0);
  pixel_angle_ = 1.0 / 300.0;
  if (cam_->unproject(c, &a) && cam_->unproject(c + Eigen::Vector2d(1, 0), &b)) {
    pixel_angle_ = std::acos(std::clamp(a.dot(b), -1.0, 1.0));
  }
}

bool CameraGeometry::pixel_to_bearing(const Eigen::Vector2d& px, Eigen::Vector3d* bearing) const {
  return cam_->unproject(px, bearing);
}

bool CameraGeometry::bearing_to_pixel(const Eigen::Vector3d& b, Eigen::Vector2d* px) const {
  if (!cam_->project(b, px)) return false;
  const int xi = std::clamp(static_cast<int>(std::lround(px->x())), 0, width() - 1);
  const int yi = std::clamp(static_cast<int>(std::lround(px->y())), 0, height() - 1);
  return mask_.at<uint8_t>(yi, xi) != 0;
}

CubemapRenderer::CubemapRenderer(const camera::CameraModel& source, int face_size)
    : geometry_(face_size, &source), src_w_(source.width()), src_h_(source.height()) {
  cv::Mat mx(geometry_.height(), geometry_.width(), CV_32FC1, cv::Scalar(-1));
  cv::Mat my(geometry_.height(), geometry_.width(), CV_32FC1, cv::Scalar(-1));
  for (int y = 0; y < mx.rows; ++y) {
    for (int x = 0; x < mx.cols; ++x) {
      Eigen::Vector3d b;
      Eigen::Vector2d src;
      if (geometry_.mask().at<uint8_t>(y, x) &&
          geometry_.pixel_to_bearing({double(x), double(y)}, &b) && source.project(b, &src)) {
        mx.at<float>(y, x) = static_cast<float>(src.x());
        my.at<float>(y, x) = static_cast<float>(src.y());
      }
    }
  }
  cv::convertMaps(mx, my, map1_, map2_, CV_16SC2);
}

cv::Mat CubemapRenderer::render(const cv::Mat& image) const {
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  cv::Mat out;
  cv::remap(grey, out, map1_, map2_, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
  return out;
}

}  // namespace valet::slam
