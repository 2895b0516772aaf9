find_package(TBB REQUIRED)

valet_library(sim
  SOURCES scenario.cc world.cc floor.cc renderer.cc sim_vehicle.cc simulation.cc generate.cc
          camera_stream.cc
  DEPS valet_io valet_vehicle valet_camera valet_geometry valet_common yaml-cpp TBB::tbb
       opencv_core opencv_imgproc opencv_imgcodecs)


valet_test(sim_test
  SOURCES scenario_test.cc render_test.cc vehicle_test.cc camera_stream_test.cc
  DEPS valet_sim)
