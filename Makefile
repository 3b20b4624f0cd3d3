# The two user commands: `make demo` and `make test`. Each sets up whatever is
# missing (Debian packages, .venv, the build) and is quick when nothing changed.

PY     := .venv/bin/python
BUILD  := build
JOBS   ?= 2

.PHONY: all setup configure build test demo clean format

all: build

setup:
	@bash tools/setup.sh

$(BUILD)/build.ninja: CMakeLists.txt | setup
	cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE=$(abspath $(PY))

configure: setup $(BUILD)/build.ninja

build: configure
	cmake --build $(BUILD) -j $(JOBS)

test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

demo: build
	$(PY) tools/demo.py

format:
	bash tools/format

clean:
	rm -rf $(BUILD)
