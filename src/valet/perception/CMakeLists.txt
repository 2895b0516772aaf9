valet_library(perception
  SOURCES line_filter.cc lines.cc slots.cc templates.cc slot_eval.cc slot_tracker.cc arrows.cc scale_line.cc
          perturb.cc
  DEPS valet_geometry valet_common opencv_core opencv_imgproc opencv_imgcodecs
       nlohmann_json::nlohmann_json fmt::fmt Eigen3::Eigen)

valet_test(perception_test
  SOURCES line_filter_test.cc slots_test.cc slot_tracker_test.cc arrows_test.cc ps2_test.cc
          perturb_test.cc
  DEPS valet_perception opencv_imgcodecs)
