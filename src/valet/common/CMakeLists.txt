valet_library(common
  SOURCES progress.cc log.cc
  DEPS spdlog::spdlog fmt::fmt)

valet_test(common_test
  SOURCES progress_test.cc
  DEPS valet_common)
