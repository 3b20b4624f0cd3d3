# The two user commands: `make demo` and `make test`. Each sets up whatever is
# missing (Debian packages, .venv, the build) and is quick when nothing changed.

PY     := .venv/bin/python
BUILD  := build
JOBS   ?= 2

.PHONY: all setup configure build test demo clean format sanitize fuzz ctest lint stress

all: build

setup:
	@bash tools/setup.sh

$(BUILD)/build.ninja: CMakeLists.txt | setup
	cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE=$(abspath $(PY))

configure: setup $(BUILD)/build.ninja

build: configure
	cmake --build $(BUILD) -j $(JOBS)

# Everything, each failure the first time (no ctest re-run), then a summary: the phases and their times,
# the tests run, the attempts repeated after a host stall the witness saw, the failures none explains, the
# skips with their reason (tools/run_tests.sh, tools/test_summary.py).
test: setup
	@JOBS=$(JOBS) FUZZ_SECONDS=$(FUZZ_SECONDS) bash tools/run_tests.sh

# Format and lint checks (fail on a diff): ruff check + ruff format --check on
# the Python, clang-format on the C++.
lint: setup
	bash tools/lint_python.sh
	bash tools/check_cpp_format.sh

# Every test of the Release build, once: a failure fails (a test over LCM measures a timing figure again
# only after a host stall its witness saw: tests/python/witnessed.py).
ctest: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

# The GoogleTests and the process tests over LCM with the engine and the plant built under
# AddressSanitizer + UndefinedBehaviorSanitizer (clang, with the libFuzzer targets), then under
# ThreadSanitizer (gcc), -O1 -g1; any report fails the run, the first time.
SAN_FLAGS = -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG" \
            "-DCMAKE_C_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG" -DRETHERM_BUILD_PYTHON=OFF \
            -DPython_EXECUTABLE=$(abspath $(PY)) -DRETHERM_PY_MODULE_DIR=$(abspath $(BUILD))/python
ASAN_ENV = RETHERM_SANITIZED=address ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 \
           UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
TSAN_ENV = RETHERM_SANITIZED=thread TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1
build-asan/build.ninja: CMakeLists.txt | setup
	CC=clang CXX=clang++ cmake -S . -B build-asan $(SAN_FLAGS) -DRETHERM_SANITIZE=address,undefined \
	  -DRETHERM_BUILD_FUZZ=ON > /dev/null
sanitize: build build-asan/build.ninja
	cmake --build build-asan -j $(JOBS)
	cd build-asan && $(ASAN_ENV) ctest -L "gtest|lcm" --output-on-failure -j $(JOBS)
	cmake -S . -B build-tsan $(SAN_FLAGS) -DRETHERM_SANITIZE=thread > /dev/null
	cmake --build build-tsan -j $(JOBS)
	cd build-tsan && $(TSAN_ENV) ctest -L "gtest|lcm" --output-on-failure -j $(JOBS)

# The libFuzzer targets (in the ASan + UBSan tree), a bounded run of each;
# `bash tools/fuzz.sh --seconds 600` for a longer one.
FUZZ_SECONDS ?= 20
fuzz: setup build-asan/build.ninja
	cmake --build build-asan -j $(JOBS) --target fuzz_engine_messages fuzz_config
	bash tools/fuzz.sh --seconds $(FUZZ_SECONDS)

# The suites over LCM (labels lcm and browser) N times in a row, no re-run; per suite how many runs it
# failed and whether a stall the witness saw explains each (build/stress/run-NN, tools/test_summary.py).
N ?= 20
stress: build
	@bash tools/stress.sh $(N)

# The portable wheel: scikit-build-core's wheel (build/<wheel tag>, the project's venv), repaired by auditwheel
# to a manylinux tag: dist/retherm-<version>-cp311-cp311-manylinux_*.whl (tools/build_wheel.sh).
.PHONY: wheel
wheel: setup
	bash tools/build_wheel.sh --out dist

demo: build
	$(PY) tools/demo.py

format:
	bash tools/format

clean:
	rm -rf $(BUILD) build-asan build-tsan build-fuzz
