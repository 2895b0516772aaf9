valet_library(motion
  SOURCES path.cc reeds_shepp.cc collision.cc route_follower.cc arrow_driver.cc
          parking_routine.cc kinematic_vehicle.cc tracker.cc hybrid_astar.cc planner.cc
          closed_loop.cc
  DEPS valet_geometry valet_camera valet_vehicle Eigen3::Eigen)

valet_test(motion_test
  SOURCES reeds_shepp_test.cc motion_test.cc
  DEPS valet_motion)

# OMPL's Reeds-Shepp space, when installed, is an independent reference for our own words.
# Found by hand: Debian's omplConfig.cmake names Boost libraries that may not be installed.
find_library(VALET_OMPL_LIBRARY ompl)
find_path(VALET_OMPL_INCLUDE ompl/base/spaces/ReedsSheppStateSpace.h PATH_SUFFIXES ompl-1.5 ompl)
find_path(VALET_BOOST_INCLUDE boost/version.hpp)
if(VALET_OMPL_LIBRARY AND VALET_OMPL_INCLUDE AND VALET_BOOST_INCLUDE)
  valet_test(reeds_shepp_ompl_test
    SOURCES reeds_shepp_ompl_test.cc
    DEPS valet_motion ${VALET_OMPL_LIBRARY})
  target_include_directories(reeds_shepp_ompl_test SYSTEM PRIVATE ${VALET_OMPL_INCLUDE})
endif()
