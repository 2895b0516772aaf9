# Integration tests (unit tests live beside the code). They run the real `valet` binary.
valet_test(cli_test SOURCES cli_test.cc DEPS valet_common)
target_compile_definitions(cli_test PRIVATE VALET_BINARY="$<TARGET_FILE:valet>")
add_dependencies(cli_test valet)
