# The two commands of the README: `make demo` and `make test`. Each does its own set-up.
BUILD_DIR ?= build
MAKEFLAGS += --no-print-directory
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=
# Paths below the checkout hash as relative, so every clone shares the compiler cache.
export CCACHE_BASEDIR := $(CURDIR)

.PHONY: setup configure build test demo clean

setup:
	@bash scripts/setup.sh

configure: setup
	@cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=Release -DSEMVIS_BUILD_TESTS=ON \
	  -DSEMVIS_BUILD_BENCHMARKS=ON $(CMAKE_FLAGS) > $(BUILD_DIR).configure.log 2>&1 \
	  || (cat $(BUILD_DIR).configure.log; exit 1)

build: configure
	@cmake --build $(BUILD_DIR) -j $(JOBS)

test: build
	@cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS)
	@bash scripts/fuzz.sh

# The demo installs, configures and builds only what it runs (the CLI and the Python module):
# no test framework, benchmark, fuzzer or browser (`make test` adds them to the same build).
demo:
	@bash scripts/setup.sh --demo
	@cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=Release -DSEMVIS_BUILD_TESTS=OFF \
	  -DSEMVIS_BUILD_BENCHMARKS=OFF $(CMAKE_FLAGS) > $(BUILD_DIR).configure.log 2>&1 \
	  || (cat $(BUILD_DIR).configure.log; exit 1)
	@cmake --build $(BUILD_DIR) -j $(JOBS) --target semvis_demo_programs
	@bash scripts/demo.sh $(BUILD_DIR)

clean:
	rm -rf $(BUILD_DIR) $(BUILD_DIR).configure.log build-fuzz
