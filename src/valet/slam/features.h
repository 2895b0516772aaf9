#pragma once
// Features of one image: ORB keypoints spread evenly over the regions of an ImageGeometry, each
// kept with its unit bearing in the camera frame, and a pixel grid for projection searches.
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "valet/slam/image_geometry.h"

namespace valet::slam {

struct ExtractorOptions {
  int num_features = 1500;     // over the whole image, shared by regions in proportion to area
  float scale_factor = 1.2f;   // pyramid
  int num_levels = 8;
  int fast_threshold = 12;
  int cell_size = 40;          // distribution grid cell, level-0 pixels
  double oversample = 3.0;     // candidates detected per kept feature
  int edge_margin = 16;        // keypoints this close to masked pixels are dropped, pixels
};

// The pyramid scale of every level and its square, shared by extraction and matching.
struct ScalePyramid {
  std::vector<double> scale, scale2;
  ScalePyramid() = default;
  ScalePyramid(float factor, int levels);
};

// Features of one frame. Descriptors are rows of 32 bytes (256-bit ORB).
struct Features {
  std::vector<cv::KeyPoint> keypoints;  // image pixels; octave = pyramid level
  std::vector<Eigen::Vector3d> bearings;
  cv::Mat descriptors;  // N x 32, CV_8U
  int width = 0, height = 0;

  std::size_t size() const { return keypoints.size(); }
  const uint8_t* descriptor(std::size_t i) const { return descriptors.ptr<uint8_t>(int(i)); }

  // Grid over the image for radius searches; call after filling keypoints.
  void build_grid(int cell = 16);
  bool grid_empty() const { return grid_.empty(); }
  // Indices of keypoints within `radius` pixels of px whose level is in [min_level, max_level]
  // (max_level < 0: any).
  std::vector<int> in_radius(const Eigen::Vector2d& px, double radius, int min_level = 0,
                             int max_level = -1) const;

 private:
  int cell_ = 16, grid_w_ = 0, grid_h_ = 0;
  std::vector<std::vector<int>> grid_;
};

class OrbExtractor {
 public:
  OrbExtractor(std::shared_ptr<const ImageGeometry> geometry, const ExtractorOptions& opt = {});
  // `image`: grey 8-bit, the geometry's size.
  Features extract(const cv::Mat& image) const;
  const ScalePyramid& pyramid() const { return pyramid_; }
  const ImageGeometry& geometry() const { return *geometry_; }

 private:
  std::shared_ptr<const ImageGeometry> geometry_;
  ExtractorOptions opt_;
  ScalePyramid pyramid_;
  cv::Ptr<cv::ORB> orb_;
  cv::Mat mask_;                // the geometry's mask, eroded by the edge margin
  std::vector<int> budget_;     // features per region
};

// Hamming distance of two 256-bit descriptors.
int hamming(const uint8_t* a, const uint8_t* b);

}  // namespace valet::slam
