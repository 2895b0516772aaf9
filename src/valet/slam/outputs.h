#pragma once
// What `valet slam` writes: the keyframe graph as JSON, the map points as PLY and a top view of
// the map and trajectories (formats in docs/slam.md).
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "valet/slam/map.h"
#include "valet/slam/system.h"
#include "valet/slam/trajectory_eval.h"

namespace valet::slam {

// {"keyframes": [{"id", "frame", "t", "position", "quaternion_xyzw", "parent", "covisibility":
// [{"id", "weight"}], "loop_edges": [...]}], "points": N, "metric": bool}
std::string keyframe_graph_json(const Map& map, bool metric);
// ASCII PLY of the map points (x y z, and the number of observing keyframes).
void write_points_ply(const Map& map, const std::filesystem::path& path);
std::string loop_events_json(const std::vector<LoopEvent>& loops, const Map& map);

// Top view: map points (grey), keyframe path (blue), loop edges (red), frame path (green),
// projected on the plane orthogonal to `up` (map frame).
cv::Mat draw_top_view(const Map& map, const std::vector<StampedPose>& frames,
                      const Eigen::Vector3d& up, int size = 900);

}  // namespace valet::slam
