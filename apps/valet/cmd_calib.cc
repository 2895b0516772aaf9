// `valet rig import` (calibrations from other tools into a rig) and `valet calibrate intrinsics`
// (checkerboard calibration of one camera). The work lives in src/valet/calib/.
#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include <map>
#include <memory>
#include <optional>
#include <string>

#include "commands.h"
#include "valet/calib/import.h"
#include "valet/calib/intrinsics.h"
#include "valet/camera/rig.h"
#include "valet/common/error.h"

namespace valet::cli {
namespace {

struct ImportArgs {
  std::string format, dir, out, extrinsics, name;
  std::map<std::string, std::string> files;  // camera name -> file
};

void print_report(const calib::ImportReport& report, const std::string& out) {
  for (const auto& c : report.cameras) {
    std::string line = fmt::format("camera {:<6} from {}", c.name, c.source);
    if (c.ground_points > 0) {
      line += fmt::format(
          "  rigid pose vs homography over the cloth: median {:.2f} px, max {:.2f} "
          "px ({} points, 1 cm/px)",
          c.ground_median_px, c.ground_max_px, c.ground_points);
    }
    if (c.fit_max_angle_deg > 0) {
      line += fmt::format(
          "  Kannala-Brandt fit of the radial polynomial: rms {:.3f} px, max "
          "{:.3f} px up to {:.1f} deg",
          c.fit_rms_px, c.fit_max_px, c.fit_max_angle_deg);
    }
    if (c.file_inverse_max_px >= 0) {
      line += fmt::format(
          "  (the file's own inverse polynomial, not used, departs from the refit "
          "by up to {:.2f} px)",
          c.file_inverse_max_px);
    }
    fmt::print("{}\n", line);
  }
  for (const auto& n : report.notes) fmt::print("note: {}\n", n);
  fmt::print("wrote {}\n", out);
}

void run_import(const ImportArgs& a) {
  calib::ImportReport report;
  std::optional<camera::Rig> other;
  if (!a.extrinsics.empty()) other = camera::load_rig(a.extrinsics);
  std::map<std::string, std::filesystem::path> files;
  for (const auto& [name, f] : a.files) {
    if (!f.empty()) files[name] = f;
  }
  camera::Rig rig;
  if (a.format == "surround-sample") {
    if (a.dir.empty()) throw InputError("--dir: required for --format surround-sample");
    rig = calib::import_surround_sample(a.dir, &report);
  } else if (a.format == "ocam") {
    rig = calib::import_ocam_rig(files, other ? &*other : nullptr, &report);
  } else if (a.format == "woodscape") {
    rig = calib::import_woodscape_rig(files, other ? &*other : nullptr, &report);
  } else {
    throw InputError("--format: expected surround-sample, ocam or woodscape, got '" + a.format +
                     "'");
  }
  if (!a.name.empty()) rig.name = a.name;
  camera::save_rig(rig, a.out);
  // What we wrote must load: catches anything the rig format would reject.
  camera::load_rig(a.out);
  print_report(report, a.out);
}

struct CalibrateArgs {
  std::string images, board, model = "kb", out;
  double square = 0, max_fov = 0;
};

void run_calibrate(const CalibrateArgs& a) {
  const calib::Board board = calib::parse_board(a.board, a.square);
  const calib::IntrinsicModel model = calib::parse_intrinsic_model(a.model);
  const calib::ImageCalibration cal = calib::calibrate_images(a.images, board, model, a.max_fov);
  const auto& r = cal.result;
  for (std::size_t i = 0; i < r.view_sources.size(); ++i) {
    spdlog::debug("{}: rms {:.3f} px", r.view_sources[i], r.view_rms_px[i]);
  }
  calib::CameraFileInfo info;
  info.rms_px = r.rms_px;
  info.views = static_cast<int>(r.view_sources.size());
  info.board =
      fmt::format("{}x{} inner corners, {} m squares", board.cols, board.rows, board.square);
  calib::save_camera(*r.camera, a.out, info);
  fmt::print("{} calibration from {} of {} images: RMS reprojection error {:.3f} px\n",
             r.camera->model_name(), r.view_sources.size(), cal.used.size() + cal.skipped.size(),
             r.rms_px);
  if (!cal.skipped.empty()) fmt::print("  {} images without the whole board\n", cal.skipped.size());
  if (!r.rejected.empty()) fmt::print("  {} views dropped as outliers\n", r.rejected.size());
  for (const auto& [k, v] : r.camera->parameters()) fmt::print("  {} = {:.6g}\n", k, v);
  fmt::print("corners seen up to {:.1f} deg from the axis; model valid to {:.1f} deg full field\n",
             r.max_observed_angle_deg, r.camera->fov_deg());
  fmt::print("wrote {}\n", a.out);
}

}  // namespace

void register_rig_import(CLI::App& rig) {
  auto* cmd = rig.add_subcommand("import", "build a rig from another tool's calibration files");
  auto a = std::make_shared<ImportArgs>();
  cmd->add_option("--format", a->format, "surround-sample | ocam | woodscape")
      ->required()
      ->check(CLI::IsMember({"surround-sample", "ocam", "woodscape"}));
  cmd->add_option("--dir", a->dir, "surround-sample: folder with front/back/left/right.yaml");
  for (const char* name : {"front", "rear", "left", "right"}) {
    cmd->add_option(std::string("--") + name, a->files[name],
                    std::string("ocam / woodscape: the ") + name + " camera's file");
  }
  cmd->add_option("--extrinsics", a->extrinsics,
                  "rig whose camera poses (ocam) and vehicle geometry (ocam, woodscape) to use");
  cmd->add_option("--name", a->name, "name of the written rig");
  cmd->add_option("--out", a->out, "rig YAML to write")->required();
  cmd->callback([a]() { run_import(*a); });
}

void register_calibrate(CLI::App& app) {
  auto* cal = app.add_subcommand("calibrate", "camera calibration");
  cal->require_subcommand(1);
  auto* cmd = cal->add_subcommand("intrinsics", "intrinsic calibration from checkerboard images");
  auto a = std::make_shared<CalibrateArgs>();
  cmd->add_option("--images", a->images, "folder of checkerboard images")->required();
  cmd->add_option("--board", a->board, "inner corners COLSxROWS, e.g. 9x6")->required();
  cmd->add_option("--square", a->square, "square size, m")->required();
  cmd->add_option("--model", a->model, "kb (Kannala-Brandt) or ocam")
      ->check(CLI::IsMember({"kb", "kannala_brandt", "ocam"}))
      ->capture_default_str();
  cmd->add_option("--max-fov", a->max_fov, "full field of view to trust, deg (0: from the image)")
      ->check(CLI::Range(0.0, 360.0));
  cmd->add_option("--out", a->out, "camera YAML to write")->required();
  cmd->callback([a]() { run_calibrate(*a); });
}

}  // namespace valet::cli
