#!/usr/bin/env bash
# Installs every Debian 12 package semvis needs to build, test and run its demo
# (`setup.sh --demo`: only what the demo needs).
# Idempotent: installs only what is missing, says what it installs, and uses sudo only
# when not already root.
set -euo pipefail

# What `make demo` needs: the build, the CLI's libraries, the Python module and its figures.
packages=(
  build-essential cmake ccache pkg-config git
  libeigen3-dev nlohmann-json3-dev libcli11-dev
  libtiff-dev libpng-dev libjpeg-dev libopencv-dev libceres-dev libcgal-dev
  pybind11-dev python3-dev python3-numpy python3-matplotlib
  libcpp-httplib-dev libssl-dev zlib1g-dev libbrotli-dev  # semvis serve (src/semvis/serve; the headers need these)
  libjs-three  # the viewer page's 3D view (web/)
)
# What `make test` needs besides: the unit tests and benchmarks, the fuzzers, pytest, the
# pollen3d baseline, and the browser test of the viewer page.
test_packages=(
  libgtest-dev libgmock-dev libbenchmark-dev
  clang libclang-rt-14-dev
  python3-pytest
  python3-opencv  # bench/pollen3d_baseline.py (affine rectification + SGBM, issue 17)
  nodejs chromium  # the viewer page's browser test (tests/web)
)
case "${1:-}" in
  --demo) ;;
  "") packages+=("${test_packages[@]}") ;;
  *) echo "setup: unknown argument '$1' (use --demo for the demo's packages only)" >&2; exit 2 ;;
esac

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
# Debian's npm, unless a nodejs that bundles its own (NodeSource's, which conflicts with it) is there.
[[ "${1:-}" == --demo ]] || command -v npm > /dev/null || missing+=(npm)

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} Debian packages present"
  exit 0
fi

sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "setup: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  sudo_cmd=(sudo)
fi
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "setup: done"
