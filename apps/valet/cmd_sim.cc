// `valet sim render|map|generate`: the simulator's command line.
#include <fmt/format.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "commands.h"
#include "valet/camera/rig.h"
#include "valet/common/error.h"
#include "valet/common/log.h"
#include "valet/sim/generate.h"
#include "valet/sim/scenario.h"
#include "valet/sim/simulation.h"
#include "valet/sim/world.h"

namespace valet::cli {
namespace {

namespace fs = std::filesystem;

// The scenario's `rig:` is relative to the scenario file, else to the current directory.
fs::path resolve_rig(const std::string& rig_opt, const sim::Scenario& s, const fs::path& scenario) {
  if (!rig_opt.empty()) return rig_opt;
  if (s.rig.empty()) {
    throw InputError(scenario.string() + ": rig: missing (or pass --rig)");
  }
  const fs::path beside = scenario.parent_path() / s.rig;
  if (fs::exists(beside)) return beside;
  return s.rig;
}

struct RenderArgs {
  std::string scenario, out, rig;
  int frames = 0;
  double laps = 1.0;
  uint64_t seed = 1;
  bool clean = false;
  int stride = 1;
};

struct MapArgs {
  std::string scenario, out;
  double ppm = 0;
};

struct SheetArgs {
  std::vector<std::string> recordings;
  std::string out;
  int frames = 3, width = 320;
};

struct GenerateArgs {
  uint64_t seed = 1;
  std::string kind = "outdoor", rig, out;
};

}  // namespace

void register_sim(CLI::App& app) {
  CLI::App* sim =
      app.add_subcommand("sim", "simulator: render recordings, draw maps, generate lots");
  sim->require_subcommand(1);

  auto ra = std::make_shared<RenderArgs>();
  CLI::App* render = sim->add_subcommand(
      "render", "drive the scenario's route and write a recording (docs/recording-format.md)");
  render->add_option("--scenario", ra->scenario, "scenario YAML (docs/scenarios.md)")->required();
  render->add_option("--out", ra->out, "output recording folder (must not exist or be empty)")
      ->required();
  render->add_option("--rig", ra->rig, "rig YAML (default: the scenario's rig)");
  render->add_option("--frames", ra->frames, "number of frames (default: until the laps are done)");
  render->add_option("--laps", ra->laps, "loops of the route")->capture_default_str();
  render->add_option("--seed", ra->seed, "sensor-noise seed")->capture_default_str();
  render->add_option("--stride", ra->stride, "write every n-th frame only (quick previews)")
      ->capture_default_str();
  render->add_flag("--clean", ra->clean, "no sensor noise, vignetting or per-camera gains");
  render->callback([ra]() {
    const sim::Scenario s = sim::load_scenario(ra->scenario);
    const camera::Rig rig = camera::load_rig(resolve_rig(ra->rig, s, ra->scenario));
    const sim::World world = sim::build_world(s);
    sim::DriveOptions opt;
    opt.frames = ra->frames;
    opt.laps = ra->laps;
    opt.seed = ra->seed;
    opt.sensor_effects = !ra->clean;
    opt.stride = ra->stride;
    const sim::DriveResult r = sim::render_recording(world, rig, ra->out, opt);
    const int written = (r.frames + opt.stride - 1) / opt.stride;
    spdlog::info("wrote {} frames ({:.1f} m driven) to {}; rendering {:.1f} frame sets/s", written,
                 r.distance, ra->out, r.render_seconds > 0 ? written / r.render_seconds : 0.0);
    if (r.collided) {
      throw InputError(ra->scenario + ": route: the scripted drive collided after " +
                       std::to_string(r.frames) + " frames");
    }
  });

  auto ma = std::make_shared<MapArgs>();
  CLI::App* map = sim->add_subcommand("map", "draw the lot from above with bays, arrows and route");
  map->add_option("--scenario", ma->scenario, "scenario YAML")->required();
  map->add_option("--out", ma->out, "output PNG")->required();
  map->add_option("--ppm", ma->ppm, "pixels per metre (default: about 1400 px across)");
  map->callback([ma]() {
    const sim::World world = sim::build_world(sim::load_scenario(ma->scenario));
    const cv::Mat img = sim::draw_map(world, ma->ppm);
    if (!cv::imwrite(ma->out, img)) throw InputError(ma->out + ": cannot write image");
    spdlog::info("wrote {} ({}x{})", ma->out, img.cols, img.rows);
  });

  auto sa = std::make_shared<SheetArgs>();
  CLI::App* sheet = sim->add_subcommand("sheet", "contact sheet of frames from recordings");
  sheet->add_option("--recording", sa->recordings, "recording folders")->required();
  sheet->add_option("--out", sa->out, "output PNG")->required();
  sheet->add_option("--frames", sa->frames, "frame sets per recording")->capture_default_str();
  sheet->add_option("--width", sa->width, "thumbnail width")->capture_default_str();
  sheet->callback([sa]() {
    std::vector<fs::path> dirs(sa->recordings.begin(), sa->recordings.end());
    const cv::Mat img = sim::contact_sheet(dirs, sa->frames, sa->width);
    if (!cv::imwrite(sa->out, img)) throw InputError(sa->out + ": cannot write image");
    spdlog::info("wrote {} ({}x{})", sa->out, img.cols, img.rows);
  });

  auto ga = std::make_shared<GenerateArgs>();
  CLI::App* gen = sim->add_subcommand("generate", "write a randomized scenario");
  gen->add_option("--seed", ga->seed, "layout seed")->capture_default_str();
  gen->add_option("--kind", ga->kind, "indoor or outdoor")->capture_default_str();
  gen->add_option("--rig", ga->rig, "rig YAML the lot is scaled to")->required();
  gen->add_option("--out", ga->out, "output scenario YAML")->required();
  gen->callback([ga]() {
    const camera::Rig rig = camera::load_rig(ga->rig);
    // Record the rig relative to where the scenario goes, so render finds it.
    std::string rel =
        fs::absolute(ga->rig).lexically_proximate(fs::absolute(ga->out).parent_path()).string();
    const sim::Scenario s = sim::generate_scenario(ga->seed, ga->kind, rig, rel);
    sim::build_world(s);  // fail here, not at render time
    sim::save_scenario(s, ga->out);
    spdlog::info("wrote {} ({} bay rows, {} arrows)", ga->out, s.bay_rows.size(), s.arrows.size());
  });
}

}  // namespace valet::cli
