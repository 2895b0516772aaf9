#pragma once
// The floor baked once per world: albedo (procedural material, stains, patches, surroundings) and
// the static irradiance (sun shadows of the boxes, ambient occlusion, pools of lamp light),
// stored as mip-mapped RGBA8 (sRGB albedo, irradiance in alpha) and filtered by footprint.
#include <Eigen/Core>
#include <array>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/sim/world.h"

namespace valet::sim {

class FloorTexture {
 public:
  explicit FloorTexture(const World& world);

  // Linear albedo and irradiance at ground point (x, y), box-filtered over `footprint` metres.
  void sample(float x, float y, float footprint, Eigen::Vector3f* albedo, float* irradiance) const;
  // Irradiance only (shades the paint on top of the floor).
  double texel() const { return texel_; }
  const cv::Mat& level(int i) const { return levels_[i]; }
  int levels() const { return static_cast<int>(levels_.size()); }
  // World coordinates of texel (0, 0)'s corner.
  Eigen::Vector2d origin() const { return {x0_, y0_}; }

 private:
  void bake_albedo(const World& world);
  void bake_light(const World& world);
  std::vector<cv::Mat> levels_;  // CV_8UC4, level 0 full resolution
  double x0_ = 0, y0_ = 0, texel_ = 0.02;
  float inv_texel_ = 50;
  std::array<float, 256> lin_{};  // sRGB byte to linear
  Eigen::Vector3f outside_albedo_;
  float outside_irr_ = 1;
  cv::Mat albedo_;  // CV_8UC3 during baking
  cv::Mat irr_;     // CV_32F during baking
};

}  // namespace valet::sim
