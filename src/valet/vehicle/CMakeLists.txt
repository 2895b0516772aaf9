valet_library(vehicle
  SOURCES command.cc
  DEPS valet_geometry)
