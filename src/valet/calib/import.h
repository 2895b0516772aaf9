#pragma once
// Importing calibrations made by other tools into a valet rig (docs/calibration.md):
//   - the surround-view-system-introduction sample: per-camera OpenCV FileStorage YAML with a
//     cv::fisheye intrinsic calibration and a bird's-eye homography;
//   - OCamCalib (Scaramuzza's toolbox) calib_results.txt files;
//   - WoodScape-style JSON calibration files.
// Every reader throws valet::InputError("<file>: <field>: <problem>") on bad input.
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "valet/camera/models.h"
#include "valet/camera/rig.h"
#include "valet/geometry/se3.h"

namespace valet::calib {

// What an import measured per camera, for the command to print.
struct CameraImportReport {
  std::string name;
  std::string source;
  // surround-sample: how far the rigid pose's bird's-eye view departs from the homography's,
  // over the calibration cloth, in pixels of the 1 cm/px reference bird's-eye image.
  int ground_points = 0;
  double ground_median_px = 0;
  double ground_max_px = 0;
  // woodscape: how well the supported model reproduces the file's radial polynomial (image px).
  double fit_rms_px = 0;
  double fit_max_px = 0;
  double fit_max_angle_deg = 0;  // the polynomial was fitted over [0, this]
  // ocam: worst disagreement (px) of the file's own inverse polynomial with the refitted one,
  // over the model's field of view (< 0: not measured). Large values mean a loose file fit.
  double file_inverse_max_px = -1;
};

struct ImportReport {
  std::vector<CameraImportReport> cameras;
  std::vector<std::string> notes;  // assumptions the user should know about
};

// ---- (a) surround-view sample ---------------------------------------------------------------

// The sample's bird's-eye layout and the vehicle placement assumed for it (see calibration.md).
struct SurroundSampleLayout {
  int bev_width = 1200, bev_height = 1600;  // reference bird's-eye image, 1 cm per pixel
  double px_per_m = 100.0;
  // Car rectangle in the reference image (pixels): x 500..700, y 550..1050, front at the top.
  double car_left = 500, car_right = 700, car_top = 550, car_bottom = 1050;
  // Assumed: the rear axle is this far ahead of the rectangle's rear edge (not in the README).
  double rear_overhang = 1.0;
  double wheelbase = 2.9;
  double track = 1.65;
  double max_steer_deg = 33.0;
  // The calibration cloth (6 m x 10 m around the car) in reference pixels.
  double cloth_left = 300, cloth_right = 900, cloth_top = 300, cloth_bottom = 1300;

  // Reference bird's-eye pixel (u, v, 1) of a vehicle-frame ground point (x, y, 1), metres.
  Eigen::Matrix3d vehicle_to_bev() const;
};

// Reads front/back/left/right.yaml in `dir` and builds the rig "surround-sample". Cameras get the
// file's cv::fisheye intrinsics (Kannala-Brandt), a rigid pose fitted to the homography over the
// cloth, and the composed ground homography itself (RigCamera::ground_homography): it maps a
// vehicle-frame ground point (x, y, 1) in metres to a 3-vector that is, up to a positive scale,
// the camera-frame position of that point as the homography sees it (scaled to agree with the
// rigid pose, so ≈ metres); project that vector with the camera model to get its pixel.
camera::Rig import_surround_sample(const std::filesystem::path& dir, ImportReport* report = nullptr,
                                   const SurroundSampleLayout& layout = {});

// ---- (b) OCamCalib ------------------------------------------------------------------------

// calib_results.txt as written by the toolbox, in its own conventions: xc is the ROW of the
// centre and yc its COLUMN; the affine matrix maps sensor (x, y) with x along the rows:
// (row - xc, col - yc) = [[c, d], [e, 1]] (x, y); poly: f(ρ) = a0 + a1 ρ + ...; inv_poly: ρ(θ)
// with θ = atan(z / ‖(x, y)‖) in its frame where points in front of the lens have z < 0.
struct OCamCalibFile {
  std::vector<double> poly;
  std::vector<double> inv_poly;
  double xc = 0, yc = 0;
  double c = 1, d = 0, e = 0;
  int height = 0, width = 0;
};

OCamCalibFile read_ocamcalib(const std::filesystem::path& path);
// `source` names the text in error messages.
OCamCalibFile parse_ocamcalib(const std::string& text, const std::string& source);
std::string ocamcalib_to_text(const OCamCalibFile& f);

// The OCamCamera of a file (max_fov_deg 0: the model's default bounds, see models.h).
std::unique_ptr<camera::OCamCamera> ocam_camera(const OCamCalibFile& f, double max_fov_deg = 0);
// And back (for exporting and tests).
OCamCalibFile ocamcalib_of(const camera::OCamCamera& cam);

// One file per camera name (front, rear, left, right). Extrinsics and vehicle come from
// `extrinsics` when given, else nominal placeholder poses for a generic car (reported as a note).
camera::Rig import_ocam_rig(const std::map<std::string, std::filesystem::path>& files,
                            const camera::Rig* extrinsics, ImportReport* report = nullptr);

// ---- (c) WoodScape JSON ------------------------------------------------------------------

// A WoodScape calibration file: camera→vehicle pose in ISO 8855 (quaternion x, y, z, w), OpenCV
// camera frame, radial polynomial ρ(θ) = k1 θ + k2 θ² + k3 θ³ + k4 θ⁴ (pixels), principal point
// at (width / 2 - 0.5 + cx_offset, height / 2 - 0.5 + cy_offset), v' scaled by aspect_ratio.
struct WoodScapeCalib {
  std::string name;
  geometry::SE3 T_vehicle_camera;
  int width = 0, height = 0;
  double cx_offset = 0, cy_offset = 0, aspect_ratio = 1;
  double k[4] = {0, 0, 0, 0};
};

WoodScapeCalib read_woodscape(const std::filesystem::path& path);
WoodScapeCalib parse_woodscape(const std::string& json_text, const std::string& source);

// Fits Kannala-Brandt to the radial polynomial up to the angle reaching the farthest image
// corner (or where ρ(θ) stops increasing). Fills the fit figures of `report` when given.
std::unique_ptr<camera::KannalaBrandtCamera> woodscape_to_kb(const WoodScapeCalib& w,
                                                             CameraImportReport* report = nullptr);

// One file per camera name. Vehicle geometry from `vehicle` when given, else an assumed car.
camera::Rig import_woodscape_rig(const std::map<std::string, std::filesystem::path>& files,
                                 const camera::Rig* vehicle, ImportReport* report = nullptr);

// ---- shared helpers -----------------------------------------------------------------------

// The nominal vehicle assumed when a format carries none (documented in calibration.md).
camera::VehicleGeometry assumed_vehicle();

}  // namespace valet::calib
