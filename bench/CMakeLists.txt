# Google Benchmark targets, one executable per module: add_executable(bench_<m> bench_<m>.cc),
# link it with the module and benchmark::benchmark, and give it VALET_SOURCE_DIR for data.
add_executable(bench_sim bench_sim.cc)
target_link_libraries(bench_sim PRIVATE valet_sim benchmark::benchmark)
target_compile_definitions(bench_sim PRIVATE VALET_SOURCE_DIR="${VALET_SOURCE_DIR}")

add_executable(bench_surround bench_surround.cc)
target_link_libraries(bench_surround PRIVATE valet_surround opencv_calib3d benchmark::benchmark)
target_compile_options(bench_surround PRIVATE ${VALET_WARNINGS})
target_compile_definitions(bench_surround PRIVATE VALET_SOURCE_DIR="${VALET_SOURCE_DIR}")

add_executable(bench_slam bench_slam.cc)
target_link_libraries(bench_slam PRIVATE valet_slam benchmark::benchmark)
target_compile_options(bench_slam PRIVATE ${VALET_WARNINGS})
target_compile_definitions(bench_slam PRIVATE VALET_SOURCE_DIR="${VALET_SOURCE_DIR}")

add_executable(bench_perception bench_perception.cc)
target_link_libraries(bench_perception PRIVATE valet_perception opencv_imgcodecs benchmark::benchmark)
target_compile_options(bench_perception PRIVATE ${VALET_WARNINGS})
target_compile_definitions(bench_perception PRIVATE VALET_SOURCE_DIR="${VALET_SOURCE_DIR}"
                                                    VALET_SHARED_DIR="${VALET_SHARED_DIR}")

add_executable(bench_motion bench_motion.cc)
target_link_libraries(bench_motion PRIVATE valet_motion benchmark::benchmark)
target_compile_options(bench_motion PRIVATE ${VALET_WARNINGS})
target_compile_definitions(bench_motion PRIVATE VALET_SOURCE_DIR="${VALET_SOURCE_DIR}")
