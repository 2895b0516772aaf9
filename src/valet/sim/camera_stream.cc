#include "valet/sim/camera_stream.h"

#include <chrono>
#include <cmath>

#include "valet/io/recording.h"

namespace valet::sim {
namespace {

geometry::SE2 lerp(const geometry::SE2& a, const geometry::SE2& b, double k) {
  const double dth = geometry::wrap_angle(b.theta() - a.theta());
  return {a.x() + (b.x() - a.x()) * k, a.y() + (b.y() - a.y()) * k, a.theta() + dth * k};
}

}  // namespace

CameraStream::CameraStream(const World& world, const camera::Rig& rig, const RenderOptions& options,
                           size_t max_ready, bool drop_when_busy)
    : renderer_(std::make_unique<Renderer>(world, rig, options)),
      max_ready_(std::max<size_t>(1, max_ready)),
      drop_when_busy_(drop_when_busy) {
  Renderer* r = renderer_.get();
  render_ = [r](const Capture& c, std::vector<cv::Mat>* images) {
    if (c.poses.size() > 1) {
      r->render(c.poses, c.index, images);
    } else {
      r->render(c.poses.front(), c.index, images);
    }
  };
  worker_ = std::thread([this] { run(); });
}

CameraStream::CameraStream(RenderFn render, size_t max_ready, bool drop_when_busy)
    : render_(std::move(render)),
      max_ready_(std::max<size_t>(1, max_ready)),
      drop_when_busy_(drop_when_busy) {
  worker_ = std::thread([this] { run(); });
}

CameraStream::~CameraStream() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (worker_.joinable()) worker_.join();
}

void CameraStream::submit(Capture capture) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    ++submitted_;
    if (drop_when_busy_ && !todo_.empty()) {
      dropped_ += todo_.size();
      todo_.clear();
    }
    todo_.push_back(std::move(capture));
  }
  cv_.notify_all();
}

void CameraStream::run() {
  for (;;) {
    Capture c;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] { return stop_ || (!todo_.empty() && ready_.size() < max_ready_); });
      if (stop_) return;
      c = std::move(todo_.front());
      todo_.pop_front();
      busy_ = true;
    }
    CapturedFrame f;
    const auto t0 = std::chrono::steady_clock::now();
    render_(c, &f.images);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    f.capture = std::move(c);
    {
      std::lock_guard<std::mutex> lock(mu_);
      ready_.push_back(std::move(f));
      ++rendered_;
      render_seconds_ += s;
      busy_ = false;
    }
    cv_.notify_all();
  }
}

bool CameraStream::next(CapturedFrame* frame) {
  std::unique_lock<std::mutex> lock(mu_);
  cv_.wait(lock,
           [&] { return stop_ || !ready_.empty() || (finished_ && todo_.empty() && !busy_); });
  if (ready_.empty()) return false;
  *frame = std::move(ready_.front());
  ready_.pop_front();
  lock.unlock();
  cv_.notify_all();  // the render thread may be waiting for room
  return true;
}

void CameraStream::finish() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    finished_ = true;
  }
  cv_.notify_all();
}

size_t CameraStream::submitted() const {
  std::lock_guard<std::mutex> lock(mu_);
  return submitted_;
}
size_t CameraStream::rendered() const {
  std::lock_guard<std::mutex> lock(mu_);
  return rendered_;
}
size_t CameraStream::dropped() const {
  std::lock_guard<std::mutex> lock(mu_);
  return dropped_;
}
size_t CameraStream::pending() const {
  std::lock_guard<std::mutex> lock(mu_);
  return todo_.size() + (busy_ ? 1 : 0);
}
double CameraStream::render_seconds() const {
  std::lock_guard<std::mutex> lock(mu_);
  return render_seconds_;
}

DriveRecorder::DriveRecorder(const World& world, const camera::Rig& rig,
                             const std::filesystem::path& out, const RenderOptions& render,
                             const RecorderOptions& options)
    : options_(options) {
  if (!(options_.frame_rate > 0)) options_.frame_rate = 10;
  options_.stride = std::max(1, options_.stride);
  // The writer is made here so a bad output folder fails in the caller's thread.
  auto writer = std::make_shared<io::RecordingWriter>(out, rig);
  writer->set_world(world.gt);
  stream_ = std::make_unique<CameraStream>(world, rig, render);
  writer_ = std::thread([this, writer] {
    try {
      CapturedFrame f;
      while (stream_->next(&f)) {
        writer->add_frame(f.capture.time, f.images, geometry::se3_from_se2(f.capture.poses.back()));
        ++written_;
        if (options_.on_written) options_.on_written(written_);
      }
      writer->close();
    } catch (...) {
      writer_error_ = std::current_exception();
      // Keep draining so the render thread never waits on a dead consumer.
      CapturedFrame f;
      while (stream_->next(&f)) {
      }
    }
  });
}

DriveRecorder::~DriveRecorder() {
  if (!finished_) {
    try {
      finish();
    } catch (...) {
    }
  }
}

void DriveRecorder::observe(double time, const geometry::SE2& pose) {
  if (finished_) return;
  const double period = 1.0 / options_.frame_rate;
  if (!started_) {
    next_time_ = time;
    started_ = true;
  }
  history_.emplace_back(time, pose);
  // A capture when the camera's period has passed (to within a microsecond of float error).
  if (time + 1e-6 >= next_time_) {
    const int index = captures_++;
    next_time_ += period * std::max(1.0, std::floor((time + 1e-6 - next_time_) / period) + 1);
    if (index % options_.stride == 0) {
      Capture c;
      c.index = index;
      c.time = time;
      const int n = options_.blur_samples;
      if (n > 1 && options_.exposure > 0 && index > 0) {
        // Poses across the exposure that ended now, interpolated in the drive's history.
        for (int k = 0; k < n; ++k) {
          const double tk = time - options_.exposure * (n - 1 - k) / (n - 1);
          geometry::SE2 p = history_.front().second;
          for (size_t j = 1; j < history_.size(); ++j) {
            const auto& [ta, pa] = history_[j - 1];
            const auto& [tb, pb] = history_[j];
            if (tk <= tb) {
              p = tb > ta ? lerp(pa, pb, std::clamp((tk - ta) / (tb - ta), 0.0, 1.0)) : pb;
              break;
            }
            p = pb;
          }
          c.poses.push_back(p);
        }
      } else {
        c.poses.push_back(pose);
      }
      stream_->submit(std::move(c));
    }
    // Keep only what the next exposure can reach back to.
    const double keep = std::max(options_.exposure, period) + period;
    while (history_.size() > 2 && history_[1].first < time - keep) history_.erase(history_.begin());
  }
}

int DriveRecorder::finish() {
  if (!finished_) {
    finished_ = true;
    stream_->finish();
    if (writer_.joinable()) writer_.join();
  }
  if (writer_error_) std::rethrow_exception(writer_error_);
  return written_;
}

}  // namespace valet::sim
