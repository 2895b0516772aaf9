valet_library(perception
  SOURCES line_filter.cc lines.cc slots.cc templates.cc slot_eval.cc slot_tracker.cc arrows.cc scale_line.cc
          perturb.cc
  DEPS valet_geometry valet_common opencv_core opencv_imgproc opencv_imgcodecs
       nlohmann_json::nlohmann_json fmt::fmt Eigen3::Eigen)

valet_test(perception_test
  SOURCES line_filter_test.cc slots_test.cc slot_tracker_test.cc arrows_test.cc ps2_test.cc
          perturb_test.cc
  DEPS valet_perception opencv_imgcodecs)

# The held-out set script refuses a set it does not have (it ran set 1 instead until the
# seventeenth session).
add_test(NAME EvalHeldout.UnknownSetIsAnError
         COMMAND ${CMAKE_COMMAND} -E env SET=99 bash ${CMAKE_CURRENT_SOURCE_DIR}/eval_heldout.sh
                 ${CMAKE_CURRENT_BINARY_DIR}/heldout-unknown-set)
set_tests_properties(EvalHeldout.UnknownSetIsAnError PROPERTIES
                     PASS_REGULAR_EXPRESSION "SET=99: no such set" TIMEOUT 30)
