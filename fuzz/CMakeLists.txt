# libFuzzer targets (clang only): `make fuzz` builds and runs them for a bounded time.
add_executable(fuzz_rig fuzz_rig.cc)
target_compile_options(fuzz_rig PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_options(fuzz_rig PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(fuzz_rig PRIVATE valet_camera)
