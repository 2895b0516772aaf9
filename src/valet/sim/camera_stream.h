#pragma once
// The simulator's cameras as an asynchronous stream: the driving loop submits a capture (time and
// pose) and goes on at once; a render thread turns captures into images in order, and a consumer
// (a recording writer, a detector) takes them when it needs them. So a closed-loop run never
// waits on rendering: the vehicle model and the controller advance while the frames are drawn.
// Images depend only on the capture (pose and frame index seed the noise), so the threads change
// no byte of the output.
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/camera/rig.h"
#include "valet/geometry/se2.h"
#include "valet/sim/renderer.h"
#include "valet/sim/world.h"

namespace valet::sim {

struct Capture {
  int index = 0;                     // frame index (seeds the sensor noise)
  double time = 0;                   // s, when the shutter opened
  std::vector<geometry::SE2> poses;  // T_world_vehicle over the exposure; the last is the capture
};

struct CapturedFrame {
  Capture capture;
  std::vector<cv::Mat> images;  // rig camera order
};

class CameraStream {
 public:
  // Draws the images of one capture; the default uses a Renderer. Tests pass their own.
  using RenderFn = std::function<void(const Capture&, std::vector<cv::Mat>*)>;

  // `max_ready`: rendered frames held for the consumer before the render thread pauses (memory
  // bound; the submitter is never paused). `drop_when_busy`: for wall-clock runs, a capture
  // submitted while the renderer is behind replaces the pending ones (a real camera drops frames
  // the same way); otherwise every capture is rendered.
  CameraStream(const World& world, const camera::Rig& rig, const RenderOptions& options,
               size_t max_ready = 8, bool drop_when_busy = false);
  CameraStream(RenderFn render, size_t max_ready = 8, bool drop_when_busy = false);
  ~CameraStream();
  CameraStream(const CameraStream&) = delete;
  CameraStream& operator=(const CameraStream&) = delete;

  // Never blocks.
  void submit(Capture capture);
  // The next rendered frame in submission order; blocks until it is drawn. False once the stream
  // is finished (after finish()) and drained.
  bool next(CapturedFrame* frame);
  // No more captures; next() drains what is left.
  void finish();

  size_t submitted() const;
  size_t rendered() const;
  size_t dropped() const;
  size_t pending() const;         // submitted, not yet rendered
  double render_seconds() const;  // wall time inside the render function

 private:
  void run();

  RenderFn render_;
  std::unique_ptr<Renderer> renderer_;
  size_t max_ready_;
  bool drop_when_busy_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Capture> todo_;
  std::deque<CapturedFrame> ready_;
  bool finished_ = false, stop_ = false, busy_ = false;
  size_t submitted_ = 0, rendered_ = 0, dropped_ = 0;
  double render_seconds_ = 0;
  std::thread worker_;
};

struct RecorderOptions {
  double frame_rate = 10;  // camera captures per second of simulated time
  double exposure = 0.0;   // s; > 0 with blur_samples > 1 renders motion blur
  int blur_samples = 1;
  int stride = 1;  // write every stride-th capture only
  // Called from the writer thread after each frame is written (progress display).
  std::function<void(int written)> on_written;
};

// Films a drive into a recording folder (docs/recording-format.md) in the background: call
// observe() after every step of the vehicle model with its time and pose; a capture is submitted
// whenever a camera period has passed, and a writer thread stores the frames as they are drawn.
class DriveRecorder {
 public:
  DriveRecorder(const World& world, const camera::Rig& rig, const std::filesystem::path& out,
                const RenderOptions& render, const RecorderOptions& options);
  ~DriveRecorder();
  DriveRecorder(const DriveRecorder&) = delete;
  DriveRecorder& operator=(const DriveRecorder&) = delete;

  void observe(double time, const geometry::SE2& pose);
  // Waits for the last frames to be drawn and written; returns the number of frames written.
  int finish();

  int captures() const { return captures_; }
  const CameraStream& stream() const { return *stream_; }

 private:
  RecorderOptions options_;
  std::unique_ptr<CameraStream> stream_;
  std::thread writer_;
  std::exception_ptr writer_error_;
  int captures_ = 0, written_ = 0;
  double next_time_ = 0;
  bool started_ = false, finished_ = false;
  std::vector<std::pair<double, geometry::SE2>> history_;  // poses since the last capture
};

}  // namespace valet::sim
