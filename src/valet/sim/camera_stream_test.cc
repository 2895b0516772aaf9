#include "valet/sim/camera_stream.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <future>

#include "valet/io/recording.h"
#include "valet/sim/scenario.h"
#include "valet/sim/sim_vehicle.h"
#include "valet/sim/simulation.h"

namespace valet::sim {
namespace {

// A render function that blocks until the test opens the gate, so the tests control exactly
// when frames are drawn.
struct Gate {
  std::mutex mu;
  std::condition_variable cv;
  bool open = false;
  int entered = 0;
  void wait_open() {
    std::unique_lock<std::mutex> lock(mu);
    ++entered;
    cv.notify_all();
    cv.wait(lock, [&] { return open; });
  }
  void wait_entered(int n) {
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return entered >= n; });
  }
  void release() {
    {
      std::lock_guard<std::mutex> lock(mu);
      open = true;
    }
    cv.notify_all();
  }
};

Capture capture(int i) {
  Capture c;
  c.index = i;
  c.time = 0.1 * i;
  c.poses.emplace_back(0.5 * i, 0.0, 0.0);
  return c;
}

CameraStream::RenderFn gated(Gate* gate) {
  return [gate](const Capture& c, std::vector<cv::Mat>* images) {
    gate->wait_open();
    images->assign(1, cv::Mat(2, 2, CV_8UC1, cv::Scalar(c.index)));
  };
}

TEST(CameraStream, SubmitDoesNotWaitForTheRenderer) {
  Gate gate;
  CameraStream stream(gated(&gate), 2);
  // The renderer is stuck on the first capture; the driving loop still hands over all 50.
  for (int i = 0; i < 50; ++i) stream.submit(capture(i));
  gate.wait_entered(1);
  EXPECT_EQ(stream.submitted(), 50u);
  EXPECT_EQ(stream.rendered(), 0u);
  EXPECT_EQ(stream.pending(), 50u);
  gate.release();
  stream.finish();
  CapturedFrame f;
  int n = 0;
  while (stream.next(&f)) {
    EXPECT_EQ(f.capture.index, n);
    EXPECT_EQ(f.images.at(0).at<uchar>(0, 0), n);
    ++n;
  }
  EXPECT_EQ(n, 50);
  EXPECT_EQ(stream.dropped(), 0u);
}

TEST(CameraStream, RealTimeModeDropsStaleCaptures) {
  Gate gate;
  CameraStream stream(gated(&gate), 8, /*drop_when_busy=*/true);
  stream.submit(capture(0));
  gate.wait_entered(1);  // the renderer is drawing capture 0
  for (int i = 1; i <= 5; ++i) stream.submit(capture(i));
  EXPECT_EQ(stream.dropped(), 4u);  // only the newest waits
  gate.release();
  stream.finish();
  std::vector<int> got;
  CapturedFrame f;
  while (stream.next(&f)) got.push_back(f.capture.index);
  EXPECT_EQ(got, (std::vector<int>{0, 5}));
}

TEST(CameraStream, HoldsAtMostMaxReadyFramesForASlowConsumer) {
  std::atomic<int> drawn{0};
  CameraStream stream(
      [&](const Capture&, std::vector<cv::Mat>* images) {
        ++drawn;
        images->assign(1, cv::Mat(1, 1, CV_8UC1));
      },
      3);
  for (int i = 0; i < 20; ++i) stream.submit(capture(i));
  while (stream.rendered() < 3) std::this_thread::yield();
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(drawn.load(), 3);  // paused for room, not running ahead
  CapturedFrame f;
  ASSERT_TRUE(stream.next(&f));
  EXPECT_EQ(f.capture.index, 0);
  stream.finish();
  int n = 1;
  while (stream.next(&f)) EXPECT_EQ(f.capture.index, n++);
  EXPECT_EQ(n, 20);
}

const char* kLot = R"(
name: stream
extent: [0, 0, 12, 8]
floor: {material: concrete, texture: 0.5}
lighting: {kind: overcast, ambient: 1.0}
car_size: [1.25, 0.8, 0.75]
bay_rows:
  - {type: perpendicular, origin: [3, 3.2], side: left, count: 5, bay_width: 1.0, depth: 2.0}
route:
  waypoints: [[1, 2.5], [11, 2.5], [11, 6], [1, 6]]
start: [4.2, 2.5, 0]
)";

TEST(DriveRecorder, CapturesAtTheCameraRateAndWritesWhatTheRendererDraws) {
  namespace fs = std::filesystem;
  const World world = build_world(parse_scenario(kLot, "stream"));
  const camera::Rig rig = camera::load_rig(VALET_SOURCE_DIR "/data/rigs/rideon.yaml");
  const fs::path dir = fs::temp_directory_path() / "valet_drive_recorder_test";
  fs::remove_all(dir);
  RenderOptions ro;
  ro.seed = 7;
  RecorderOptions opt;
  opt.frame_rate = 10;
  std::vector<geometry::SE2> poses;
  {
    DriveRecorder rec(world, rig, dir, ro, opt);
    // A 50 Hz control loop for 0.5 s: captures at 0, 0.1, ..., 0.5 s.
    SimVehicle car(rig.vehicle, limits_for(rig.vehicle), {4.2, 2.5, 0});
    vehicle::VehicleCommand cmd;
    cmd.speed = 0.5;
    cmd.steering = 0.1;
    for (int i = 0; i <= 25; ++i) {
      if (i > 0) {
        car.send(cmd);
        car.step(0.02);
      }
      rec.observe(car.time(), car.pose());
      if (i % 5 == 0) poses.push_back(car.pose());
    }
    EXPECT_EQ(rec.captures(), 6);
    EXPECT_EQ(rec.finish(), 6);
  }
  const io::RecordingReader reader(dir);
  ASSERT_EQ(reader.frame_count(), 6);
  Renderer direct(world, rig, ro);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(reader.entry(i).timestamp, 0.1 * i, 1e-9);
    EXPECT_NEAR(reader.trajectory()[i].pose.translation().x(), poses[i].x(), 1e-9);
    // Threads change no byte: the written frame equals a direct render of the same capture.
    std::vector<cv::Mat> expect;
    direct.render(poses[i], i, &expect);
    const io::FrameSet fs = reader.frame(i);
    for (size_t c = 0; c < expect.size(); ++c) {
      EXPECT_EQ(cv::norm(fs.images.at(reader.camera_names()[c]), expect[c], cv::NORM_INF), 0.0)
          << "frame " << i << " camera " << c;
    }
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace valet::sim
