#pragma once
// The recording folder shared by simulated and real recordings (docs/recording-format.md):
//   rig.yaml, frames.csv, images/<camera>/<frame>.png, and for simulations groundtruth/
//   (trajectory.tum, camera_poses.csv, world.json).
#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/camera/rig.h"
#include "valet/geometry/se3.h"

namespace valet::io {

// Ground truth of the lot, written as world.json. Corners and positions in the world frame, m.
struct GtBay {
  int id = 0;
  std::string type;  // perpendicular | parallel | angled
  bool occupied = false;
  bool base_line = true;
  // The two entrance corners, then the two back corners going round the bay. Each is where the
  // centre lines of the painted lines meet (at the open entrance: the centre of a line's end).
  std::array<Eigen::Vector2d, 4> corners;
};

struct GtArrow {
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // centre of the arrow
  double heading = 0.0;                                // rad, the direction of travel it marks
  std::string direction;                               // left | right | straight
  double length = 0.0;
};

struct GtLine {
  Eigen::Vector2d start = Eigen::Vector2d::Zero(), end = Eigen::Vector2d::Zero();
  double width = 0.0;
};

struct GtWorld {
  std::string scenario;
  std::vector<GtBay> bays;
  std::vector<GtArrow> arrows;
  std::optional<GtLine> scale_line;
  std::vector<GtLine> stop_lines;
  std::vector<Eigen::Vector2d> route;                     // closed loop of waypoints
  std::optional<Eigen::Vector3d> start, dropoff, summon;  // x, y, heading (rad)
};

std::string world_to_json(const GtWorld& w);
GtWorld world_from_json(const std::string& text, const std::string& source);

struct StampedPose {
  double t = 0.0;
  geometry::SE3 pose;
};

// TUM trajectory: "t x y z qx qy qz qw" per line, '#' comments.
void save_tum(const std::vector<StampedPose>& poses, const std::filesystem::path& path);
std::vector<StampedPose> load_tum(const std::filesystem::path& path);

struct FrameEntry {
  int index = 0;
  double timestamp = 0.0;
  std::vector<std::string> images;  // relative to the recording folder, in camera order
};

// Writes a recording folder frame by frame.
class RecordingWriter {
 public:
  // Creates `dir` (it must be empty or absent) and writes rig.yaml.
  RecordingWriter(const std::filesystem::path& dir, const camera::Rig& rig);
  ~RecordingWriter();
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;

  // images in the order of camera_names(); T_world_vehicle is optional ground truth.
  void add_frame(double timestamp, const std::vector<cv::Mat>& images,
                 const std::optional<geometry::SE3>& T_world_vehicle = std::nullopt);
  void set_world(const GtWorld& world);
  // Flushes frames.csv and the ground truth; the destructor calls it too.
  void close();

  const std::vector<std::string>& camera_names() const { return names_; }
  int frame_count() const { return static_cast<int>(frames_.size()); }

 private:
  std::filesystem::path dir_;
  camera::Rig rig_;
  std::vector<std::string> names_;
  std::vector<FrameEntry> frames_;
  std::vector<StampedPose> trajectory_;
  std::optional<GtWorld> world_;
  bool closed_ = false;
};

struct FrameSet {
  int index = 0;
  double timestamp = 0.0;
  std::map<std::string, cv::Mat> images;  // by camera name, BGR 8-bit
};

// Reads a recording folder. Throws InputError("<file>: <field>: <problem>") on bad content.
class RecordingReader {
 public:
  explicit RecordingReader(const std::filesystem::path& dir);

  const camera::Rig& rig() const { return rig_; }
  const std::vector<std::string>& camera_names() const { return names_; }
  int frame_count() const { return static_cast<int>(frames_.size()); }
  const FrameEntry& entry(int i) const { return frames_.at(i); }
  // Loads the images of frame i (0-based position in frames.csv).
  FrameSet frame(int i) const;

  bool has_ground_truth() const { return !trajectory_.empty(); }
  const std::vector<StampedPose>& trajectory() const { return trajectory_; }
  // T_world_camera of every camera in frame i (vehicle pose times the rig's extrinsics).
  std::map<std::string, geometry::SE3> camera_poses(int i) const;
  const std::optional<GtWorld>& world() const { return world_; }
  const std::filesystem::path& dir() const { return dir_; }

 private:
  std::filesystem::path dir_;
  camera::Rig rig_;
  std::vector<std::string> names_;
  std::vector<FrameEntry> frames_;
  std::vector<StampedPose> trajectory_;
  std::optional<GtWorld> world_;
};

}  // namespace valet::io
