# libFuzzer targets (clang only): `make fuzz` builds and runs them for a bounded time, each from
# a seed corpus (fuzz/corpus/<name>/ and the shipped files the Makefile copies in).
function(valet_fuzz NAME)
  add_executable(${NAME} ${NAME}.cc)
  target_compile_options(${NAME} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${NAME} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${NAME} PRIVATE ${ARGN})
endfunction()

valet_fuzz(fuzz_rig valet_camera)
valet_fuzz(fuzz_scenario valet_sim)
valet_fuzz(fuzz_ground_truth valet_io)
valet_fuzz(fuzz_protocol valet_vehicle)
valet_fuzz(fuzz_binary_files valet_surround valet_slam)
valet_fuzz(fuzz_recording valet_io)
valet_fuzz(fuzz_slot_labels valet_perception)
target_compile_definitions(fuzz_recording PRIVATE VALET_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
