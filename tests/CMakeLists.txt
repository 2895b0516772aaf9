# Integration tests (unit tests live beside the code). They run the real `valet` binary.
valet_test(cli_test SOURCES cli_test.cc DEPS valet_common nlohmann_json::nlohmann_json)
target_compile_definitions(cli_test PRIVATE VALET_BINARY="$<TARGET_FILE:valet>")
add_dependencies(cli_test valet)
