# The valet-parking job as one state machine over SLAM, perception and motion (docs/mission.md).
valet_library(mission
  SOURCES mission.cc camera_sources.cc
  DEPS valet_slam valet_surround valet_perception valet_motion valet_vehicle valet_camera
       valet_common opencv_core opencv_imgproc)

valet_test(mission_test
  SOURCES mission_test.cc
  DEPS valet_mission)
