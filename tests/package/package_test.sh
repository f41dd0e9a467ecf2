#!/usr/bin/env bash
# The installed package is relocatable and componentised (issue 16, item 5):
#   1. install the build tree into a temporary prefix, then move the prefix elsewhere;
#   2. no exported CMake file names an absolute path (this machine's libraries, source or build);
#   3. no test helper header is installed;
#   4. a consumer asking for COMPONENTS lie camera configures with OpenCV, Ceres, CGAL and TIFF
#      made unfindable, builds, runs, and prints the pixel computed here by hand;
#   5. the whole package (no COMPONENTS) configures and links a program against semvis::semvis;
#   6. an unknown component is a clear configure error.
# Usage: package_test.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1
source=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "package_test: $*" >&2; exit 1; }

cmake --install "$build" --prefix "$work/installed" > "$work/install.log" 2>&1 \
  || { cat "$work/install.log"; fail "cmake --install failed"; }
mv "$work/installed" "$work/moved"
prefix="$work/moved"
config="$prefix/lib/cmake/semvis"
[[ -f "$config/semvisConfig.cmake" ]] || fail "no semvisConfig.cmake under $config"

if grep -nE "(/usr/|/opt/|$build|$source|$work/installed)" "$config"/*.cmake; then
  fail "an exported CMake file names an absolute path (above)"
fi
if find "$prefix/include" -name '*test_util*' | grep .; then
  fail "test helper headers are installed (above)"
fi

cmake -S "$source/tests/package/consumer" -B "$work/consumer" -Dsemvis_DIR="$config" \
  -DCMAKE_DISABLE_FIND_PACKAGE_OpenCV=ON -DCMAKE_DISABLE_FIND_PACKAGE_Ceres=ON \
  -DCMAKE_DISABLE_FIND_PACKAGE_CGAL=ON -DCMAKE_DISABLE_FIND_PACKAGE_TIFF=ON \
  > "$work/configure.log" 2>&1 || { cat "$work/configure.log"; fail "the consumer did not configure"; }
cmake --build "$work/consumer" > "$work/build.log" 2>&1 \
  || { cat "$work/build.log"; fail "the consumer did not build"; }
pixel=$("$work/consumer/consumer")
# By hand: R = Rz(0.1), t = V(w) v; the point (0.05, 0, 0) in the camera frame is R p + t.
expected=$(/usr/bin/python3 - <<'PY'
import numpy as np
v = np.array([0.01, -0.02, 0.5]); th = 0.1
w = np.array([0, 0, th]); W = np.array([[0, -th, 0], [th, 0, 0], [0, 0, 0]])
R = np.eye(3) + np.sin(th) / th * W + (1 - np.cos(th)) / th**2 * W @ W
V = np.eye(3) + (1 - np.cos(th)) / th**2 * W + (th - np.sin(th)) / th**3 * W @ W
p = R @ np.array([0.05, 0, 0]) + V @ v
print("%.6f %.6f" % (1000 * p[0] / p[2] + 320, 1000 * p[1] / p[2] + 240))
PY
)
[[ "$pixel" == "$expected" ]] || fail "the consumer printed '$pixel', expected '$expected'"

mkdir -p "$work/whole"
cat > "$work/whole/CMakeLists.txt" <<'CM'
cmake_minimum_required(VERSION 3.25)
project(whole LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(semvis CONFIG REQUIRED)
add_executable(whole main.cc)
target_link_libraries(whole PRIVATE semvis::semvis)
CM
cat > "$work/whole/main.cc" <<'CC'
#include "semvis/sfm/measurement_matrix.h"
#include "semvis/track/tracker.h"
int main() { return 0; }
CC
cmake -S "$work/whole" -B "$work/whole/b" -Dsemvis_DIR="$config" > "$work/whole.log" 2>&1 \
  && cmake --build "$work/whole/b" >> "$work/whole.log" 2>&1 && "$work/whole/b/whole" \
  || { cat "$work/whole.log"; fail "a consumer of the whole package did not configure, build or run"; }

mkdir -p "$work/unknown"
cat > "$work/unknown/CMakeLists.txt" <<'CM'
cmake_minimum_required(VERSION 3.25)
project(unknown LANGUAGES CXX)
find_package(semvis CONFIG REQUIRED COMPONENTS lie warp_drive)
CM
if cmake -S "$work/unknown" -B "$work/unknown/b" -Dsemvis_DIR="$config" > "$work/unknown.log" 2>&1; then
  fail "an unknown component configured"
fi
grep -q "semvis has no component 'warp_drive'" "$work/unknown.log" \
  || { cat "$work/unknown.log"; fail "the unknown component's message does not name it"; }
echo "package_test: relocated install at $prefix: consumer of lie+camera printed $pixel"
