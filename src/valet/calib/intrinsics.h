#pragma once
// Intrinsic calibration from checkerboard images (docs/calibration.md): corner detection, a
// model-independent linear initialisation (Scaramuzza's, from the radial constraint), then a
// Ceres bundle adjustment of the intrinsics and every board pose, for Kannala-Brandt or OCam.
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "valet/camera/camera_model.h"
#include "valet/geometry/se3.h"

namespace valet::calib {

// A checkerboard by its INNER corners (OpenCV's pattern size): a board of 10 x 7 squares has
// 9 x 6 inner corners. Board frame: origin at the first inner corner, x along a row of `cols`
// corners, y along the `rows`, z into the board; square in metres.
struct Board {
  int cols = 0, rows = 0;
  double square = 0;
  std::vector<Eigen::Vector3d> points() const;  // row-major, the order detect_board returns
};

// "COLSxROWS" (e.g. "9x6"); throws InputError naming --board.
Board parse_board(const std::string& spec, double square);

// Inner corners of the board in an 8-bit image (grey or BGR), in Board::points() order, refined
// to sub-pixel accuracy; nullopt when the whole board is not found.
std::optional<std::vector<Eigen::Vector2d>> detect_board(const cv::Mat& image, const Board& board);

enum class IntrinsicModel { kKannalaBrandt, kOCam };
// "kb" | "kannala_brandt" | "ocam"; throws InputError naming --model.
IntrinsicModel parse_intrinsic_model(const std::string& name);

struct BoardView {
  std::string source;                    // image file, for messages
  std::vector<Eigen::Vector2d> corners;  // Board::points() order
};

struct CalibrationResult {
  std::shared_ptr<camera::CameraModel> camera;
  double rms_px = 0;                          // over all corners of the kept views
  std::vector<std::string> view_sources;      // the kept views, in input order
  std::vector<double> view_rms_px;            // per kept view
  std::vector<geometry::SE3> T_camera_board;  // per kept view
  std::vector<std::string> rejected;          // views dropped as outliers
  double max_observed_angle_deg = 0;          // largest angle from the axis any corner was seen at
};

// Calibrates from at least 3 views. max_fov_deg 0: Kannala-Brandt up to the image corners (or
// where its polynomial folds), OCam the model's default bounds. Views whose RMS error exceeds
// max(1 px, 5x the median) (a misdetected board) are dropped once and the calibration rerun,
// as long as two thirds of the views remain. Throws InputError when the views cannot be
// calibrated (too few, degenerate).
CalibrationResult calibrate_intrinsics(const std::vector<BoardView>& views, const Board& board,
                                       int width, int height, IntrinsicModel model,
                                       double max_fov_deg = 0);

// The command's work: every image in `dir` (png, jpg, jpeg, bmp, tif, tiff), corners detected
// with a progress bar, images without a full board skipped with a warning.
struct ImageCalibration {
  CalibrationResult result;
  std::vector<std::string> used;     // images where the whole board was found
  std::vector<std::string> skipped;  // the others
};
ImageCalibration calibrate_images(const std::filesystem::path& dir, const Board& board,
                                  IntrinsicModel model, double max_fov_deg = 0);

// A single-camera YAML file: `format: valet-camera`, `version: 1`, then model, width, height,
// max_fov_deg and intrinsics exactly as one camera of a rig file (docs/calibration.md), plus an
// optional informational `calibration` block (rms_px, views, board).
struct CameraFileInfo {
  double rms_px = -1;  // < 0: not written
  int views = 0;
  std::string board;
};
std::string camera_to_yaml(const camera::CameraModel& cam, const CameraFileInfo& info = {});
void save_camera(const camera::CameraModel& cam, const std::filesystem::path& path,
                 const CameraFileInfo& info = {});
std::unique_ptr<camera::CameraModel> load_camera(const std::filesystem::path& path);

}  // namespace valet::calib
