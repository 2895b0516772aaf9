valet_library(camera
  SOURCES camera_model.cc models.cc factory.cc rig.cc
  DEPS valet_geometry valet_common opencv_core opencv_imgproc opencv_calib3d yaml-cpp Eigen3::Eigen)

valet_test(camera_test
  SOURCES camera_test.cc
  DEPS valet_camera opencv_calib3d)

valet_test(rig_test
  SOURCES rig_test.cc
  DEPS valet_camera)
