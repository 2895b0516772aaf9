find_package(TBB REQUIRED)

valet_library(surround
  SOURCES lut.cc views.cc ground_odometry.cc visibility.cc
  DEPS valet_camera valet_geometry valet_common opencv_core opencv_imgproc opencv_video TBB::tbb
       Eigen3::Eigen)

valet_test(surround_test
  SOURCES surround_test.cc
  DEPS valet_surround opencv_imgcodecs opencv_calib3d)

valet_test(surround_sample_test
  SOURCES sample_test.cc
  DEPS valet_surround opencv_imgcodecs opencv_calib3d)

valet_test(ground_odometry_test
  SOURCES ground_odometry_test.cc
  DEPS valet_surround)
