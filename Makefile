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

# Unit tests again under AddressSanitizer + UndefinedBehaviorSanitizer. ASAN_TESTS lists the test
# programs CI runs this way (the foundation modules and perception); `make test-asan ASAN_TESTS=all` runs every
# test that is not labelled slow.
ASAN_TESTS ?= common_test geometry_test camera_test rig_test io_test vehicle_link_test perception_test
test-asan: deps
	@cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVALET_SANITIZE=ON -DVALET_BENCH=OFF -DVALET_WERROR=$(WERROR) >/dev/null
ifeq ($(ASAN_TESTS),all)
	@cmake --build build-asan -j $(JOBS)
	@cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 ctest --output-on-failure -j $(JOBS) --timeout 1800 -LE slow
else
	@cmake --build build-asan -j $(JOBS) --target $(ASAN_TESTS)
	@set -e; for t in $(ASAN_TESTS); do \
	  exe=$$(find build-asan/src -name $$t -type f -perm -u+x | head -n 1); \
	  echo "asan: $$t"; \
	  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 $$exe --gtest_brief=1; \
	done
endif

# libFuzzer targets built with clang, each run for FUZZ_SECONDS from a seed corpus: the rig and
# scenario parsers, the ground-truth files (world.json, TUM), frames.csv, the serial protocol,
# and the binary LUT and map files.
FUZZ_SECONDS ?= 30
FUZZ_TARGETS = fuzz_rig fuzz_scenario fuzz_ground_truth fuzz_recording fuzz_protocol fuzz_binary_files fuzz_slot_labels
fuzz: deps
	@CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVALET_FUZZ=ON -DVALET_BENCH=OFF >/dev/null
	@cmake --build build-fuzz -j $(JOBS) --target $(FUZZ_TARGETS)
	@rm -rf build-fuzz/corpus && mkdir -p build-fuzz/corpus
	@for t in $(FUZZ_TARGETS); do mkdir -p build-fuzz/corpus/$$t; \
	  if [ -d fuzz/corpus/$${t#fuzz_} ]; then cp fuzz/corpus/$${t#fuzz_}/* build-fuzz/corpus/$$t/; fi; done
	@cp data/rigs/*.yaml build-fuzz/corpus/fuzz_rig/
	@cp scenarios/*.yaml build-fuzz/corpus/fuzz_scenario/
	@for t in $(FUZZ_TARGETS); do echo "fuzz: $$t, $(FUZZ_SECONDS) s"; \
	  if build-fuzz/fuzz/$$t -max_total_time=$(FUZZ_SECONDS) -max_len=16384 -dict=fuzz/valet.dict \
	      -print_final_stats=1 -artifact_prefix=build-fuzz/$$t- build-fuzz/corpus/$$t \
	      >build-fuzz/$$t.log 2>&1; then grep -E "number_of_executed_units" build-fuzz/$$t.log; \
	  else tail -n 40 build-fuzz/$$t.log; echo "fuzz: $$t failed, input in build-fuzz/$$t-*"; exit 1; fi; \
	done

bench: build
	@for b in $(BUILD_DIR)/bench/bench_*; do $$b --benchmark_min_time=0.2; done

format:
	@find src apps tests bench fuzz -name '*.h' -o -name '*.cc' | xargs clang-format -i

clean:
	@rm -rf $(BUILD_DIR) build-asan build-fuzz
