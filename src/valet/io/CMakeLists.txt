valet_library(io
  SOURCES recording.cc
  DEPS valet_camera valet_common nlohmann_json::nlohmann_json fmt::fmt opencv_core opencv_imgcodecs)


valet_test(io_test
  SOURCES io_test.cc
  DEPS valet_io)
