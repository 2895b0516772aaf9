// Motion planning speed: Reeds-Shepp words, a perpendicular bay (the target: <= 50 ms), Hybrid A*
// where no single curve is free, and the generated evaluation cases of each bay type.
#include <benchmark/benchmark.h>

#include <cmath>

#include "valet/camera/rig.h"
#include "valet/motion/closed_loop.h"
#include "valet/motion/planner.h"
#include "valet/motion/reeds_shepp.h"

namespace {

using namespace valet::motion;  // NOLINT

valet::camera::VehicleGeometry rig(const char* name) {
  return valet::camera::load_rig(std::string(VALET_SOURCE_DIR) + "/data/rigs/" + name).vehicle;
}

void BM_ReedsSheppWords(benchmark::State& st) {
  double x = 0.3;
  for (auto _ : st) {
    auto w = reeds_shepp_words(2.0 + x, -1.0, 1.2);
    benchmark::DoNotOptimize(w.data());
    x = std::fmod(x + 0.37, 3.0);
  }
}
BENCHMARK(BM_ReedsSheppWords);

// A perpendicular bay with both neighbours taken, from the aisle alongside.
void BM_PlanPerpendicularBay(benchmark::State& st) {
  const auto g = rig(st.range(0) ? "passenger.yaml" : "rideon.yaml");
  const double s = g.width / 0.75, w = g.width + 0.5 * s, d = g.length + 0.5 * s;
  Bay bay;
  bay.corners = {Eigen::Vector2d(0, 0), Eigen::Vector2d(w, 0), Eigen::Vector2d(w, d),
                 Eigen::Vector2d(0, d)};
  Obstacles o;
  for (int k : {-1, 1}) o.add_box({(k + 0.5) * w, 0.5 * d}, M_PI / 2, g.length, g.width);
  o.segments.push_back(
      {Eigen::Vector2d(-20, -1.5 * g.length), Eigen::Vector2d(20, -1.5 * g.length)});
  const SE2 start(-2.0 * g.length, -0.6 * g.length, 0.0);
  for (auto _ : st) {
    const PlanResult r = plan_parking(g, start, bay, o);
    if (!r.ok) st.SkipWithError("no plan");
    benchmark::DoNotOptimize(r.path.segments.data());
  }
}
BENCHMARK(BM_PlanPerpendicularBay)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("passenger")
    ->Unit(benchmark::kMillisecond);

// A three-point turn in a corridor: only the search finds it.
void BM_HybridAStarTurnAround(benchmark::State& st) {
  const auto g = rig("rideon.yaml");
  Obstacles o;
  o.segments.push_back({Eigen::Vector2d(-10, 1.2), Eigen::Vector2d(10, 1.2)});
  o.segments.push_back({Eigen::Vector2d(-10, -1.2), Eigen::Vector2d(10, -1.2)});
  const CollisionChecker ck(g, o, 0.02);
  for (auto _ : st) {
    const PlanResult r = plan_to_pose(g, SE2(0, 0, 0), SE2(0.3, 0, M_PI), ck, {});
    if (!r.ok) st.SkipWithError("no plan");
    benchmark::DoNotOptimize(r.path.segments.data());
  }
}
BENCHMARK(BM_HybridAStarTurnAround)->Unit(benchmark::kMillisecond);

// Planning the generated evaluation cases (cycling through 50 seeds), per bay type.
void BM_PlanGeneratedCases(benchmark::State& st) {
  const auto g = rig("rideon.yaml");
  const BayType t = static_cast<BayType>(st.range(0));
  std::vector<ParkCase> cases;
  for (int i = 0; i < 50; ++i) cases.push_back(generate_case(g, t, 1000003ULL + i));
  size_t i = 0;
  for (auto _ : st) {
    const ParkCase& c = cases[i++ % cases.size()];
    const PlanResult r = plan_parking(g, c.start, c.bay, c.obstacles);
    benchmark::DoNotOptimize(r.ok);
  }
  st.SetLabel(bay_type_name(t));
}
BENCHMARK(BM_PlanGeneratedCases)->DenseRange(0, 2)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
