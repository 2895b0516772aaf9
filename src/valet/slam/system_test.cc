// The whole SLAM pipeline on a synthetic ring-shaped lot driven twice: features come from
// projecting 3-D points through the cubemap geometry (no rendering), with pixel noise,
// descriptor bit flips and clutter.
#include <cmath>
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

DriveLog drive(Slam& slam, const SyntheticWorld& world, int frames, uint32_t seed, int first = 0,
          double s0 = 0.0, int blackout_begin = -1, int blackout_end = -1) {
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
    const FrameResult r = slam.track(std::move(f), 0.1 * i, i);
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

}  // namespace
}  // namespace valet::slam
