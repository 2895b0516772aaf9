// Perception speed on one core: slot detection on a 600 x 600 AVM (real PS2.0 images when the
// shared data is present, else a synthetic lot) and the line filter alone.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "valet/perception/slots.h"

namespace {

using valet::perception::AvmFrame;

// The images and where they came from, for the label: the synthetic lot runs in about three
// quarters of the PS2.0 images' time, so the two are not comparable. A worktree built with no
// ../shared beside it reads the synthetic one; the eighteenth session compared such a build
// with one reading PS2.0.
struct AvmImages {
  std::vector<cv::Mat> images;
  std::string source = "PS2.0 dev";
};

AvmImages avm_images() {
  AvmImages set;
  std::vector<cv::Mat>& out = set.images;
  const std::filesystem::path dir = std::string(VALET_SHARED_DIR) + "/data/ps2-dev";
  if (std::filesystem::exists(dir)) {
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() == ".jpg") out.push_back(cv::imread(e.path().string()));
    }
  }
  if (out.empty()) {
    set.source = "SYNTHETIC (no " VALET_SHARED_DIR "/data/ps2-dev)";
    cv::Mat img(600, 600, CV_8UC3, cv::Scalar::all(110));
    cv::randn(img, cv::Scalar::all(110), cv::Scalar::all(6));
    for (int i = 0; i < 4; ++i) {
      cv::line(img, {60, 40 + 156 * i}, {200, 40 + 156 * i}, cv::Scalar::all(220), 9);
    }
    cv::line(img, {200, 0}, {200, 600}, cv::Scalar::all(220), 9);
    cv::rectangle(img, cv::Rect(250, 180, 100, 240), cv::Scalar::all(0), cv::FILLED);
    out.push_back(img);
  }
  return set;
}

// Argument 1: the whole detector; 0: without row completion (its cost, in the same run).
void BM_DetectSlots(benchmark::State& state) {
  cv::setNumThreads(1);  // one core, as budgeted
  const auto [images, source] = avm_images();
  valet::perception::SlotDetectorOptions opt;
  opt.complete_rows = state.range(0) != 0;
  const valet::perception::SlotDetector det(opt);
  AvmFrame f;
  size_t i = 0;
  for (auto _ : state) {
    auto d = det.detect(images[i++ % images.size()], f);
    benchmark::DoNotOptimize(d);
  }
  state.SetLabel(std::to_string(images.size()) + " " + source + " AVM images 600x600" +
                 (opt.complete_rows ? "" : ", no row completion"));
}
BENCHMARK(BM_DetectSlots)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();

void BM_LineFilter(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto images = avm_images().images;
  std::vector<cv::Mat> gray(images.size());
  for (size_t k = 0; k < images.size(); ++k) cv::cvtColor(images[k], gray[k], cv::COLOR_BGR2GRAY);
  valet::perception::LineFilterOptions opt;
  opt.window = 9;
  size_t i = 0;
  for (auto _ : state) {
    auto r = valet::perception::detect_line_points(gray[i++ % gray.size()], cv::Mat(), opt);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_LineFilter)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();

}  // namespace

BENCHMARK_MAIN();
