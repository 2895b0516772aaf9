valet_library(common
  SOURCES progress.cc log.cc
  DEPS spdlog::spdlog fmt::fmt)
