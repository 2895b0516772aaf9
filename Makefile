# Valet: the two commands of the quick start are `make demo` and `make test`.
BUILD_DIR ?= build
JOBS ?= $(shell nproc)
WERROR ?= $(if $(CI),ON,OFF)
CMAKE_FLAGS ?=

.PHONY: all deps configure build demo test test-asan fuzz bench format clean

all: build

deps:
	@bash scripts/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD_DIR) -G Ninja -DCMAKE_BUILD_TYPE=Release -DVALET_WERROR=$(WERROR) $(CMAKE_FLAGS) >/dev/null

build: configure
	@cmake --build $(BUILD_DIR) -j $(JOBS)

demo: build
	@VALET=$(BUILD_DIR)/valet bash scripts/demo.sh out/demo

test: build
	@cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS) --timeout 900

# The unit and integration tests again under AddressSanitizer + UndefinedBehaviorSanitizer.
test-asan: deps
	@cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVALET_SANITIZE=ON -DVALET_BENCH=OFF -DVALET_WERROR=$(WERROR) >/dev/null
	@cmake --build build-asan -j $(JOBS)
	@cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 ctest --output-on-failure -j $(JOBS) --timeout 1800 -LE slow

# libFuzzer targets built with clang, each run for a bounded time.
fuzz: deps
	@CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVALET_FUZZ=ON -DVALET_BENCH=OFF >/dev/null
	@cmake --build build-fuzz -j $(JOBS) --target fuzz_rig
	@mkdir -p build-fuzz/corpus-rig && cp data/rigs/*.yaml build-fuzz/corpus-rig/
	@build-fuzz/fuzz/fuzz_rig -max_total_time=60 -max_len=8192 build-fuzz/corpus-rig

bench: build
	@for b in $(BUILD_DIR)/bench/bench_*; do $$b --benchmark_min_time=0.2; done

format:
	@find src apps tests bench fuzz -name '*.h' -o -name '*.cc' | xargs clang-format -i

clean:
	@rm -rf $(BUILD_DIR) build-asan build-fuzz
