// `valet avm`: surround views through look-up tables. One frame set from four image files, or
// every frame of a recording; the AVM bird's-eye view, the cubemap or a perspective view of one
// camera; tables built from the rig or loaded from / saved to a LUT file (docs/surround.md).
#include <fmt/core.h>

#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "commands.h"
#include "valet/camera/rig.h"
#include "valet/common/error.h"
#include "valet/common/progress.h"
#include "valet/io/recording.h"
#include "valet/surround/lut.h"
#include "valet/surround/views.h"

namespace valet::cli {
namespace {

namespace fs = std::filesystem;

struct AvmArgs {
  std::string rig, recording, out, lut;
  std::map<std::string, std::string> images;  // camera name → image file
  std::string view = "avm";
  std::string camera = "front";
  std::string ground = "auto";
  std::optional<double> ppm;
  std::string extent, center, size = "640x480";
  int face = 320;
  double fov = 90.0;
  double roi_strips = 0.0;
  bool gains = false;
  bool threads = false;
};

// "WxH" → (W, H), both positive.
std::pair<double, double> parse_pair(const std::string& s, char sep, const std::string& what) {
  const auto k = s.find(sep);
  try {
    if (k == std::string::npos) throw std::invalid_argument("no separator");
    std::size_t n1 = 0, n2 = 0;
    const double a = std::stod(s.substr(0, k), &n1), b = std::stod(s.substr(k + 1), &n2);
    if (n1 != k || n2 != s.size() - k - 1) throw std::invalid_argument("trailing text");
    return {a, b};
  } catch (const std::exception&) {
    throw InputError(fmt::format("{}: expected two numbers as A{}B, got '{}'", what, sep, s));
  }
}

surround::GroundMapping ground_mapping(const AvmArgs& a, const camera::Rig& rig) {
  if (a.ground == "rigid") return surround::GroundMapping::kRigidPose;
  bool all = true;
  for (const auto& n : camera::required_cameras()) {
    const auto* c = rig.find(n);
    all &= c && c->ground_homography.has_value();
  }
  if (a.ground == "homography") {
    if (!all) throw InputError("--ground homography: rig '" + rig.name + "' has no ground homographies");
    return surround::GroundMapping::kHomography;
  }
  return all ? surround::GroundMapping::kHomography : surround::GroundMapping::kRigidPose;
}

// What the command line asks for: the view's kind and description (to check a loaded table
// against) and how to build it.
struct ViewPlan {
  surround::ViewKind kind = surround::ViewKind::kAvm;
  std::string description;
  std::vector<cv::Rect> rois;
  std::function<surround::Lut()> build;
};

ViewPlan plan_view(const AvmArgs& a, const camera::Rig& rig) {
  ViewPlan p;
  if (a.view == "avm") {
    surround::AvmOptions opt;
    opt.geometry = surround::default_avm_geometry(rig);
    if (a.ppm) {
      if (!(*a.ppm > 0.0 && *a.ppm <= 1000.0)) throw InputError("--ppm: must be in (0, 1000]");
      opt.geometry.ppm = *a.ppm;
    }
    if (!a.extent.empty()) {
      const auto [w, h] = parse_pair(a.extent, 'x', "--extent");
      if (!(w > 0.0 && h > 0.0 && w <= 200.0 && h <= 200.0)) {
        throw InputError("--extent: width and height must be in (0, 200] m");
      }
      opt.geometry.extent_width = w;
      opt.geometry.extent_height = h;
    }
    if (!a.center.empty()) {
      const auto [x, y] = parse_pair(a.center, ',', "--center");
      opt.geometry.center = {x, y};
    }
    opt.mapping = ground_mapping(a, rig);
    for (const auto& n : camera::required_cameras()) opt.cameras.push_back(n);
    if (a.roi_strips > 0.0) {
      p.kind = surround::ViewKind::kRoi;
      p.rois = surround::side_strip_rois(rig, opt.geometry, a.roi_strips);
      p.build = [&rig, opt, rois = p.rois]() { return surround::build_roi_lut(rig, opt, rois); };
    } else {
      p.build = [&rig, opt]() { return surround::build_avm_lut(rig, opt); };
    }
    p.description = surround::describe_avm(opt, p.kind);
  } else if (a.view == "cubemap") {
    p.kind = surround::ViewKind::kCubemap;
    p.description = surround::describe_cubemap(a.camera, a.face);
    p.build = [&rig, a]() { return surround::build_cubemap_lut(rig, a.camera, a.face); };
  } else {
    const auto [w, h] = parse_pair(a.size, 'x', "--size");
    const auto view = surround::PerspectiveView::from_fov(int(w), int(h), a.fov);
    p.kind = surround::ViewKind::kPerspective;
    p.description = surround::describe_perspective(a.camera, view);
    p.build = [&rig, a, view]() { return surround::build_perspective_lut(rig, a.camera, view); };
  }
  return p;
}

// Loads --lut when the file exists (and checks it against the rig and the view asked for), else
// builds the table and saves it there.
surround::Lut get_lut(const AvmArgs& a, const camera::Rig& rig) {
  const ViewPlan plan = plan_view(a, rig);
  if (!a.lut.empty() && fs::exists(a.lut)) {
    surround::Lut lut = surround::Lut::load(a.lut);
    lut.check_rig(rig, a.lut);
    const auto& h = lut.header();
    if (h.kind != plan.kind || h.description != plan.description || h.rois != plan.rois) {
      throw InputError(fmt::format("{}: table holds '{}', not the '{}' asked for; use another "
                                   "--lut file or delete it",
                                   a.lut, h.description, plan.description));
    }
    std::fprintf(stderr, "valet avm: loaded %s (%s)\n", a.lut.c_str(), h.description.c_str());
    return lut;
  }
  surround::Lut lut = plan.build();
  if (!a.lut.empty()) {
    lut.save(a.lut);
    std::fprintf(stderr, "valet avm: saved %s (%s)\n", a.lut.c_str(),
                 lut.header().description.c_str());
  }
  return lut;
}

cv::Mat render(const surround::Lut& lut, const std::map<std::string, cv::Mat>& images,
               const AvmArgs& a, const std::string& what) {
  std::vector<cv::Mat> src;
  for (const auto& s : lut.header().sources) {
    const auto it = images.find(s.name);
    if (it == images.end() || it->second.empty()) {
      throw InputError(fmt::format("{}: no image for camera '{}'", what, s.name));
    }
    src.push_back(it->second);
  }
  lut.check_sources(src, what);
  surround::ApplyOptions opt;
  opt.parallel = a.threads;
  if (a.gains && src.size() > 1) opt.gains = surround::estimate_gains(lut, src);
  return lut.apply(src, opt);
}

void write_image(const fs::path& path, const cv::Mat& img) {
  bool ok = false;
  try {
    ok = cv::imwrite(path.string(), img);
  } catch (const cv::Exception&) {
    ok = false;
  }
  if (!ok) throw InputError(path.string() + ": cannot write image (check the folder and extension)");
}

void run(const AvmArgs& a) {
  if (a.recording.empty() && a.rig.empty()) throw InputError("--rig: required without --recording");
  std::optional<io::RecordingReader> rec;
  if (!a.recording.empty()) rec.emplace(a.recording);
  const camera::Rig rig = a.rig.empty() ? rec->rig() : camera::load_rig(a.rig);
  const surround::Lut lut = get_lut(a, rig);

  if (!rec) {
    std::map<std::string, cv::Mat> images;
    for (const auto& s : lut.header().sources) {
      const auto it = a.images.find(s.name);
      if (it == a.images.end() || it->second.empty()) {
        throw InputError(fmt::format("--{}: image file required for the {} view", s.name, a.view));
      }
      cv::Mat m = cv::imread(it->second, cv::IMREAD_COLOR);
      if (m.empty()) throw InputError(it->second + ": cannot read image");
      images[s.name] = m;
    }
    const cv::Mat out = render(lut, images, a, "frame");
    if (fs::path(a.out).has_parent_path()) fs::create_directories(fs::path(a.out).parent_path());
    write_image(a.out, out);
    std::fprintf(stderr, "valet avm: wrote %s (%dx%d)\n", a.out.c_str(), out.cols, out.rows);
    return;
  }

  fs::create_directories(a.out);
  Progress progress("avm", std::size_t(rec->frame_count()));
  for (int i = 0; i < rec->frame_count(); ++i) {
    const io::FrameSet fset = rec->frame(i);
    const std::string what = fmt::format("{}: frame {}", a.recording, fset.index);
    write_image(fs::path(a.out) / fmt::format("{:06d}.png", fset.index),
                render(lut, fset.images, a, what));
    progress.tick();
  }
  progress.done();
  std::fprintf(stderr, "valet avm: wrote %d frames to %s\n", rec->frame_count(), a.out.c_str());
}

}  // namespace

void register_avm(CLI::App& app) {
  auto a = std::make_shared<AvmArgs>();
  auto* cmd = app.add_subcommand(
      "avm", "surround views by look-up table: AVM bird's-eye view, cubemap, perspective");
  cmd->add_option("--rig", a->rig, "rig YAML file (default: the recording's rig.yaml)");
  for (const auto& n : camera::required_cameras()) {
    cmd->add_option_function<std::string>(
        "--" + n, [a, n](const std::string& v) { a->images[n] = v; }, n + " camera image file");
  }
  cmd->add_option("--recording", a->recording, "recording folder: render every frame");
  cmd->add_option("--out", a->out, "output image (one frame set) or folder (recording)")
      ->required();
  cmd->add_option("--view", a->view, "avm | cubemap | perspective")
      ->check(CLI::IsMember({"avm", "cubemap", "perspective"}))
      ->capture_default_str();
  cmd->add_option("--ppm", a->ppm, "AVM pixels per metre (default: the rig's default geometry)");
  cmd->add_option("--extent", a->extent, "AVM extent WxH in metres (width: lateral)");
  cmd->add_option("--center", a->center, "vehicle-frame point X,Y (m) at the AVM image centre");
  cmd->add_option("--ground", a->ground,
                  "AVM ground mapping: rigid | homography | auto (homography when the rig "
                  "keeps one for every camera)")
      ->check(CLI::IsMember({"auto", "rigid", "homography"}))
      ->capture_default_str();
  cmd->add_option("--roi-strips", a->roi_strips,
                  "only the side strips this many metres wide (an ROI table)");
  cmd->add_option("--camera", a->camera, "camera of the cubemap / perspective view")
      ->capture_default_str();
  cmd->add_option("--face", a->face, "cubemap face size, px")
      ->check(CLI::Range(8, 4096))
      ->capture_default_str();
  cmd->add_option("--fov", a->fov, "perspective horizontal field of view, degrees")
      ->capture_default_str();
  cmd->add_option("--size", a->size, "perspective image size WxH")->capture_default_str();
  cmd->add_option("--lut", a->lut, "table file: loaded when it exists, else built and saved");
  cmd->add_flag("--gains", a->gains, "per-camera gain compensation from the overlaps");
  cmd->add_flag("--threads", a->threads, "split the table over threads");
  cmd->callback([a]() { run(*a); });
}

}  // namespace valet::cli
