#pragma once
// The SLAM system: tracking (two-view initialization, motion model, local-map projection
// matching, pose optimization, keyframe decision), local mapping (triangulation, point and
// keyframe culling, local bundle adjustment), loop closing (place recognition, Sim(3)
// verification, pose graph, global BA) and relocalization, on bearings from any ImageGeometry.
//
// Threads (docs/slam.md): tracking runs in the caller's thread; local mapping and loop closing
// run in a mapping thread that takes the keyframes tracking inserts from a queue, ORB-SLAM
// style. One mutex guards the map: tracking holds it while it tracks a frame, the mapping
// thread for each of its steps, and the bundle adjustments release it while Ceres solves.
// With `deterministic`, tracking waits at every keyframe until the mapping thread has finished
// with it (local mapping, then loop closing): results are then reproducible for a given input
// and seed (every RANSAC is seeded), which the tests and the evaluation figures rely on.
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/slam/features.h"
#include "valet/slam/image_geometry.h"
#include "valet/slam/map.h"
#include "valet/slam/optimizer.h"
#include "valet/slam/place_recognition.h"
#include "valet/slam/solvers.h"

namespace valet::slam {

struct SlamOptions {
  ExtractorOptions extractor;
  PlaceOptions place;
  TwoViewOptions init;
  int init_min_matches = 100;
  double init_window_px = 60;    // search window for initial matches, pixels
  double motion_radius_px = 12;  // projection search after the motion model
  double local_radius_px = 5;    // projection search of the local map
  int min_tracked = 30;          // inliers for tracking to count as successful
  int min_relocalized = 40;
  // Keyframe when the tracked points fall below this fraction of the reference keyframe's, or
  // after max_keyframe_gap frames.
  double keyframe_ratio = 0.8;
  int min_keyframe_gap = 2;
  int max_keyframe_gap = 20;
  int max_local_keyframes = 40;
  double keyframe_cull_distance = 0.15;  // of the median scene depth, see cull_keyframes()
  // With odometry, keyframes are at most this far apart (metres): one is made when the car has
  // moved this far from the last, and kept when culling it would leave its neighbours by id
  // farther apart. The car follows keyframes, and each is tied to the one before.
  double keyframe_max_spacing = 1.0;
  int triangulation_neighbours = 10;
  double min_parallax_deg = 0.8;
  int local_ba_iterations = 5;
  bool loop_closing = true;
  int loop_min_gap = 25;  // loop candidates must be this many keyframe ids older
  int loop_min_inliers = 40;
  bool global_ba_after_loop = true;
  bool localize_only = false;  // track against a loaded map, never change it
  // Tracking waits for the mapping thread at every keyframe (reproducible results). Without
  // it, tracking only waits when keyframes pile up (max_queued_keyframes).
  bool deterministic = true;
  // The floor's upward normal in the camera frame (from the rig). When set, once
  // floor_prior_keyframes keyframes exist the map's floor height (median camera height above
  // the points seen near straight down, map units) is fixed, and every bundle adjustment holds
  // the camera at that height above the floor points it sees (BaOptions::floor_height).
  std::optional<Eigen::Vector3d> up_in_camera;
  int floor_prior_keyframes = 10;
  // Ground odometry (docs/slam.md): the rig's camera extrinsics, needed to turn the vehicle
  // odometry passed to track() into camera motion. With odometry the map is made metric at
  // initialization (the two-view baseline is set to the odometry's), every frame's pose is
  // predicted from the last one moved by the odometry and held to that prediction with
  // odometry_sigma_t + odometry_sigma_frac * step and odometry_sigma_r, and the bundle
  // adjustments link consecutive keyframes by it (BaOptions::odometry_sigma_frac).
  std::optional<geometry::SE3> T_vehicle_camera;
  double odometry_sigma_t = 0.005;       // m per frame
  double odometry_sigma_frac = 0.05;     // of the frame's step
  double odometry_sigma_r = 0.01;        // rad per frame (rotation is what bearings measure best)
  double odometry_ba_sigma_frac = 0.02;  // keyframe links, of the distance between them
  double odometry_min_baseline = 0.05;   // m: a shorter two-view baseline cannot fix the scale
  int odometry_keyframe_gap = 5;         // frames between keyframes while on odometry alone
  int max_queued_keyframes = 2;
  uint32_t seed = 1;
};

enum class TrackState { kNotInitialized, kTracking, kLost };
const char* track_state_name(TrackState s);

struct FrameResult {
  int index = 0;
  double timestamp = 0;
  TrackState state = TrackState::kNotInitialized;
  geometry::SE3 T_cw;  // valid when state == kTracking
  int tracked = 0;     // inlier map points
  bool relocalized = false;
  // Seen too little to track: the pose is the last one moved by the odometry (dead reckoning).
  bool odometry_only = false;
  int64_t new_keyframe = kNone;
  int64_t reference_keyframe = kNone;  // the frame's pose is kept relative to it
  bool loop_closed = false;
};

struct LoopEvent {
  int frame_index = 0;
  int64_t keyframe = kNone, loop_keyframe = kNone;
  int inliers = 0;
  double scale = 1.0;  // of the Sim(3) correction (scale drift)
  // false: the revisit was already tracked against the old keyframe's points (drift small
  // enough for plain data association), so nothing was corrected.
  bool corrected = true;
};

class Slam {
 public:
  Slam(std::shared_ptr<const ImageGeometry> geometry, const SlamOptions& opt = {});
  ~Slam();  // stops the mapping thread (queued keyframes are still processed)
  Slam(const Slam&) = delete;
  Slam& operator=(const Slam&) = delete;

  // Grey 8-bit image of the geometry's size. `odometry`: the vehicle's pose in the odometry
  // frame (metres, e.g. surround::GroundOdometry), used with SlamOptions::T_vehicle_camera.
  FrameResult track_image(const cv::Mat& image, double timestamp, int index,
                          const std::optional<geometry::SE3>& odometry = std::nullopt);
  // Features made elsewhere (tests, other front ends); bearings and descriptors filled.
  FrameResult track(Features features, double timestamp, int index,
                    const std::optional<geometry::SE3>& odometry = std::nullopt);

  // Blocks until the mapping thread has processed every queued keyframe. map() and loops() are
  // safe to read after it while no frame is being tracked.
  void wait_for_mapping();
  Map& map() { return map_; }
  const Map& map() const { return map_; }
  const std::vector<LoopEvent>& loops() const { return loops_; }
  const ImageGeometry& geometry() const { return *geometry_; }
  const OrbExtractor& extractor() const { return extractor_; }
  const SlamOptions& options() const { return opt_; }
  TrackState state() const { return state_; }

  // The following wait for the mapping thread first.
  // Replaces the map (loaded from a file): rebuilds the place database; tracking starts by
  // relocalizing.
  void set_map(Map map);
  // Scales the map and everything derived from it (metric scale once known).
  void apply_scale(double s);
  // Pose T_cw of a keyframe, also of one culled since: through its parent at the time (so a
  // frame kept relative to its reference keyframe follows later corrections). nullopt if unknown.
  std::optional<geometry::SE3> keyframe_pose(int64_t id) const;
  // A final global bundle adjustment (e.g. at the end of a recording).
  void global_ba(int iterations = 20);

 private:
  struct Frame {
    int index = 0;
    double timestamp = 0;
    Features features;
    std::vector<int64_t> points;
    std::vector<bool> outlier;
    geometry::SE3 T_cw;
    std::optional<geometry::SE3> odometry;  // camera pose in the odometry frame, map units
  };

  void try_initialize(Frame& f);
  bool track_motion_model(Frame& f);
  bool track_reference_keyframe(Frame& f);
  bool relocalize(Frame& f);
  int track_local_map(Frame& f);
  int optimize_frame(Frame& f);  // with frame_prior_ when set
  // The last frame's pose moved by the odometry between it and f (when both have one).
  std::optional<PosePrior> odometry_prior(const Frame& f) const;
  bool need_keyframe(const Frame& f) const;
  int64_t insert_keyframe(const Frame& f);
  FrameResult track_locked(Frame& f, std::unique_lock<std::mutex>& lock);
  std::optional<geometry::SE3> pose_of(int64_t id) const;  // keyframe_pose(), map locked
  // Mapping thread: local mapping of a queued keyframe, then loop closing.
  void process_keyframe(int64_t kf, int frame_index);
  void mapping_loop();
  void wait_idle(std::unique_lock<std::mutex>& map_lock);
  int cull_points(int64_t kf);    // returns the number erased
  int create_points(int64_t kf);  // returns the number made
  void fuse_neighbours(int64_t kf);
  void cull_keyframes(int64_t kf);
  // Culling keyframe id would leave its neighbours by id over keyframe_max_spacing apart.
  bool leaves_gap(int64_t id) const;
  bool detect_and_close_loop(int64_t kf, int frame_index, std::unique_lock<std::mutex>& lock);
  // Pose of keyframe kf in the frame of the loop candidate's side (world → kf, scaled when the map
  // is not metric), from the candidate's points matched to kf's features; nullopt when too few.
  std::optional<geometry::Sim3> loop_guess(const KeyFrame& kf, const KeyFrame& cand,
                                           const std::vector<int64_t>& matched);
  // Refines T_cw on the loop's projected matches; drops the outliers; returns the inliers.
  int refine_loop_pose(const KeyFrame& kf, std::vector<int64_t>* loop_match,
                       geometry::SE3* T_cw) const;
  std::vector<int64_t> local_points(const Frame& f, std::vector<int64_t>* local_kfs) const;
  double sigma(int octave) const;
  BaOptions ba_options(int iterations) const;
  int match_keyframe(const KeyFrame& kf, const Features& f, std::vector<int64_t>* matched) const;

  std::shared_ptr<const ImageGeometry> geometry_;
  SlamOptions opt_;
  OrbExtractor extractor_;
  PlaceRecognizer places_;
  Map map_;
  TrackState state_ = TrackState::kNotInitialized;
  std::optional<Frame> init_ref_;
  std::vector<cv::Point2f> init_seen_px_;  // where each reference keypoint was last matched
  std::optional<Frame> last_;
  std::optional<geometry::SE3> velocity_;  // T_cur_last of the last two frames
  int64_t ref_kf_ = kNone;
  int last_kf_frame_ = 0;
  int last_reloc_frame_ = -1000;
  std::vector<int64_t> recent_points_;
  // Culled keyframe → (its parent then, T_culled_parent).
  std::map<int64_t, std::pair<int64_t, geometry::SE3>> culled_;
  std::vector<LoopEvent> loops_;
  int64_t last_loop_kf_ = kNone;
  uint32_t rng_state_;
  double floor_height_ = 0;               // map units, 0 until estimated
  double odometry_scale_ = 1;             // map units per odometry metre
  std::optional<PosePrior> frame_prior_;  // the frame being tracked, from odometry_prior()
  void estimate_floor_height();

  // Threads. map_mutex_ guards everything above; queue_mutex_ the queue and the busy flag.
  mutable std::mutex map_mutex_;
  std::mutex queue_mutex_;
  std::condition_variable queue_cv_, idle_cv_;
  struct QueuedKeyFrame {
    int64_t id;
    int frame_index;
  };
  std::deque<QueuedKeyFrame> queue_;
  bool busy_ = false, stop_ = false;
  // Bumped by every loop correction; the tracker then re-anchors its last frame on its
  // reference keyframe (last_ref_, T_last_ref_) before predicting the next pose.
  int map_generation_ = 0, seen_generation_ = 0;
  int64_t last_ref_ = kNone;
  geometry::SE3 T_last_ref_;
  std::thread worker_;
};

}  // namespace valet::slam
