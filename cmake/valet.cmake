# valet_library(NAME SOURCES ... DEPS ...): one CMake library per module, target valet_<NAME>.
function(valet_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_library(valet_${name} STATIC ${ARG_SOURCES})
  target_include_directories(valet_${name} PUBLIC ${VALET_SOURCE_DIR}/src)
  target_link_libraries(valet_${name} PUBLIC ${ARG_DEPS})
  target_compile_options(valet_${name} PRIVATE ${VALET_WARNINGS})
endfunction()

# valet_test(NAME [SLOW] SOURCES ... DEPS ...): a GoogleTest executable registered with ctest.
# SLOW labels its tests "slow": they run in `make test` but not again under the sanitizers.
function(valet_test name)
  cmake_parse_arguments(ARG "SLOW" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_compile_options(${name} PRIVATE ${VALET_WARNINGS})
  target_compile_definitions(${name} PRIVATE VALET_SOURCE_DIR="${VALET_SOURCE_DIR}"
                                             VALET_SHARED_DIR="${VALET_SHARED_DIR}")
  if(ARG_SLOW)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 LABELS slow)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  endif()
endfunction()
