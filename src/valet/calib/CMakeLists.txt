valet_library(calib
  SOURCES import.cc surround_sample.cc intrinsics.cc
  DEPS valet_camera valet_geometry valet_common opencv_core opencv_imgproc opencv_imgcodecs
       opencv_calib3d Ceres::ceres nlohmann_json::nlohmann_json yaml-cpp fmt::fmt spdlog::spdlog)

valet_test(calib_import_test
  SOURCES import_test.cc
  DEPS valet_calib)

valet_test(calib_intrinsics_test
  SOURCES intrinsics_test.cc
  DEPS valet_calib)
