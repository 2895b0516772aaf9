#pragma once
// The valet-parking job as one state machine (the paper's Fig. 4):
//
//   Explore ──loop closed──► Follow ──bay confirmed──► Park ──in the bay──► Parked
//      │                       ▲  │                     │                    │ driver calls
//      │                       └──┼── planning failed ──┘                    ▼
//      │                          │                                       Summon ──► Done
//      └──────────────────────────┴──── any state ──► Failed(reason)
//
// Explore drives with the ArrowDriver (straight by default, 90-degree turns on floor arrows
// confirmed by the 10-frame rule) while SLAM maps the lot. When SLAM closes the loop, the map's
// metric scale is fixed from the floor and Follow drives the keyframes in id order with the
// RouteFollower while the AVM's slot detector looks for an empty bay; a bay seen empty at the
// same place in several looks is parked into with the planner and the path tracker. After the
// wait, Summon drives out of the bay and follows the keyframes back to the pick-up point (where
// the mission started).
//
// The mission sees the world only through its inputs: camera frames, the vehicle's own state
// (speed, steering; odometry between camera frames and before SLAM initializes) and time. The
// pose it controls with comes from the Localizer (SLAM); a ground-truth pose the vehicle may
// report is never read. Everything is expressed in the mission frame: the vehicle's pose at the
// start (x forward, y left, metres), so the pick-up point is the origin.
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "valet/camera/rig.h"
#include "valet/geometry/se2.h"
#include "valet/motion/arrow_driver.h"
#include "valet/motion/collision.h"
#include "valet/motion/path.h"
#include "valet/vehicle/command.h"

namespace valet::mission {

using geometry::SE2;

enum class State { kExplore, kFollow, kPark, kParked, kSummon, kDone, kFailed };
const char* state_name(State s);

struct Transition {
  double time = 0;  // s
  State from = State::kExplore, to = State::kExplore;
  std::string reason;
};

// A keyframe projected onto the ground: the rear axle's pose when it was taken.
struct MapKeyframe {
  long id = 0;
  double time = 0;
  SE2 pose;  // in the localizer's ground frame, metres once the scale is fixed
};

// The pose source: SLAM on the front camera (slam_localizer.h), or a stand-in in tests.
class Localizer {
 public:
  virtual ~Localizer() = default;
  // One set of camera images captured at `time`, by rig camera name (the front camera is
  // always there; the SLAM also reads the others for its ground odometry).
  virtual void process(const std::map<std::string, cv::Mat>& cameras, double time, int index) = 0;
  // The rear axle's ground pose at the last processed frame in the localizer's ground frame;
  // nullopt when that frame was not localized (not initialized yet, lost, a loop correction).
  virtual std::optional<SE2> pose() const = 0;
  // When the ground frame was defined (the vehicle stood at its origin then): the mission ties
  // it to its own frame through odometry at that time.
  virtual std::optional<double> origin_time() const = 0;
  virtual bool loop_closed() const = 0;
  virtual int loop_frame() const = 0;  // frame index of the first loop closure, -1: none
  // Fixes the metric scale (the floor under the camera); false with a reason when it cannot.
  virtual bool fix_scale(std::string* why) = 0;
  virtual bool metric() const = 0;
  virtual double scale() const = 0;  // metres per map unit (1 before it is known)
  // The keyframes in id order, ground-projected.
  virtual std::vector<MapKeyframe> keyframes() const = 0;
  virtual std::string status() const = 0;  // one short line for the log
};

// A floor arrow the perception confirmed (10-frame rule), where it lies in the vehicle frame.
struct ArrowSighting {
  motion::ArrowCommand command = motion::ArrowCommand::kNone;  // kNone: straight
  Eigen::Vector2d position = Eigen::Vector2d::Zero();          // m, vehicle frame
};

class ArrowSource {
 public:
  virtual ~ArrowSource() = default;
  // The front image of this frame; `turning` suspends reading (the paper). The command confirmed
  // at this frame, if any.
  virtual std::optional<ArrowSighting> read(const cv::Mat& front, bool turning) = 0;
};

// One bay the slot detector reports in one AVM look, in the vehicle frame.
struct SlotSighting {
  std::array<Eigen::Vector2d, 4> corners;  // entrance ×2, then the back corners going round
  motion::BayType type = motion::BayType::kPerpendicular;
  bool occupied = false;
};

class BaySource {
 public:
  virtual ~BaySource() = default;
  // The four cameras by name (the AVM is made from them).
  virtual std::vector<SlotSighting> look(const std::map<std::string, cv::Mat>& cameras) = 0;
  // A look from inside `bay` (vehicle frame), once the car stands in it: the bay's depth across
  // its entrance line (m) where the cameras see its back, which from the aisle they may not,
  // and the direction its row's lines run in beside the car (vehicle frame, into the bay), which
  // the aisle saw obliquely; each nullopt when not seen (it stays as it was).
  struct InsideLook {
    std::optional<double> depth;
    std::optional<Eigen::Vector2d> axis;
  };
  virtual InsideLook look_inside(const std::map<std::string, cv::Mat>& cameras,
                                 const SlotSighting& bay) {
    (void)cameras;
    (void)bay;
    return {};
  }
};

struct MissionConfig {
  std::string front_camera = "front";
  double explore_speed = 0.5;  // m/s; the turns at ArrowDriverConfig::turn_speed
  // The rear axle this far past a confirmed arrow's centre starts the turn (the lot's marking
  // convention: how far before the cross aisle its arrows are painted, less the turn radius).
  double turn_offset = 0.6;
  double max_explore_distance = 0;  // m without a loop closure before failing; 0: 3 laps of 40 L
  double follow_speed = 0.4;        // m/s
  int look_every = 2;               // AVM look on every n-th camera frame while following
  int confirm_looks = 3;            // looks that must agree on an empty bay
  double look_spacing = 0.2;        // m the car moves between two looks that count for a bay
  double max_bay_distance = 0;      // m, bay centre to the car; 0: 3.5 vehicle lengths
  int max_park_attempts = 3;        // bays tried before failing
  double park_time_limit = 90;      // s per attempt
  double parked_wait = 3;           // s in Parked before the driver calls
  double summon_time_limit = 300;   // s
  double stop_speed = 0.01;         // m/s: standing
  bool reverse_in = true;           // the paper reverses into the bay
  // The look from inside the bay at its back is made first this many vehicle lengths before the
  // end of the last stretch in (a back the goal's footprint would cover is still in view), then
  // again at the goal (nearer, it overrides); 0: at the goal only.
  double look_short = 0.25;
  // After the keyframes, dock onto the pick-up pose with a planned path when off by more than
  // these (beyond the paper, whose figures are the keyframes' alone).
  bool dock = true;
  double dock_distance = 0.02;             // m
  double dock_heading = 1.0 * M_PI / 180;  // rad
  // The driver drives the exploration lap (a teach lap, set_driver_command) instead of the
  // arrows: for lots whose arrows do not mark every turn. The mission still maps it with SLAM
  // and takes over at the loop closure.
  bool explore_by_driver = false;
};

// A bay the mission chose, and how it ended.
struct ChosenBay {
  motion::Bay bay;  // mission frame
  int looks = 0;
  double time = 0;  // confirmed at
  // The second look from inside the bay saw its back; `bay` has that depth (it had the aisle
  // view's, `aisle_depth`, before).
  bool back_seen = false;
  double aisle_depth = 0;
};

class Mission {
 public:
  // The mission owns the sources; `vehicle` outlives it.
  Mission(const camera::Rig& rig, vehicle::VehicleInterface* vehicle,
          std::unique_ptr<Localizer> localizer, std::unique_ptr<ArrowSource> arrows,
          std::unique_ptr<BaySource> bays, MissionConfig config = {});
  ~Mission();

  // Whether the next camera frame should carry all four cameras (an AVM look while following,
  // or the second look from inside the bay); otherwise the front camera alone is needed.
  bool wants_all_cameras() const;
  // One control tick at time `t`. `cameras` (by name) when a camera frame was captured at this
  // tick, else nullptr; `frame_index` numbers the frames.
  void tick(double t, const std::map<std::string, cv::Mat>* cameras, int frame_index);
  // With MissionConfig::explore_by_driver: the driver's command for the next tick in Explore.
  void set_driver_command(const vehicle::VehicleCommand& c) { driver_cmd_ = c; }

  State state() const { return state_; }
  bool finished() const { return state_ == State::kDone || state_ == State::kFailed; }
  const std::vector<Transition>& transitions() const { return log_; }
  std::string failure() const { return failure_; }

  // What the mission believes (mission frame), for the report and drawing.
  SE2 pose() const { return pose_; }
  const std::vector<ChosenBay>& bays_tried() const { return tried_; }
  const std::vector<MapKeyframe>& route() const { return route_kfs_; }  // frozen at the loop
  // Index into route() where the lap the car follows after the loop begins (-1 before).
  int lap_start() const { return lap_start_; }
  const Localizer& localizer() const { return *loc_; }
  double explore_distance() const { return explore_distance_; }
  int arrow_turns() const;
  // The mission frame in the localizer's ground frame (set once SLAM's origin is tied).
  std::optional<SE2> ground_from_mission() const;
  // Estimated pose at the end of the park and summon stages.
  std::optional<SE2> parked_pose() const { return parked_pose_; }
  // When the keyframe following of Summon ended (before any docking).
  std::optional<double> keyframes_done_time() const { return keyframes_done_; }

 private:
  struct Impl;
  void transition(State to, const std::string& reason);
  void fail(const std::string& reason) { transition(State::kFailed, reason); }
  void send(const motion::DriveCommand& c);

  camera::VehicleGeometry g_;
  vehicle::VehicleInterface* vehicle_;
  std::unique_ptr<Localizer> loc_;
  std::unique_ptr<ArrowSource> arrows_;
  std::unique_ptr<BaySource> bay_source_;
  MissionConfig cfg_;
  State state_ = State::kExplore;
  std::vector<Transition> log_;
  std::string failure_;
  double t_ = 0, state_since_ = 0;
  SE2 pose_;
  double explore_distance_ = 0;
  std::vector<ChosenBay> tried_;
  std::vector<MapKeyframe> route_kfs_;
  std::optional<SE2> parked_pose_;
  std::optional<vehicle::VehicleCommand> driver_cmd_;
  std::optional<double> keyframes_done_;
  int lap_start_ = -1;
  std::unique_ptr<Impl> impl_;
};

}  // namespace valet::mission
