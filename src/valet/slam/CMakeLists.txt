# OpenGV (Debian's libopengv-dev): relative and absolute pose on bearing vectors.
find_path(OPENGV_INCLUDE_DIR opengv/types.hpp)
find_library(OPENGV_LIBRARY NAMES opengv)
if(NOT OPENGV_INCLUDE_DIR OR NOT OPENGV_LIBRARY)
  message(FATAL_ERROR "slam: OpenGV not found (apt-get install libopengv-dev)")
endif()

valet_library(slam
  SOURCES image_geometry.cc features.cc place_recognition.cc map.cc solvers.cc optimizer.cc
          matcher.cc system.cc trajectory_eval.cc synthetic.cc map_io.cc scale.cc outputs.cc
  DEPS valet_geometry valet_camera valet_common opencv_core opencv_imgproc opencv_features2d
       Ceres::ceres Eigen3::Eigen nlohmann_json::nlohmann_json ${OPENGV_LIBRARY})
target_include_directories(valet_slam SYSTEM PRIVATE ${OPENGV_INCLUDE_DIR})

valet_test(slam_test
  SOURCES slam_test.cc
  DEPS valet_slam)

valet_test(slam_system_test
  SOURCES system_test.cc
  DEPS valet_slam)

valet_test(slam_map_io_test
  SOURCES map_io_test.cc
  DEPS valet_slam)

if(TARGET valet_surround)
  valet_test(slam_cubemap_test
    SOURCES cubemap_consistency_test.cc
    DEPS valet_slam valet_surround)
endif()

# A short rendered recording of the outdoor lot through the whole pipeline (about 30 s). The
# simulator and recording modules are added after this one; CMake resolves them at generation.
valet_test(slam_outdoor_test
  SOURCES outdoor_test.cc
  DEPS valet_slam valet_surround valet_sim valet_io)
