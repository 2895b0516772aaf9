# The `valet` command: apps only wire modules together.
add_executable(valet main.cc cmd_motion.cc cmd_rig.cc cmd_avm.cc cmd_calib.cc cmd_sim.cc cmd_detect.cc eval_common.cc cmd_slam.cc avm_source.cc cmd_mission.cc cmd_odometry.cc)
target_link_libraries(valet PRIVATE valet_mission valet_slam valet_motion valet_camera valet_sim valet_io valet_calib valet_perception valet_surround valet_common CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(valet PRIVATE ${VALET_WARNINGS})
set_target_properties(valet PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_compile_definitions(valet PRIVATE VALET_VERSION="${PROJECT_VERSION}")
