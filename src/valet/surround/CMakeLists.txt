find_package(TBB REQUIRED)

valet_library(surround
  SOURCES lut.cc views.cc visibility.cc
  DEPS valet_camera valet_common opencv_core opencv_imgproc TBB::tbb Eigen3::Eigen)

valet_test(surround_test
  SOURCES surround_test.cc
  DEPS valet_surround opencv_imgcodecs opencv_calib3d)

valet_test(surround_sample_test
  SOURCES sample_test.cc
  DEPS valet_surround opencv_imgcodecs opencv_calib3d)
