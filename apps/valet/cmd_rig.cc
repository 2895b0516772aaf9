// `valet rig check`: load a rig and report what it holds, so a broken calibration is caught
// before anything runs on it.
#include <fmt/core.h>

#include <string>

#include "commands.h"
#include "valet/camera/rig.h"

namespace valet::cli {

void register_rig(CLI::App& app) {
  auto* rig_cmd = app.add_subcommand("rig", "rig files: check, import");
  rig_cmd->require_subcommand(1);

  register_rig_import(*rig_cmd);

  auto* check = rig_cmd->add_subcommand("check", "load a rig and print its cameras and vehicle");
  auto path = std::make_shared<std::string>();
  auto step = std::make_shared<int>(2);
  check->add_option("--rig", *path, "rig YAML file")->required();
  check->add_option("--step", *step, "pixel step of the round-trip grid")->check(CLI::Range(1, 64));
  check->callback([path, step]() {
    const camera::Rig rig = camera::load_rig(*path);
    fmt::print("rig {} ({})\n", rig.name, *path);
    if (!rig.description.empty()) fmt::print("  {}\n", rig.description);
    const auto& v = rig.vehicle;
    fmt::print("vehicle: {:.3f} m x {:.3f} m, wheelbase {:.3f} m, track {:.3f} m, overhangs "
               "{:.3f}/{:.3f} m, max steer {:.1f} deg\n",
               v.length, v.width, v.wheelbase, v.track, v.front_overhang, v.rear_overhang,
               v.max_steer * 180.0 / M_PI);
    fmt::print("minimum turning radius: {:.3f} m (rear-axle centre), {:.3f} m (outer front corner)\n",
               v.min_turning_radius(), v.outer_turning_radius());
    for (const auto& c : rig.cameras) {
      const double err = camera::worst_round_trip_error(*c.model, *step);
      const auto& t = c.T_vehicle_camera.translation();
      fmt::print("camera {:<6} {:<15} {}x{}  fov {:6.1f} deg  at ({:+.3f}, {:+.3f}, {:+.3f}) m  "
                 "worst round trip {:.2e} px{}\n",
                 c.name, c.model->model_name(), c.model->width(), c.model->height(),
                 c.model->fov_deg(), t.x(), t.y(), t.z(), err,
                 c.ground_homography ? "  (+ground homography)" : "");
    }
  });
}

}  // namespace valet::cli
