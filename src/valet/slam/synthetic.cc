#include "valet/slam/synthetic.h"

#include <algorithm>
#include <cmath>

namespace valet::slam {

SyntheticWorld make_ring_world(double inner_radius, double outer_radius, int wall_points,
                               int floor_points, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> angle(0, 2 * M_PI), height(0.0, 2.5), u01(0, 1);
  std::uniform_int_distribution<int> byte(0, 255);
  SyntheticWorld w;
  const double c_in = inner_radius, c_out = outer_radius;
  for (int i = 0; i < wall_points; ++i) {
    // Walls get points in proportion to their length.
    const bool outer = u01(rng) < c_out / (c_in + c_out);
    const double r = outer ? c_out : c_in;
    const double a = angle(rng);
    w.points.emplace_back(r * std::cos(a), r * std::sin(a), height(rng));
  }
  for (int i = 0; i < floor_points; ++i) {
    const double r = std::sqrt(c_in * c_in + u01(rng) * (c_out * c_out - c_in * c_in));
    const double a = angle(rng);
    w.points.emplace_back(r * std::cos(a), r * std::sin(a), 0.0);
  }
  w.descriptors.create(static_cast<int>(w.points.size()), 32, CV_8U);
  for (int i = 0; i < w.descriptors.rows; ++i) {
    for (int j = 0; j < 32; ++j) w.descriptors.at<uint8_t>(i, j) = static_cast<uint8_t>(byte(rng));
  }
  return w;
}

geometry::SE3 ring_camera_pose(double radius, double height, double pitch, double s) {
  const double a = s / radius;
  const Eigen::Vector3d c(radius * std::cos(a), radius * std::sin(a), height);
  const Eigen::Vector3d fwd(-std::sin(a), std::cos(a), 0.0);
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d right = fwd.cross(up);
  // Pitch down about the camera's x axis (right).
  const Eigen::Vector3d z = std::cos(pitch) * fwd - std::sin(pitch) * up;
  const Eigen::Vector3d y = z.cross(right).normalized();
  Eigen::Matrix3d R;
  R.col(0) = right;
  R.col(1) = y;
  R.col(2) = z;
  return geometry::SE3(R, c);
}

Features observe_world(const SyntheticWorld& world, const geometry::SE3& T_wc,
                       const ImageGeometry& geom, const ObserveOptions& opt, std::mt19937& rng,
                       std::vector<int>* point_ids) {
  std::normal_distribution<double> noise(0.0, opt.pixel_noise);
  std::bernoulli_distribution flip(opt.bit_flip);
  std::uniform_int_distribution<int> level(0, opt.max_level);
  std::uniform_int_distribution<int> byte(0, 255);
  const geometry::SE3 T_cw = T_wc.inverse();
  Features f;
  f.width = geom.width();
  f.height = geom.height();
  std::vector<cv::Mat> rows;
  if (point_ids) point_ids->clear();
  auto add = [&](const Eigen::Vector2d& px, int lvl, const uint8_t* d, int id) {
    Eigen::Vector3d b;
    if (!geom.pixel_to_bearing(px, &b)) return;
    f.keypoints.emplace_back(cv::Point2f(float(px.x()), float(px.y())), 31.f, -1.f, 1.f, lvl);
    f.bearings.push_back(b);
    cv::Mat row(1, 32, CV_8U);
    for (int j = 0; j < 32; ++j) {
      uint8_t v = d[j];
      for (int k = 0; k < 8; ++k) {
        if (flip(rng)) v ^= static_cast<uint8_t>(1u << k);
      }
      row.at<uint8_t>(0, j) = v;
    }
    rows.push_back(row);
    if (point_ids) point_ids->push_back(id);
  };
  std::vector<std::pair<int, Eigen::Vector2d>> seen;
  for (std::size_t i = 0; i < world.points.size(); ++i) {
    const Eigen::Vector3d pc = T_cw * world.points[i];
    if (pc.norm() > opt.max_range || pc.norm() < 0.3) continue;
    Eigen::Vector2d px;
    if (geom.bearing_to_pixel(pc.normalized(), &px)) seen.emplace_back(static_cast<int>(i), px);
  }
  // Like a detector's budget: a random subset, different in every frame.
  if (static_cast<int>(seen.size()) > opt.max_features) {
    std::shuffle(seen.begin(), seen.end(), rng);
    seen.resize(opt.max_features);
    std::sort(seen.begin(), seen.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  }
  int visible = 0;
  for (auto [i, px] : seen) {
    const int lvl = level(rng);
    const double s = std::pow(1.2, lvl);
    px += Eigen::Vector2d(noise(rng), noise(rng)) * s;
    add(px, lvl, world.descriptors.ptr<uint8_t>(i), i);
    ++visible;
  }
  std::uniform_real_distribution<double> ux(0, geom.width() - 1), uy(0, geom.height() - 1);
  const int clutter = static_cast<int>(opt.clutter * visible);
  uint8_t d[32];
  for (int k = 0; k < clutter; ++k) {
    for (uint8_t& x : d) x = static_cast<uint8_t>(byte(rng));
    add({ux(rng), uy(rng)}, level(rng), d, -1);
  }
  if (rows.empty()) {
    f.descriptors.create(0, 32, CV_8U);
  } else {
    cv::vconcat(rows, f.descriptors);
  }
  f.build_grid();
  return f;
}

}  // namespace valet::slam
