valet_library(geometry
  SOURCES se3.cc sim3.cc fit.cc
  DEPS Eigen3::Eigen)

valet_test(geometry_test
  SOURCES geometry_test.cc
  DEPS valet_geometry)
