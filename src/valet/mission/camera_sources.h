#pragma once
// The mission's inputs made from the cameras alone, as on the car:
//   SlamLocalizer      the front fisheye → cubemap → SLAM, with ground odometry from the AVM of
//                      all four fisheyes (metric from initialization); the rear axle's ground
//                      pose, the keyframes, loop closure (the floor scale without odometry).
//   CameraArrowSource  the front fisheye → bird's-eye view of the floor ahead → arrow detector
//                      with the 10-frame rule; the arrow's position from the view's metric grid.
//   AvmBaySource       the four fisheyes → AVM through the look-up table → slot detector.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "valet/camera/rig.h"
#include "valet/geometry/se3.h"
#include "valet/mission/mission.h"
#include "valet/perception/arrows.h"
#include "valet/perception/avm_frame.h"
#include "valet/perception/slots.h"
#include "valet/perception/templates.h"
#include "valet/slam/system.h"
#include "valet/surround/ground_odometry.h"
#include "valet/surround/lut.h"

namespace valet::mission {

struct SlamLocalizerOptions {
  int face_size = 256;
  int features = 1500;
  uint32_t seed = 1;
  int scale_every = 50;  // frames between provisional floor-scale estimates before the loop
  // Ground odometry from the AVM (needs every AVM camera in each frame): a metric map from
  // initialization. Without it, the front camera alone and the floor fixes the scale.
  bool ground_odometry = true;
};

class SlamLocalizer final : public Localizer {
 public:
  SlamLocalizer(const camera::Rig& rig, const std::string& camera,
                const SlamLocalizerOptions& options = {});
  ~SlamLocalizer() override;

  void process(const std::map<std::string, cv::Mat>& cameras, double time, int index) override;
  std::optional<SE2> pose() const override;
  std::optional<double> origin_time() const override { return origin_time_; }
  bool loop_closed() const override { return loop_frame_ >= 0; }
  int loop_frame() const override { return loop_frame_; }
  bool fix_scale(std::string* why) override;
  bool metric() const override { return metric_; }
  double scale() const override { return metric_ ? fixed_scale_ : provisional_; }
  std::vector<MapKeyframe> keyframes() const override;
  std::string status() const override;

  int frames() const { return frames_; }
  int tracked() const { return tracked_; }
  int lost_after_init() const { return lost_; }

 private:
  // Rear-axle ground pose relative to the vehicle at the map's first keyframe, metres at the
  // current scale estimate.
  SE2 ground(const geometry::SE3& T_cw) const;

  camera::RigCamera cam_;
  std::string camera_;
  surround::Lut lut_;
  std::optional<surround::AvmOdometry> odometry_;
  std::unique_ptr<slam::Slam> slam_;
  std::optional<geometry::SE3> last_T_cw_;
  int64_t origin_kf_ = -1;
  std::optional<double> origin_time_;
  int loop_frame_ = -1;
  bool metric_ = false;
  double fixed_scale_ = 1.0, provisional_ = 1.0;
  int frames_ = 0, tracked_ = 0, lost_ = 0, scale_every_ = 50;
};

class CameraArrowSource final : public ArrowSource {
 public:
  CameraArrowSource(const camera::Rig& rig, const std::string& camera, int frames_required = 10);
  std::optional<ArrowSighting> read(const cv::Mat& front, bool turning) override;

 private:
  surround::Lut lut_;
  perception::AvmFrame view_;  // the metric grid of the bird's-eye view ahead
  perception::ArrowDetector detector_;
  perception::ArrowCommandFilter filter_;
  std::optional<Eigen::Vector2d> last_position_;
};

class AvmBaySource final : public BaySource {
 public:
  explicit AvmBaySource(const camera::Rig& rig);
  std::vector<SlotSighting> look(const std::map<std::string, cv::Mat>& cameras) override;
  InsideLook look_inside(const std::map<std::string, cv::Mat>& cameras,
                         const SlotSighting& bay) override;
  int looks() const { return looks_; }

 private:
  cv::Mat avm(const std::map<std::string, cv::Mat>& cameras) const;

  surround::Lut lut_;
  perception::AvmFrame frame_;
  perception::TemplateDatabase db_;
  std::unique_ptr<perception::SlotDetector> detector_;
  int looks_ = 0;
};

}  // namespace valet::mission
