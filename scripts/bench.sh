#!/usr/bin/env bash
# Runs every Google Benchmark target of a Release build, one thread, and prints the tables.
# usage: scripts/bench.sh [BUILD_DIR] [FILTER]   (BUILD_DIR defaults to build)
set -euo pipefail
build=${1:-build}
filter=${2:-.}
found=0
for b in $(find "$build/src" -type f -name 'bench_*' -perm -u+x | sort); do
  found=1
  echo "== $(basename "$b") =="
  "$b" --benchmark_filter="$filter" --benchmark_min_time=0.3 2>&1 | grep -v '^\*\*\*'
done
[ "$found" = 1 ] || { echo "bench.sh: no bench_* executables under $build/src (build first)" >&2; exit 2; }
