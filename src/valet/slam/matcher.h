#pragma once
// Descriptor matching for tracking, mapping, relocalization and loops. Distances are Hamming
// distances of 256-bit ORB descriptors; searches by projection go through the ImageGeometry
// (bearing → pixel), so they work on cubemap faces and raw fisheye images alike.
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "valet/geometry/se3.h"
#include "valet/geometry/sim3.h"
#include "valet/slam/features.h"
#include "valet/slam/image_geometry.h"
#include "valet/slam/map.h"

namespace valet::slam {

inline constexpr int kMatchLow = 50;    // strict distance (new matches between images)
inline constexpr int kMatchHigh = 100;  // loose distance (a map point's descriptor to a keypoint)

struct Match {
  int a, b;  // indices into the two sets
  int distance;
};

// Initialization: keypoints of `a` and `b` at nearby pixels (within `radius`) with similar
// descriptors, best-to-second ratio < `ratio`, one-to-one. With `centers` (one per keypoint of
// `a`), keypoint i is searched around centers[i] instead of its own position: where it was last
// seen, so a track follows the motion over many frames.
std::vector<Match> match_in_window(const Features& a, const Features& b, double radius,
                                   double ratio = 0.9, int max_distance = kMatchLow,
                                   const std::vector<cv::Point2f>* centers = nullptr);

// Brute-force descriptor matching of rows of `da` against rows of `db`, ratio test and
// cross-check-free one-to-one pruning (keeps the best per b).
std::vector<Match> match_descriptors(const cv::Mat& da, const cv::Mat& db, double ratio,
                                     int max_distance = kMatchHigh);

// Projects points (map frame) with T_cw into `f` and matches each to the best free keypoint
// within radius * level scale. `matched[i]` receives the point id per keypoint where a match
// was made (already-set entries are kept and not reused). Returns the number of new matches.
struct ProjectionOptions {
  double radius = 6.0;
  double ratio = 0.9;
  int max_distance = kMatchHigh;
  double min_view_cos = 0.5;  // angle between the viewing ray and the point's mean normal
};
int match_by_projection(const Map& map, const std::vector<int64_t>& point_ids,
                        const geometry::SE3& T_cw, const ImageGeometry& geom,
                        const ScalePyramid& pyr, const Features& f, std::vector<int64_t>* matched,
                        const ProjectionOptions& opt, std::vector<int64_t>* in_view = nullptr);

// Matches for triangulation between two keyframes: unmatched keypoints whose bearings satisfy
// the epipolar constraint on the sphere within `max_epipolar_angle` (rad).
std::vector<Match> match_for_triangulation(const KeyFrame& k1, const KeyFrame& k2,
                                           double max_epipolar_angle, double ratio = 0.8);

}  // namespace valet::slam
