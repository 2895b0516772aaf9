// The whole SLAM pipeline on a synthetic ring-shaped lot driven twice: features come from
// projecting 3-D points through the cubemap geometry (no rendering), with pixel noise,
// descriptor bit flips and clutter.
#include <cmath>
#include <optional>
#include <random>

#include <gtest/gtest.h>

#include "valet/slam/synthetic.h"
#include "valet/slam/system.h"
#include "valet/slam/trajectory_eval.h"

namespace valet::slam {
namespace {

using geometry::SE3;

struct DriveLog {
  std::vector<StampedPose> est, gt;
  std::vector<FrameResult> results;
  int lost_after_init = 0;
  bool initialized = false;
};

constexpr double kRadius = 10.0, kHeight = 0.4, kPitch = 25.0 * M_PI / 180.0, kStep = 0.25;

// The vehicle on the ring: on the ground, heading along the direction of travel (the camera
// sits on it at a fixed mount, see mount()).
SE3 ring_vehicle_pose(double s) {
  const double a = s / kRadius;
  const Eigen::Matrix3d R(Eigen::AngleAxisd(a + M_PI / 2, Eigen::Vector3d::UnitZ()));
  return SE3(R, Eigen::Vector3d(kRadius * std::cos(a), kRadius * std::sin(a), 0.0));
}
SE3 mount() {
  return ring_vehicle_pose(0).inverse() * ring_camera_pose(kRadius, kHeight, kPitch, 0);
}

// Odometry with a scale error and a heading drift per metre, like the AVM's: every step's
// motion is scaled and turned a little more, and the steps are chained.
struct NoisyOdometry {
  double scale = 1.0, yaw_per_m = 0.0;
  SE3 at(double s) const {
    SE3 pose;
    const int n = static_cast<int>(std::lround(s / kStep));
    for (int k = 0; k < n; ++k) {
      const SE3 d = ring_vehicle_pose(k * kStep).inverse() * ring_vehicle_pose((k + 1) * kStep);
      const Eigen::Matrix3d turn(Eigen::AngleAxisd(yaw_per_m * kStep, Eigen::Vector3d::UnitZ()));
      pose = pose * SE3(turn * d.rotation(), d.translation() * scale);
    }
    return pose;
  }
};

DriveLog drive(Slam& slam, const SyntheticWorld& world, int frames, uint32_t seed, int first = 0,
               double s0 = 0.0, int blackout_begin = -1, int blackout_end = -1,
               const NoisyOdometry* odometry = nullptr) {
  DriveLog run;
  std::mt19937 rng(seed);
  ObserveOptions oo;
  oo.max_range = 8.0;
  for (int i = first; i < first + frames; ++i) {
    const double s = s0 + kStep * (i - first);
    const SE3 T_wc = ring_camera_pose(kRadius, kHeight, kPitch, s);
    Features f;
    if (i >= blackout_begin && i < blackout_end) {
      f.width = slam.geometry().width();
      f.height = slam.geometry().height();
      f.descriptors.create(0, 32, CV_8U);
      f.build_grid();
    } else {
      f = observe_world(world, T_wc, slam.geometry(), oo, rng);
    }
    std::optional<SE3> odo;
    if (odometry != nullptr) odo = odometry->at(s);
    const FrameResult r = slam.track(std::move(f), 0.1 * i, i, odo);
    run.results.push_back(r);
    if (r.state == TrackState::kTracking) {
      run.initialized = true;
      run.est.push_back({0.1 * i, r.T_cw.inverse()});
      run.gt.push_back({0.1 * i, T_wc});
    } else if (run.initialized && !(i >= blackout_begin && i < blackout_end)) {
      ++run.lost_after_init;
    }
  }
  return run;
}

std::shared_ptr<const ImageGeometry> cubemap() { return std::make_shared<CubemapGeometry>(256); }

TEST(SlamSystem, TwoLapsOfARingLotTrackLoopAndStayAccurate) {
  const SyntheticWorld world = make_ring_world(7.0, 13.0, 3000, 2000, 11);
  SlamOptions opt;
  Slam slam(cubemap(), opt);
  const int lap = static_cast<int>(std::round(2 * M_PI * kRadius / kStep));
  const DriveLog run = drive(slam, world, 2 * lap + 10, 5);
  ASSERT_TRUE(run.initialized);
  EXPECT_EQ(run.lost_after_init, 0);
  ASSERT_FALSE(slam.loops().empty());
  // The first loop closes when the start area comes back into view (the lens sees ~8 m ahead),
  // before the first lap is complete.
  EXPECT_GE(slam.loops().front().frame_index, lap * 3 / 4);
  EXPECT_LE(slam.loops().front().frame_index, lap + 10);
  // Keyframe ids are unique and in creation order of frames.
  int last_frame = -1;
  for (const auto& [id, kf] : slam.map().keyframes()) {
    EXPECT_GT(kf->frame_index, last_frame);
    last_frame = kf->frame_index;
  }
  const TrajectoryErrors e = evaluate_trajectory(run.est, run.gt, Alignment::kSim3);
  RecordProperty("ate_percent", std::to_string(e.ate_percent));
  EXPECT_LT(e.ate_percent, 0.5) << "ATE " << e.ate_rmse << " m over " << e.path_length << " m";
}

TEST(SlamSystem, RelocalizesAfterABlackout) {
  const SyntheticWorld world = make_ring_world(7.0, 13.0, 3000, 2000, 12);
  Slam slam(cubemap());
  // 2 s without images at 10 Hz while driving on.
  const DriveLog run = drive(slam, world, 160, 6, 0, 0.0, 100, 120);
  ASSERT_TRUE(run.initialized);
  EXPECT_EQ(run.lost_after_init, 0);
  bool relocalized = false;
  for (const FrameResult& r : run.results) relocalized |= r.relocalized;
  EXPECT_TRUE(relocalized);
  EXPECT_EQ(run.results.back().state, TrackState::kTracking);
}

TEST(SlamSystem, GroundOdometryMakesTheMapMetric) {
  const SyntheticWorld world = make_ring_world(7.0, 13.0, 3000, 2000, 13);
  SlamOptions opt;
  opt.T_vehicle_camera = mount();
  opt.up_in_camera.reset();  // no floor prior: the scale can only come from the odometry
  Slam slam(cubemap(), opt);
  NoisyOdometry odo;
  odo.scale = 1.01;        // 1 % long
  odo.yaw_per_m = 0.0025;  // 0.14° per metre; the AVM's is 0.04-0.19 (docs/surround.md)
  const DriveLog run = drive(slam, world, 200, 7, 0, 0.0, -1, -1, &odo);
  ASSERT_TRUE(run.initialized);
  EXPECT_EQ(run.lost_after_init, 0);
  for (const auto& [id, kf] : slam.map().keyframes()) EXPECT_TRUE(kf->odometry.has_value());
  // Without any scale step the map is metric: the similarity aligning it to the truth has
  // scale 1 within the odometry's error.
  const TrajectoryErrors e = evaluate_trajectory(run.est, run.gt, Alignment::kSim3);
  EXPECT_LT(e.scale_error_percent, 2.0) << "scale " << e.scale;
  EXPECT_LT(e.ate_percent, 0.5);
  // And without odometry the same drive has an arbitrary scale.
  SlamOptions mono = opt;
  mono.T_vehicle_camera.reset();
  Slam plain(cubemap(), mono);
  const DriveLog r2 = drive(plain, world, 200, 7);
  ASSERT_TRUE(r2.initialized);
  EXPECT_GT(evaluate_trajectory(r2.est, r2.gt, Alignment::kSim3).scale_error_percent, 10.0);
}

TEST(SlamSystem, GroundOdometryCarriesThePoseThroughABlackout) {
  const SyntheticWorld world = make_ring_world(7.0, 13.0, 3000, 2000, 14);
  SlamOptions opt;
  opt.T_vehicle_camera = mount();
  Slam slam(cubemap(), opt);
  NoisyOdometry odo;
  odo.scale = 1.01;
  odo.yaw_per_m = 0.0025;
  const DriveLog run = drive(slam, world, 160, 8, 0, 0.0, 100, 120, &odo);
  ASSERT_TRUE(run.initialized);
  int on_odometry = 0;
  for (std::size_t i = 0; i < run.results.size(); ++i) {
    const FrameResult& r = run.results[i];
    if (i >= 100 && i < 120) {
      // Nothing seen: the pose is dead reckoning, never lost.
      EXPECT_EQ(r.state, TrackState::kTracking) << i;
      EXPECT_TRUE(r.odometry_only) << i;
      EXPECT_FALSE(r.relocalized) << i;
      on_odometry += r.odometry_only;
    }
  }
  EXPECT_EQ(on_odometry, 20);
  EXPECT_EQ(run.lost_after_init, 0);
  // Tracking by sight again afterwards, and the whole run stays accurate.
  EXPECT_FALSE(run.results.back().odometry_only);
  EXPECT_GT(run.results.back().tracked, 100);
  const TrajectoryErrors e = evaluate_trajectory(run.est, run.gt, Alignment::kSim3);
  EXPECT_LT(e.ate_percent, 0.5);
}

// Two laps with odometry: the loop closes when the start comes back into view, and culling
// leaves no stretch of the path without a keyframe (the car follows them).
TEST(SlamSystem, GroundOdometryTwoLapsCloseTheLoopAndKeepKeyframesSpaced) {
  const SyntheticWorld world = make_ring_world(7.0, 13.0, 3000, 2000, 15);
  SlamOptions opt;
  opt.T_vehicle_camera = mount();
  opt.keyframe_max_spacing = 1.0;
  Slam slam(cubemap(), opt);
  NoisyOdometry odo;
  odo.scale = 1.01;
  odo.yaw_per_m = 0.0025;
  const int lap = static_cast<int>(std::round(2 * M_PI * kRadius / kStep));
  const DriveLog run = drive(slam, world, 2 * lap + 10, 9, 0, 0.0, -1, -1, &odo);
  ASSERT_TRUE(run.initialized);
  EXPECT_EQ(run.lost_after_init, 0);
  ASSERT_FALSE(slam.loops().empty());
  EXPECT_GE(slam.loops().front().frame_index, lap * 3 / 4);
  EXPECT_LE(slam.loops().front().frame_index, lap + 10);
  const KeyFrame* prev = nullptr;
  double widest = 0;
  for (const auto& [id, kf] : slam.map().keyframes()) {
    if (prev != nullptr) widest = std::max(widest, (kf->center() - prev->center()).norm());
    prev = kf.get();
  }
  // A keyframe may still follow its neighbour by up to a frame's step past the limit.
  EXPECT_LE(widest, opt.keyframe_max_spacing + kStep);
  const TrajectoryErrors e = evaluate_trajectory(run.est, run.gt, Alignment::kSim3);
  EXPECT_LT(e.ate_percent, 0.5);
  EXPECT_LT(e.scale_error_percent, 2.0);
}

}  // namespace
}  // namespace valet::slam
