// One four-camera frame set of the simulator at the rig's resolution (640x480 per camera for the
// ride-on rig), in the shipped indoor and outdoor scenarios.
#include <benchmark/benchmark.h>

#include <string>

#include "valet/camera/rig.h"
#include "valet/sim/renderer.h"
#include "valet/sim/scenario.h"
#include "valet/sim/world.h"

namespace {

void render_frame(benchmark::State& state, const std::string& scenario) {
  const valet::sim::Scenario s =
      valet::sim::load_scenario(VALET_SOURCE_DIR "/scenarios/" + scenario);
  const valet::sim::World world = valet::sim::build_world(s);
  const valet::camera::Rig rig = valet::camera::load_rig(VALET_SOURCE_DIR "/data/rigs/rideon.yaml");
  valet::sim::Renderer renderer(world, rig);
  std::vector<cv::Mat> images;
  int frame = 0;
  for (auto _ : state) {
    // Move along the first leg so the culling lists change like in a drive.
    const double x = s.start.x() + 0.05 * (frame % 40);
    renderer.render(valet::geometry::SE2(x, s.start.y(), s.start.z()), frame++, &images);
    benchmark::DoNotOptimize(images.data());
  }
  state.counters["frame_sets_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

void BM_SimFrameIndoor(benchmark::State& state) { render_frame(state, "rideon-indoor.yaml"); }
void BM_SimFrameOutdoor(benchmark::State& state) { render_frame(state, "rideon-outdoor.yaml"); }
BENCHMARK(BM_SimFrameIndoor)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_SimFrameOutdoor)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
