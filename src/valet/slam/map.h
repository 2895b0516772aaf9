#pragma once
// The SLAM map: keyframes (ids in creation order), map points, their observations and the
// covisibility graph with a spanning tree and loop edges. Map frame: the first keyframe's camera
// frame (OpenCV axes); unknown scale until a scale is applied. References between keyframes and
// points are ids, so culling can never leave a dangling pointer.
#include <algorithm>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "valet/geometry/se3.h"
#include "valet/geometry/sim3.h"
#include "valet/slam/features.h"
#include "valet/slam/place_recognition.h"

namespace valet::slam {

using geometry::SE3;
using geometry::Sim3;
inline constexpr int64_t kNone = -1;

struct MapPoint {
  int64_t id = kNone;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // map frame
  cv::Mat descriptor;                                  // 1 x 32, the most central observation's
  std::map<int64_t, int> observations;                 // keyframe id → keypoint index
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();   // mean viewing direction, unit
  int64_t ref_keyframe = kNone;                        // first observer (loop correction)
  int64_t first_keyframe = kNone;                      // creation keyframe (culling)
  int visible = 1, found = 1;                          // tracking statistics for culling
  double found_ratio() const { return double(found) / double(std::max(visible, 1)); }
};

struct KeyFrame {
  int64_t id = kNone;
  int frame_index = 0;  // the recording frame it was made from
  double timestamp = 0;
  SE3 T_cw;  // map → camera
  Features features;
  std::vector<int64_t> points;          // map point per keypoint, kNone where none
  std::map<int64_t, int> covisibility;  // keyframe id → shared points (≥ threshold)
  int64_t parent = kNone;               // spanning tree
  std::set<int64_t> children, loop_edges;
  BowVector bow;
  bool fixed = false;  // never moved by local BA (the first keyframe)
  // The camera's pose in the odometry frame when it was made (ground odometry, map units);
  // in-memory only: a loaded map's keyframes have none.
  std::optional<SE3> odometry;

  Eigen::Vector3d center() const { return T_cw.inverse().translation(); }
};

class Map {
 public:
  KeyFrame* add_keyframe(std::unique_ptr<KeyFrame> kf);  // assigns the next id
  MapPoint* add_point(const Eigen::Vector3d& position, const cv::Mat& descriptor,
                      int64_t ref_keyframe);

  KeyFrame* keyframe(int64_t id);
  const KeyFrame* keyframe(int64_t id) const;
  MapPoint* point(int64_t id);
  const MapPoint* point(int64_t id) const;

  void add_observation(int64_t kf, int idx, int64_t pt);
  void erase_observation(int64_t kf, int idx);
  // Removes a point and every observation of it.
  void erase_point(int64_t id);
  // Removes a keyframe, its observations and graph edges; its children are re-parented.
  void erase_keyframe(int64_t id);
  // Replaces point `old_id` by `new_id` in every keyframe that observes it (fusion).
  void replace_point(int64_t old_id, int64_t new_id);

  // Recomputes the covisibility edges of a keyframe (both directions) and sets its parent to
  // the strongest older neighbour if it has none.
  void update_connections(int64_t kf, int min_shared = 15);
  // Covisible keyframes, most shared points first.
  std::vector<int64_t> covisible(int64_t kf, int max_count = -1) const;
  // Points of a keyframe seen by at least `min_observations` keyframes.
  int tracked_points(int64_t kf, int min_observations) const;
  // Representative descriptor and mean viewing direction from the observations.
  void update_point_descriptor(int64_t pt);
  void update_point_normal(int64_t pt);

  const std::map<int64_t, std::unique_ptr<KeyFrame>>& keyframes() const { return keyframes_; }
  const std::unordered_map<int64_t, std::unique_ptr<MapPoint>>& points() const { return points_; }
  std::size_t num_keyframes() const { return keyframes_.size(); }
  // The first keyframe carries odometry: initialization made the map metric with it.
  bool metric_from_odometry() const {
    return !keyframes_.empty() && keyframes_.begin()->second->odometry.has_value();
  }
  std::size_t num_points() const { return points_.size(); }
  int64_t next_keyframe_id() const { return next_kf_; }
  int64_t next_point_id() const { return next_pt_; }
  // For loading: ids are taken as given and the counters moved past them.
  KeyFrame* insert_keyframe(std::unique_ptr<KeyFrame> kf);
  MapPoint* insert_point(std::unique_ptr<MapPoint> p);
  // Counters never move backwards (ids stay unique across save and load).
  void set_next_ids(int64_t kf, int64_t pt) {
    next_kf_ = std::max(next_kf_, kf);
    next_pt_ = std::max(next_pt_, pt);
  }

  // Applies a similarity to the whole map (e.g. metric scale): points p → S p, poses follow.
  void transform(const Sim3& S);
  void clear();

 private:
  std::map<int64_t, std::unique_ptr<KeyFrame>> keyframes_;
  std::unordered_map<int64_t, std::unique_ptr<MapPoint>> points_;
  int64_t next_kf_ = 0, next_pt_ = 0;
};

}  // namespace valet::slam
