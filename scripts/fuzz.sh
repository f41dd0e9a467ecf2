#!/usr/bin/env bash
# Builds the STL fuzzer with clang (libFuzzer + ASan + UBSan) in build-fuzz and runs it for
# ${SEMVIS_FUZZ_SECONDS:-60} seconds over a copy of fuzz/corpus/stl. Exits non-zero when it
# finds a crash; the crashing input is kept and its path printed.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEMVIS_FUZZ_BUILD_DIR:-$root/build-fuzz}"
seconds="${SEMVIS_FUZZ_SECONDS:-60}"
jobs="${SEMVIS_FUZZ_BUILD_JOBS:-$(nproc)}"

if ! command -v clang++ >/dev/null 2>&1; then
  echo "fuzz.sh: clang++ not found; the STL fuzzer needs clang (libFuzzer)" >&2
  exit 1
fi

echo "fuzz.sh: building stl_fuzzer in $build"
mkdir -p "$build"
CC=clang CXX=clang++ cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DSEMVIS_BUILD_FUZZERS=ON -DSEMVIS_BUILD_TESTS=OFF -DSEMVIS_BUILD_BENCHMARKS=OFF \
  > "$build/configure.log" 2>&1 || { cat "$build/configure.log"; exit 1; }
cmake --build "$build" -j "$jobs" --target stl_fuzzer

work="$(mktemp -d "${TMPDIR:-/tmp}/semvis_fuzz.XXXXXX")"
mkdir -p "$work/corpus" "$work/crashes"
cp "$root"/fuzz/corpus/stl/* "$work/corpus/"

echo "fuzz.sh: fuzzing ParseStl for ${seconds}s (corpus copy in $work/corpus)"
set +e
"$build/fuzz/stl_fuzzer" "$work/corpus" -max_total_time="$seconds" -max_len=4096 \
  -rss_limit_mb=1024 -timeout=10 -print_final_stats=1 -artifact_prefix="$work/crashes/" \
  > "$work/fuzz.log" 2>&1
status=$?
set -e

if [[ $status -ne 0 ]] || compgen -G "$work/crashes/*" > /dev/null; then
  tail -n 60 "$work/fuzz.log" >&2
  echo >&2
  echo "fuzz.sh: the STL fuzzer FAILED (exit $status). Inputs kept:" >&2
  for f in "$work"/crashes/*; do [[ -e "$f" ]] && echo "  $f" >&2; done
  echo "Reproduce: $build/fuzz/stl_fuzzer FILE" >&2
  echo "After the fix, keep it as a regression test (run by ctest mesh/stl):" >&2
  echo "  cp FILE $root/fuzz/regressions/stl/<short_name>.stl" >&2
  exit 1
fi
grep -E "^(stat::number_of_executed_units|stat::peak_rss_mb|#[0-9]+ +DONE)" "$work/fuzz.log" || true
echo "fuzz.sh: no crash in ${seconds}s"
rm -rf "$work"
