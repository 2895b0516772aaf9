// SLAM speed: ORB extraction on the cubemap of a 640x480 fisheye frame, and tracking (motion
// model, local map, pose optimization, with keyframe insertion and local mapping amortized) on a
// synthetic lot. One thread. Run: build/bench/bench_slam --benchmark_repetitions=5
#include <benchmark/benchmark.h>

#include <random>

#include <opencv2/imgproc.hpp>

#include "valet/camera/rig.h"
#include "valet/slam/synthetic.h"
#include "valet/slam/system.h"

namespace {

using namespace valet;

const camera::RigCamera& front_camera() {
  static const camera::Rig rig =
      camera::load_rig(std::string(VALET_SOURCE_DIR) + "/data/rigs/rideon.yaml");
  return rig.camera("front");
}

// A textured 640x480 frame: blurred noise with some structure at several scales.
cv::Mat textured_frame(uint32_t seed) {
  cv::Mat img(480, 640, CV_8UC1);
  cv::RNG rng(seed);
  rng.fill(img, cv::RNG::UNIFORM, 0, 255);
  cv::Mat coarse;
  cv::resize(img(cv::Rect(0, 0, 80, 60)), coarse, img.size(), 0, 0, cv::INTER_LINEAR);
  cv::GaussianBlur(img, img, cv::Size(3, 3), 0);
  cv::addWeighted(img, 0.5, coarse, 0.5, 0, img);
  return img;
}

void BM_CubemapOrbExtraction(benchmark::State& state) {
  const int face = static_cast<int>(state.range(0));
  const slam::CubemapRenderer renderer(*front_camera().model, face);
  auto geom = std::make_shared<slam::CubemapGeometry>(renderer.geometry());
  const slam::OrbExtractor orb(geom);
  const cv::Mat cube = renderer.render(textured_frame(1));
  std::size_t n = 0;
  for (auto _ : state) {
    const slam::Features f = orb.extract(cube);
    n = f.size();
    benchmark::DoNotOptimize(n);
  }
  state.counters["features"] = static_cast<double>(n);
}
BENCHMARK(BM_CubemapOrbExtraction)->Arg(256)->Arg(320)->Unit(benchmark::kMillisecond);

void BM_CubemapRender(benchmark::State& state) {
  const slam::CubemapRenderer renderer(*front_camera().model, static_cast<int>(state.range(0)));
  const cv::Mat frame = textured_frame(2);
  for (auto _ : state) benchmark::DoNotOptimize(renderer.render(frame).data);
}
BENCHMARK(BM_CubemapRender)->Arg(256)->Unit(benchmark::kMillisecond);

// Per-frame tracking on a synthetic ring lot (features precomputed, ~900 per frame); keyframe
// insertion included. Local mapping and loop closing run in the mapping thread: with arg 1
// (deterministic) tracking waits for them at every keyframe (wall time includes them, the CPU
// column, this thread's, does not); with arg 0 it goes on while they run.
void BM_TrackSyntheticFrame(benchmark::State& state) {
  slam::SlamOptions opt;
  opt.deterministic = state.range(0) != 0;
  const slam::SyntheticWorld world = slam::make_ring_world(7.0, 13.0, 3000, 2000, 11);
  auto geom = std::make_shared<slam::CubemapGeometry>(256);
  slam::ObserveOptions oo;
  oo.max_range = 8.0;
  std::mt19937 rng(5);
  const int frames = 400;
  std::vector<slam::Features> feats;
  for (int i = 0; i < frames; ++i) {
    feats.push_back(slam::observe_world(world, slam::ring_camera_pose(10, 0.4, 0.436, 0.25 * i),
                                        *geom, oo, rng));
  }
  auto slam = std::make_unique<slam::Slam>(geom, opt);
  int i = 0;
  for (auto _ : state) {
    if (i == frames) {
      state.PauseTiming();
      slam.reset();
      slam = std::make_unique<slam::Slam>(geom, opt);
      i = 0;
      state.ResumeTiming();
    }
    benchmark::DoNotOptimize(slam->track(feats[i], 0.1 * i, i));
    ++i;
  }
}
BENCHMARK(BM_TrackSyntheticFrame)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->Iterations(400);

}  // namespace

BENCHMARK_MAIN();
