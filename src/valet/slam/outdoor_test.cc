// SLAM on a short rendered recording of the shipped outdoor lot (asphalt, sun, far skyline):
// the scene that broke the first version (17 % ATE and 76 % floor-scale error on its first 240
// frames: initialization on a sub-noise baseline, docs/slam.md). Renders 240 frames with the
// simulator, runs the front camera's cubemap through SLAM as `valet slam --deterministic` does
// and checks the trajectory and the automatic floor scale against the ground truth.
#include <filesystem>
#include <memory>
#include <span>

#include <unistd.h>

#include <gtest/gtest.h>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "valet/camera/rig.h"
#include "valet/io/recording.h"
#include "valet/sim/scenario.h"
#include "valet/sim/simulation.h"
#include "valet/sim/world.h"
#include "valet/slam/scale.h"
#include "valet/slam/system.h"
#include "valet/slam/trajectory_eval.h"
#include "valet/surround/views.h"

namespace valet::slam {
namespace {

namespace fs = std::filesystem;

TEST(SlamOutdoor, FirstFramesOfTheOutdoorLotTrackWithMetricFloorScale) {
  const fs::path src(VALET_SOURCE_DIR);
  const sim::Scenario scenario = sim::load_scenario(src / "scenarios/rideon-outdoor.yaml");
  const camera::Rig rig = camera::load_rig(src / "data/rigs/rideon.yaml");
  const fs::path rec_dir =
      fs::temp_directory_path() / ("valet-slam-outdoor-" + std::to_string(::getpid()));
  fs::remove_all(rec_dir);
  sim::DriveOptions drive;
  drive.frames = 240;
  sim::render_recording(sim::build_world(scenario), rig, rec_dir, drive);

  cv::setNumThreads(1);  // as valet slam runs
  io::RecordingReader rec(rec_dir.string());
  const camera::RigCamera& cam = rec.rig().camera("front");
  const int face = 256;
  const surround::Lut lut = surround::build_cubemap_lut(rec.rig(), "front", face);
  SlamOptions opt;
  opt.deterministic = true;
  opt.up_in_camera = cam.T_vehicle_camera.rotation().transpose() * Eigen::Vector3d::UnitZ();
  Slam slam(rig_cubemap_geometry(rec.rig(), "front", face), opt);
  struct Logged {
    double t;
    int64_t ref;
    geometry::SE3 T_c_ref;
  };
  std::vector<Logged> log;
  std::vector<StampedPose> gt;
  int lost = 0;
  for (int i = 0; i < rec.frame_count(); ++i) {
    const io::FrameSet fs_ = rec.frame(i);
    cv::Mat grey;
    cv::cvtColor(fs_.images.at("front"), grey, cv::COLOR_BGR2GRAY);
    const cv::Mat srcs[1] = {grey};
    const FrameResult r =
        slam.track_image(lut.apply(std::span<const cv::Mat>(srcs, 1)), fs_.timestamp, fs_.index);
    if (r.state == TrackState::kTracking) {
      const auto T_ref = slam.keyframe_pose(r.reference_keyframe);
      ASSERT_TRUE(T_ref.has_value());
      log.push_back({fs_.timestamp, r.reference_keyframe, r.T_cw * T_ref->inverse()});
    } else if (!log.empty()) {
      ++lost;
    }
    gt.push_back({rec.entry(i).timestamp, rec.camera_poses(i).at("front")});
  }
  slam.wait_for_mapping();
  slam.global_ba(15);
  FloorScaleOptions fo;
  fo.camera_height = cam.T_vehicle_camera.translation().z();
  fo.up_in_camera = *opt.up_in_camera;
  const auto floor = scale_from_floor(slam.map(), fo);
  ASSERT_TRUE(floor.has_value());
  std::vector<StampedPose> est;
  for (const Logged& l : log) {
    if (auto T_ref = slam.keyframe_pose(l.ref)) {
      const geometry::SE3 T_cw = l.T_c_ref * *T_ref;
      const geometry::SE3 T_wc = T_cw.inverse();
      est.push_back({l.t, geometry::SE3(T_wc.quaternion(), T_wc.translation() * floor->scale)});
    }
  }
  fs::remove_all(rec_dir);

  EXPECT_EQ(lost, 0);
  // Initialization is not guaranteed in the first frames: the pair must show parallax above the
  // noise, and on this lot a refused early pair can mean waiting for the first turn (frame ~170),
  // which depends on small differences in the features. What is checked is that a map, once
  // made, is right.
  EXPECT_GE(static_cast<int>(est.size()), 50);
  const TrajectoryErrors e = evaluate_trajectory(est, gt, Alignment::kSim3);
  RecordProperty("ate_percent", std::to_string(e.ate_percent));
  RecordProperty("scale_error_percent", std::to_string(e.scale_error_percent));
  EXPECT_LT(e.ate_percent, 1.5) << "ATE " << e.ate_rmse << " m over " << e.path_length << " m";
  EXPECT_LT(e.scale_error_percent, 5.0);
}

}  // namespace
}  // namespace valet::slam
