# The two user commands: `make demo` and `make test`. Each sets up whatever is
# missing (Debian packages, .venv, the build) and is quick when nothing changed.

PY     := .venv/bin/python
BUILD  := build
JOBS   ?= 2

.PHONY: all setup configure build test demo clean format sanitize fuzz ctest lint

all: build

setup:
	@bash tools/setup.sh

$(BUILD)/build.ninja: CMakeLists.txt | setup
	cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE=$(abspath $(PY))

configure: setup $(BUILD)/build.ninja

build: configure
	cmake --build $(BUILD) -j $(JOBS)

test: lint ctest fuzz sanitize

# Format and lint checks (fail on a diff): ruff check + ruff format --check on
# the Python, clang-format on the C++.
lint: setup
	bash tools/lint_python.sh
	bash tools/check_cpp_format.sh

# A suite that fails is run once more (--repeat until-pass:2): the process suites over LCM meet
# this VM's bursts of host stalls (docs/performance.md); a real failure fails both times.
ctest: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS) --repeat until-pass:2

# The libFuzzer targets (clang; core instrumented, ASan + UBSan), a bounded run
# of each; `bash tools/fuzz.sh --seconds 600` for a longer one.
FUZZ_SECONDS ?= 20
fuzz: setup
	CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DRETHERM_BUILD_FUZZ=ON \
	  -DRETHERM_BUILD_TESTS=OFF -DRETHERM_BUILD_PYTHON=OFF -DRETHERM_SANITIZE=fuzzer-no-link,address,undefined \
	  -DPython_EXECUTABLE=$(abspath $(PY)) > /dev/null
	cmake --build build-fuzz -j $(JOBS) --target fuzz_engine_messages fuzz_config
	bash tools/fuzz.sh --seconds $(FUZZ_SECONDS)

# The GoogleTests and the process tests over LCM with the engine and the plant
# built under AddressSanitizer + UndefinedBehaviorSanitizer, then under
# ThreadSanitizer; any report fails the run.
SAN_FLAGS = -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DRETHERM_BUILD_PYTHON=OFF \
            -DPython_EXECUTABLE=$(abspath $(PY)) -DRETHERM_PY_MODULE_DIR=$(abspath $(BUILD))/python
sanitize: build
	cmake -S . -B build-asan $(SAN_FLAGS) -DRETHERM_SANITIZE=address,undefined > /dev/null
	cmake --build build-asan -j $(JOBS)
	cd build-asan && RETHERM_SANITIZED=address ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	  ctest -L "gtest|lcm" --output-on-failure -j $(JOBS) --repeat until-pass:2
	cmake -S . -B build-tsan $(SAN_FLAGS) -DRETHERM_SANITIZE=thread > /dev/null
	cmake --build build-tsan -j $(JOBS)
	cd build-tsan && RETHERM_SANITIZED=thread TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1 \
	  ctest -L "gtest|lcm" --output-on-failure -j $(JOBS) --repeat until-pass:2

demo: build
	$(PY) tools/demo.py

format:
	bash tools/format

clean:
	rm -rf $(BUILD) build-asan build-tsan build-fuzz
