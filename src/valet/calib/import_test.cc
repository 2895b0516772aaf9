#include "valet/calib/import.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <regex>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "valet/common/error.h"

namespace fs = std::filesystem;
using valet::InputError;
using namespace valet;

namespace {

const fs::path kSample = fs::path(VALET_SHARED_DIR) / "data/surround-view-sample";

fs::path temp_dir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("valet_calib_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Expects `f` to throw InputError whose message contains every one of `parts`.
template <typename F>
void expect_input_error(F f, const std::vector<std::string>& parts) {
  try {
    f();
    ADD_FAILURE() << "no InputError thrown";
  } catch (const InputError& e) {
    for (const auto& p : parts) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos)
          << "message '" << e.what() << "' lacks '" << p << "'";
    }
  }
}

Eigen::Vector3d axis_in_vehicle(const camera::RigCamera& c) {
  return c.T_vehicle_camera.rotation().col(2);
}

}  // namespace

// ---- surround sample ------------------------------------------------------------------------

TEST(SurroundSample, PosesArePlausibleAndReproduceTheHomographies) {
  calib::ImportReport report;
  const camera::Rig rig = calib::import_surround_sample(kSample, &report);
  ASSERT_EQ(rig.cameras.size(), 4u);
  ASSERT_EQ(report.cameras.size(), 4u);
  const auto& v = rig.vehicle;
  const double front = v.wheelbase + v.front_overhang, rear = -v.rear_overhang;
  for (const auto& c : rig.cameras) {
    const Eigen::Vector3d t = c.T_vehicle_camera.translation();
    const Eigen::Vector3d z = axis_in_vehicle(c);
    SCOPED_TRACE(c.name);
    EXPECT_GT(t.z(), 0.3);
    EXPECT_LT(t.z(), 2.0);
    EXPECT_LT(z.z(), -0.1) << "every camera looks down";
    // Near the car's edges (the rectangle from the layout, with 0.6 m slack).
    EXPECT_GT(t.x(), rear - 0.6);
    EXPECT_LT(t.x(), front + 0.6);
    EXPECT_LT(std::abs(t.y()), 0.5 * v.width + 0.6);
    if (c.name == "front") {
      EXPECT_GT(t.x(), front - 0.8);
      EXPECT_GT(z.x(), 0.3);
    } else if (c.name == "rear") {
      EXPECT_LT(t.x(), rear + 0.8);
      EXPECT_LT(z.x(), -0.3);
    } else if (c.name == "left") {
      EXPECT_GT(t.y(), 0.5 * v.width - 0.6);
      EXPECT_GT(z.y(), 0.3);
    } else {
      EXPECT_LT(t.y(), -0.5 * v.width + 0.6);
      EXPECT_LT(z.y(), -0.3);
    }
    // The image is upright: the camera's x axis points to its right, the horizon stays level.
    EXPECT_LT(std::abs(c.T_vehicle_camera.rotation().col(0).z()), 0.2);
    EXPECT_LT(c.T_vehicle_camera.rotation().col(1).z(), -0.3) << "image down is world down";
    ASSERT_TRUE(c.ground_homography.has_value());
  }
  for (const auto& r : report.cameras) {
    SCOPED_TRACE(r.name);
    // The README: about 1 px median and 2-4 px at worst (we measure 0.8-1.6 and 2.3-5.3 px over
    // the whole cloth in each camera's part, the worst beside the car's rear corners).
    EXPECT_GT(r.ground_points, 1000);
    EXPECT_LT(r.ground_median_px, 2.0);
    EXPECT_LT(r.ground_max_px, 6.0);
    std::printf(
        "surround-sample %-5s rigid vs homography: median %.2f px, max %.2f px (%d points)\n",
        r.name.c_str(), r.ground_median_px, r.ground_max_px, r.ground_points);
  }
}

TEST(SurroundSample, GroundHomographyAgreesWithRigidPose) {
  const camera::Rig rig = calib::import_surround_sample(kSample);
  for (const auto& c : rig.cameras) {
    SCOPED_TRACE(c.name);
    const geometry::SE3 T_cv = c.T_vehicle_camera.inverse();
    const Eigen::Matrix3d& G = *c.ground_homography;
    // A ground point 1.5 m out from the camera's side of the car.
    const Eigen::Vector3d axis = axis_in_vehicle(c);
    const Eigen::Vector2d dir = axis.head<2>().normalized();
    const Eigen::Vector2d g = c.T_vehicle_camera.translation().head<2>() + 1.5 * dir;
    const Eigen::Vector3d rigid = T_cv * Eigen::Vector3d(g.x(), g.y(), 0);
    const Eigen::Vector3d homog = G * g.homogeneous();
    EXPECT_GT(homog.z(), 0);
    Eigen::Vector2d p_rigid, p_homog;
    ASSERT_TRUE(c.model->project(rigid, &p_rigid));
    ASSERT_TRUE(c.model->project(homog, &p_homog));
    EXPECT_LT((p_rigid - p_homog).norm(), 3.0);
    EXPECT_LT((rigid - homog).norm() / rigid.norm(), 0.05) << "G is scaled to read as metres";
  }
}

TEST(SurroundSample, SavedRigMatchesTheShippedFileAndLoads) {
  const camera::Rig rig = calib::import_surround_sample(kSample);
  const fs::path d = temp_dir("save");
  camera::save_rig(rig, d / "rig.yaml");
  const camera::Rig back = camera::load_rig(d / "rig.yaml");
  ASSERT_EQ(back.cameras.size(), 4u);
  for (const auto& c : rig.cameras) {
    const auto& b = back.camera(c.name);
    EXPECT_LT((b.T_vehicle_camera.translation() - c.T_vehicle_camera.translation()).norm(), 1e-9);
    ASSERT_TRUE(b.ground_homography.has_value());
    EXPECT_LT((*b.ground_homography - *c.ground_homography).norm(), 1e-9);
  }
  const fs::path shipped = fs::path(VALET_SOURCE_DIR) / "data/rigs/surround-sample.yaml";
  if (fs::exists(shipped)) {
    const camera::Rig s = camera::load_rig(shipped);
    for (const auto& c : rig.cameras) {
      EXPECT_LT((s.camera(c.name).T_vehicle_camera.translation() - c.T_vehicle_camera.translation())
                    .norm(),
                1e-6)
          << "data/rigs/surround-sample.yaml is stale: re-run valet rig import";
    }
  }
  fs::remove_all(d);
}

TEST(SurroundSample, BadInputsNameTheFileAndField) {
  expect_input_error([] { calib::import_surround_sample("/nonexistent/valet/dir"); },
                     {"/nonexistent/valet/dir"});
  const fs::path d = temp_dir("bad_sample");
  for (const char* f : {"front.yaml", "back.yaml", "left.yaml", "right.yaml"}) {
    fs::copy_file(kSample / f, d / f);
    fs::permissions(d / f, fs::perms::owner_read | fs::perms::owner_write);
  }
  fs::remove(d / "left.yaml");
  expect_input_error([&] { calib::import_surround_sample(d); }, {"left.yaml", "no such file"});

  const std::string left = slurp(kSample / "left.yaml");
  write(d / "left.yaml", std::regex_replace(left, std::regex("project_matrix"), "projectmatrix"));
  expect_input_error([&] { calib::import_surround_sample(d); }, {"left.yaml", "project_matrix"});

  write(d / "left.yaml",
        std::regex_replace(left, std::regex("rows: 4\n   cols: 1"), "rows: 2\n   cols: 1"));
  expect_input_error([&] { calib::import_surround_sample(d); }, {"left.yaml", "dist_coeffs"});

  // A homography that maps the ground upside down (rows flipped) is no camera above the ground.
  const std::string flipped = std::regex_replace(
      left, std::regex("data: \\[ -1\\.5134401274988541e\\+01"), "data: [ 1.5134401274988541e+01");
  ASSERT_NE(flipped, left);
  write(d / "left.yaml", flipped);
  expect_input_error([&] { calib::import_surround_sample(d); }, {"left.yaml", "project_matrix"});

  write(d / "left.yaml", "%YAML:1.0\n---\ncamera_matrix: [ garbage\n");
  expect_input_error([&] { calib::import_surround_sample(d); }, {"left.yaml"});
  fs::remove_all(d);
}

// ---- OCamCalib ------------------------------------------------------------------------------

namespace {

// OCamCalib's own conventions, written from its documentation: sensor (x, y) with x along rows,
// (row - xc, col - yc) = [[c, d], [e, 1]] (x, y); 3-D point (x, y, f(ρ)), z away from the scene.
struct ReferenceOCam {
  calib::OCamCalibFile f;

  double poly(double rho) const {
    double s = 0, p = 1;
    for (double a : f.poly) {
      s += a * p;
      p *= rho;
    }
    return s;
  }
  // Pixel (u = column, v = row) -> Valet bearing (x right, y down, z forward).
  Eigen::Vector3d cam2world(const Eigen::Vector2d& uv) const {
    const double row = uv.y() - f.xc, col = uv.x() - f.yc;
    const double det = f.c - f.d * f.e;
    const double x = (row - f.d * col) / det, y = (-f.e * row + f.c * col) / det;
    const double z = poly(std::hypot(x, y));
    return Eigen::Vector3d(y, x, -z).normalized();
  }
  // Valet bearing -> pixel by solving f(ρ) against the ray's slope (no inverse polynomial).
  Eigen::Vector2d world2cam(const Eigen::Vector3d& b) const {
    const double x = b.y(), y = b.x(), z = -b.z();  // OCamCalib's frame
    const double n = std::hypot(x, y);
    // Smallest ρ > 0 with n f(ρ) - z ρ = 0 (bisection on a bracket found by stepping).
    auto g = [&](double rho) { return n * poly(rho) - z * rho; };
    double lo = 0, hi = 0;
    for (double r = 1; r < 5000; r += 1) {
      if (g(r) * g(lo) <= 0) {
        hi = r;
        break;
      }
      lo = r;
    }
    for (int i = 0; i < 100; ++i) {
      const double m = 0.5 * (lo + hi);
      (g(m) * g(lo) <= 0 ? hi : lo) = m;
    }
    const double rho = 0.5 * (lo + hi);
    const double sx = x / n * rho, sy = y / n * rho;
    return Eigen::Vector2d(f.e * sx + sy + f.yc, f.c * sx + f.d * sy + f.xc);
  }
};

calib::OCamCalibFile sample_ocam_file() {
  calib::OCamCalibFile f;
  f.poly = {-1.85e2, 0.0, 1.9e-3, -2.4e-6, 1.1e-8};
  f.inv_poly = {260.1, 140.7, -10.6, 20.9, 9.4};  // not used by the import (refitted)
  f.xc = 241.3;                                   // row
  f.yc = 322.7;                                   // column
  f.c = 1.0004;
  f.d = 0.0012;
  f.e = -0.0009;
  f.height = 480;
  f.width = 640;
  return f;
}

}  // namespace

TEST(OCamCalib, RoundTripMatchesTheToolboxConventions) {
  const calib::OCamCalibFile truth = sample_ocam_file();
  const fs::path d = temp_dir("ocam");
  write(d / "calib_results.txt", calib::ocamcalib_to_text(truth));
  const calib::OCamCalibFile f = calib::read_ocamcalib(d / "calib_results.txt");
  EXPECT_EQ(f.width, 640);
  EXPECT_EQ(f.height, 480);
  EXPECT_NEAR(f.xc, truth.xc, 1e-9);
  EXPECT_NEAR(f.yc, truth.yc, 1e-9);
  const auto cam = calib::ocam_camera(f);
  EXPECT_NEAR(cam->params().cx, truth.yc, 1e-9);
  EXPECT_NEAR(cam->params().cy, truth.xc, 1e-9);
  EXPECT_GT(cam->fov_deg(), 170);
  const ReferenceOCam ref{truth};

  double worst_unproject = 0, worst_project = 0;
  for (int v = 10; v < 480; v += 37) {
    for (int u = 10; u < 640; u += 41) {
      const Eigen::Vector2d px(u, v);
      Eigen::Vector3d b;
      if (!cam->unproject(px, &b)) continue;
      worst_unproject = std::max(worst_unproject, (b - ref.cam2world(px)).norm());
      Eigen::Vector2d back;
      ASSERT_TRUE(cam->project(ref.cam2world(px), &back));
      worst_project = std::max(worst_project, (back - ref.world2cam(ref.cam2world(px))).norm());
      EXPECT_LT((ref.world2cam(ref.cam2world(px)) - px).norm(), 1e-6);
    }
  }
  EXPECT_LT(worst_unproject, 1e-9);
  EXPECT_LT(worst_project, 1e-3);

  // Export and re-import keep the model.
  write(d / "again.txt", calib::ocamcalib_to_text(calib::ocamcalib_of(*cam)));
  const auto again = calib::ocam_camera(calib::read_ocamcalib(d / "again.txt"));
  Eigen::Vector2d p1, p2;
  const Eigen::Vector3d b = Eigen::Vector3d(0.7, -0.4, 0.3).normalized();
  ASSERT_TRUE(cam->project(b, &p1));
  ASSERT_TRUE(again->project(b, &p2));
  EXPECT_LT((p1 - p2).norm(), 1e-6);
  fs::remove_all(d);
}

TEST(OCamCalib, OneBasedCentreOfOlderFilesIsShifted) {
  std::string text = calib::ocamcalib_to_text(sample_ocam_file());
  text = std::regex_replace(text, std::regex(", starting from 0 \\(C convention\\)"), "");
  const calib::OCamCalibFile f = calib::parse_ocamcalib(text, "old.txt");
  EXPECT_NEAR(f.xc, sample_ocam_file().xc - 1, 1e-9);
  EXPECT_NEAR(f.yc, sample_ocam_file().yc - 1, 1e-9);
}

TEST(OCamCalib, RigWithAndWithoutExtrinsics) {
  const fs::path d = temp_dir("ocam_rig");
  std::map<std::string, fs::path> files;
  for (const auto& n : camera::required_cameras()) {
    files[n] = d / (n + ".txt");
    write(files[n], calib::ocamcalib_to_text(sample_ocam_file()));
  }
  calib::ImportReport report;
  const camera::Rig nominal = calib::import_ocam_rig(files, nullptr, &report);
  EXPECT_FALSE(report.notes.empty());
  // The sample's made-up inverse polynomial is flagged; a consistent one (as ocamcalib_of
  // writes) agrees with the refit.
  ASSERT_EQ(report.cameras.size(), 4u);
  EXPECT_GT(report.cameras[0].file_inverse_max_px, 5.0);
  write(files["front"],
        calib::ocamcalib_to_text(calib::ocamcalib_of(*calib::ocam_camera(sample_ocam_file()))));
  calib::ImportReport report2;
  calib::import_ocam_rig(files, nullptr, &report2);
  EXPECT_EQ(report2.cameras[0].name, "front");
  EXPECT_LT(report2.cameras[0].file_inverse_max_px, 0.05);
  std::printf("ocam file inverse polynomial vs refit: made-up %.1f px, consistent %.4f px\n",
              report.cameras[0].file_inverse_max_px, report2.cameras[0].file_inverse_max_px);
  EXPECT_GT(axis_in_vehicle(nominal.camera("front")).x(), 0.5);
  EXPECT_GT(axis_in_vehicle(nominal.camera("left")).y(), 0.3);
  const camera::Rig sample = calib::import_surround_sample(kSample);
  const camera::Rig rig = calib::import_ocam_rig(files, &sample);
  EXPECT_LT((rig.camera("rear").T_vehicle_camera.translation() -
             sample.camera("rear").T_vehicle_camera.translation())
                .norm(),
            1e-12);
  // The rig is valid: it saves and loads.
  camera::save_rig(rig, d / "rig.yaml");
  EXPECT_EQ(camera::load_rig(d / "rig.yaml").camera("front").model->model_name(), "ocam");
  files.erase("left");
  expect_input_error([&] { calib::import_ocam_rig(files, nullptr); }, {"left"});
  fs::remove_all(d);
}

TEST(OCamCalib, BadInputsNameTheFileAndField) {
  expect_input_error([] { calib::read_ocamcalib("/nonexistent/calib_results.txt"); },
                     {"/nonexistent/calib_results.txt"});
  const std::string good = calib::ocamcalib_to_text(sample_ocam_file());
  expect_input_error(
      [&] {
        calib::parse_ocamcalib(std::regex_replace(good, std::regex("-1.85"), "-1.x5"), "a.txt");
      },
      {"a.txt", "poly"});
  expect_input_error(
      [&] {
        calib::parse_ocamcalib(std::regex_replace(good, std::regex("\n5 "), "\n6 "), "b.txt");
      },
      {"b.txt", "poly", "length"});
  expect_input_error([&] { calib::parse_ocamcalib(good.substr(0, good.find("#affine")), "c.txt"); },
                     {"c.txt", "affine", "missing"});
  expect_input_error(
      [&] {
        calib::parse_ocamcalib(std::regex_replace(good, std::regex("480 640"), "480 nan"), "d.txt");
      },
      {"d.txt", "size"});
}

// ---- WoodScape ------------------------------------------------------------------------------

namespace {

// The public WoodScape sample's front camera (scripts/calibration/front.json), numbers only.
const char* kWoodScapeFront = R"({
  "extrinsic": {"quaternion": [0.5941767906169857, -0.5878843193897473, 0.3873184109007999,
                               -0.3890121040340926],
                "translation": [3.7484, 0.0, 0.6601699999999999]},
  "intrinsic": {"aspect_ratio": 1.0, "cx_offset": 3.942, "cy_offset": -3.093, "height": 966.0,
                "k1": 339.749, "k2": -31.988, "k3": 48.275, "k4": -7.201,
                "model": "radial_poly", "poly_order": 4, "width": 1280.0},
  "name": "FV"
})";

// WoodScape's documented projection of a camera-frame point.
Eigen::Vector2d woodscape_project(const calib::WoodScapeCalib& w, const Eigen::Vector3d& p) {
  const double chi = p.head<2>().norm();
  const double theta = std::atan2(chi, p.z());
  const double rho = theta * (w.k[0] + theta * (w.k[1] + theta * (w.k[2] + theta * w.k[3])));
  const double up = chi > 0 ? rho * p.x() / chi : 0, vp = chi > 0 ? rho * p.y() / chi : 0;
  return {up + w.cx_offset + w.width / 2.0 - 0.5,
          vp * w.aspect_ratio + w.cy_offset + w.height / 2.0 - 0.5};
}

}  // namespace

TEST(WoodScape, FittedKannalaBrandtReproducesTheRadialPolynomial) {
  const calib::WoodScapeCalib w = calib::parse_woodscape(kWoodScapeFront, "front.json");
  EXPECT_EQ(w.name, "FV");
  EXPECT_EQ(w.width, 1280);
  calib::CameraImportReport r;
  const auto cam = calib::woodscape_to_kb(w, &r);
  std::printf("woodscape FV: Kannala-Brandt fit rms %.4f px, max %.4f px over 0..%.1f deg\n",
              r.fit_rms_px, r.fit_max_px, r.fit_max_angle_deg);
  EXPECT_LT(r.fit_max_px, 0.5);
  EXPECT_GT(r.fit_max_angle_deg, 90);
  double worst = 0;
  for (double th_deg = 0; th_deg <= r.fit_max_angle_deg - 0.5; th_deg += 5) {
    for (double az = 0; az < 2 * M_PI; az += 0.7) {
      const double th = th_deg * M_PI / 180;
      const Eigen::Vector3d p(std::sin(th) * std::cos(az), std::sin(th) * std::sin(az),
                              std::cos(th));
      Eigen::Vector2d px;
      cam->project(p, &px);
      worst = std::max(worst, (px - woodscape_project(w, p)).norm());
    }
  }
  EXPECT_LT(worst, r.fit_max_px + 1e-6);
  // Extrinsics: camera→vehicle, the front camera at the bumper looking forward and down.
  const Eigen::Vector3d z = w.T_vehicle_camera.rotation().col(2);
  EXPECT_NEAR(w.T_vehicle_camera.translation().x(), 3.7484, 1e-9);
  EXPECT_GT(z.x(), 0.7);
  EXPECT_LT(z.z(), 0.0);
  EXPECT_LT(w.T_vehicle_camera.rotation().col(1).z(), -0.5) << "image down is world down";
}

TEST(WoodScape, RigAndBadInputs) {
  const fs::path d = temp_dir("woodscape");
  std::map<std::string, fs::path> files;
  for (const auto& n : camera::required_cameras()) {
    files[n] = d / (n + ".json");
    write(files[n], kWoodScapeFront);
  }
  calib::ImportReport report;
  const camera::Rig rig = calib::import_woodscape_rig(files, nullptr, &report);
  ASSERT_EQ(report.cameras.size(), 4u);
  camera::save_rig(rig, d / "rig.yaml");
  EXPECT_EQ(camera::load_rig(d / "rig.yaml").cameras.size(), 4u);

  const std::string good = kWoodScapeFront;
  expect_input_error([&] { calib::read_woodscape(d / "missing.json"); }, {"missing.json"});
  expect_input_error(
      [&] {
        calib::parse_woodscape(std::regex_replace(good, std::regex("\"k3\": 48.275, "), ""),
                               "f.json");
      },
      {"f.json", "intrinsic.k3", "missing"});
  expect_input_error(
      [&] {
        calib::parse_woodscape(std::regex_replace(good, std::regex("339.749"), "\"abc\""),
                               "g.json");
      },
      {"g.json", "intrinsic.k1"});
  expect_input_error(
      [&] {
        calib::parse_woodscape(std::regex_replace(good, std::regex("3.7484, "), ""), "h.json");
      },
      {"h.json", "extrinsic.translation"});
  expect_input_error([&] { calib::parse_woodscape("{ not json", "i.json"); }, {"i.json", "JSON"});
  expect_input_error(
      [&] {
        calib::parse_woodscape(std::regex_replace(good, std::regex("radial_poly"), "mei"),
                               "j.json");
      },
      {"j.json", "intrinsic.model"});
  fs::remove_all(d);
}

// End to end against the sample's own result: the bird's-eye view built through each camera's
// ground_homography and fisheye model must look like reference-birdview.png, and the rigid pose
// nearly so. Compared on the cloth in each camera's exclusive part (no blending there).
TEST(SurroundSample, BirdsEyeViewMatchesTheReferenceImage) {
  const camera::Rig rig = calib::import_surround_sample(kSample);
  const calib::SurroundSampleLayout layout;
  const Eigen::Matrix3d M_inv = layout.vehicle_to_bev().inverse();
  cv::Mat ref = cv::imread((kSample / "reference-birdview.png").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(ref.empty());
  const double scale = ref.cols / 1200.0;  // the reference is shrunk to 480 x 640
  const std::pair<const char*, const char*> cams[] = {
      {"front", "front.png"}, {"rear", "back.png"}, {"left", "left.png"}, {"right", "right.png"}};
  for (const auto& [name, file] : cams) {
    SCOPED_TRACE(name);
    const cv::Mat img = cv::imread((kSample / file).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(img.empty());
    const auto& cam = rig.camera(name);
    const geometry::SE3 T_cv = cam.T_vehicle_camera.inverse();
    // Exclusive regions: front/rear between the side strips, sides between front and rear, all
    // off the bare ground around the car (the cloth's hole spans about x 488..725, y 512..1100).
    double u0 = 500, u1 = 700, v0 = 300, v1 = 505;
    if (std::string(name) == "rear") v0 = 1110, v1 = 1300;
    if (std::string(name) == "left") u0 = 300, u1 = 480, v0 = 560, v1 = 1040;
    if (std::string(name) == "right") u0 = 735, u1 = 900, v0 = 560, v1 = 1040;
    std::vector<double> r, h, g, disp;
    const Eigen::Matrix3d G_inv = cam.ground_homography->inverse();
    for (double v = v0; v < v1; v += 2) {
      for (double u = u0; u < u1; u += 2) {
        const Eigen::Vector2d ground = (M_inv * Eigen::Vector3d(u, v, 1)).hnormalized();
        // Rigid vs homography displacement (reference px), as the import measures it.
        const Eigen::Vector3d seen = T_cv * Eigen::Vector3d(ground.x(), ground.y(), 0);
        const Eigen::Vector2d back = (G_inv * seen).hnormalized();
        disp.push_back(layout.px_per_m * (back - ground).norm());
        Eigen::Vector2d ph, pr;
        if (!cam.model->project(*cam.ground_homography * ground.homogeneous(), &ph)) continue;
        if (!cam.model->project(T_cv * Eigen::Vector3d(ground.x(), ground.y(), 0), &pr)) continue;
        cv::Mat px;
        cv::getRectSubPix(img, cv::Size(1, 1), cv::Point2f(ph.x(), ph.y()), px);
        h.push_back(px.at<uint8_t>(0, 0));
        cv::getRectSubPix(img, cv::Size(1, 1), cv::Point2f(pr.x(), pr.y()), px);
        g.push_back(px.at<uint8_t>(0, 0));
        cv::getRectSubPix(ref, cv::Size(1, 1), cv::Point2f(u * scale, v * scale), px);
        r.push_back(px.at<uint8_t>(0, 0));
      }
    }
    ASSERT_GT(r.size(), 5000u);
    const auto corr = [](const std::vector<double>& a, const std::vector<double>& b) {
      double ma = 0, mb = 0;
      for (std::size_t i = 0; i < a.size(); ++i) ma += a[i] / a.size(), mb += b[i] / b.size();
      double sab = 0, saa = 0, sbb = 0;
      for (std::size_t i = 0; i < a.size(); ++i) {
        sab += (a[i] - ma) * (b[i] - mb);
        saa += (a[i] - ma) * (a[i] - ma);
        sbb += (b[i] - mb) * (b[i] - mb);
      }
      return sab / std::sqrt(saa * sbb);
    };
    const double c_h = corr(h, r), c_g = corr(g, r);
    std::sort(disp.begin(), disp.end());
    std::printf(
        "surround-sample %-5s exclusive part: rigid vs homography median %.2f px, max %.2f "
        "px\n",
        name, disp[disp.size() / 2], disp.back());
    EXPECT_LT(disp.back(), 6.0);
    std::printf(
        "surround-sample %-5s bird's-eye vs reference image: correlation %.3f through the "
        "homography, %.3f through the rigid pose\n",
        name, c_h, c_g);
    EXPECT_GT(c_h, 0.9);
    EXPECT_GT(c_g, 0.88);
  }
}
