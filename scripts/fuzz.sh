#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ with clang (ASan + UBSan) in build-fuzz, replays every
# input kept in fuzz/regressions/<target>/, then fuzzes each target over a copy of its seed
# corpus fuzz/corpus/<target>/ with -rss_limit_mb=1024 and -timeout=10.
#
#   scripts/fuzz.sh                    every target for 12 s (what `make test` runs, ~2.7 min)
#   scripts/fuzz.sh --all              every target for 600 s (the campaign, ~110 min)
#   scripts/fuzz.sh --target ply       one target (default 12 s)
#   scripts/fuzz.sh --seconds N        seconds per target, with any of the above
#   scripts/fuzz.sh --replay           build and replay the regressions only
#
# Prints one line per target (inputs run, coverage, features, peak RSS) and exits 1 when a
# target crashed, leaked, hung, went over the memory limit or failed a regression; the
# crashing inputs are kept and their paths printed. SEMVIS_FUZZ_SECONDS sets the default
# seconds, SEMVIS_FUZZ_BUILD_DIR the build folder, SEMVIS_FUZZ_BUILD_JOBS the build jobs.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEMVIS_FUZZ_BUILD_DIR:-$root/build-fuzz}"
jobs="${SEMVIS_FUZZ_BUILD_JOBS:-$(nproc)}"
targets=(stl sem_tiff image sem_metadata camera_json pose_json scenario tracker_options constraints
         measurement_matrix ply)
seconds=""
selected=()
replay_only=0
campaign=0

usage() { sed -n '2,16p' "$0" | sed 's/^# \{0,1\}//'; }

while [[ $# -gt 0 ]]; do
  case "$1" in
    --all) campaign=1 ;;
    --seconds)
      [[ $# -ge 2 && "$2" =~ ^[1-9][0-9]*$ ]] || { echo "fuzz.sh: --seconds needs a positive integer" >&2; exit 2; }
      seconds="$2"; shift ;;
    --target)
      [[ $# -ge 2 ]] || { echo "fuzz.sh: --target needs a name" >&2; exit 2; }
      [[ " ${targets[*]} " == *" $2 "* ]] || { echo "fuzz.sh: unknown target '$2' (${targets[*]})" >&2; exit 2; }
      selected+=("$2"); shift ;;
    --replay) replay_only=1 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "fuzz.sh: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
  shift
done
[[ ${#selected[@]} -gt 0 ]] || selected=("${targets[@]}")
if [[ -z "$seconds" ]]; then
  if [[ $campaign -eq 1 ]]; then seconds=600; else seconds="${SEMVIS_FUZZ_SECONDS:-12}"; fi
fi

# Inputs are kept small: the parsers' limits are tested by the regressions, and short inputs
# keep each run fast. TIFF needs room for an IFD, tags and a strip.
max_len() {
  case "$1" in
    sem_tiff|image) echo 16384 ;;
    ply|measurement_matrix) echo 8192 ;;
    *) echo 4096 ;;
  esac
}

if ! command -v clang++ >/dev/null 2>&1; then
  echo "fuzz.sh: clang++ not found; the fuzzers need clang (libFuzzer)" >&2
  exit 1
fi

echo "fuzz.sh: building the fuzzers in $build"
mkdir -p "$build"
CC=clang CXX=clang++ cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DSEMVIS_BUILD_FUZZERS=ON -DSEMVIS_BUILD_TESTS=OFF -DSEMVIS_BUILD_BENCHMARKS=OFF \
  -DSEMVIS_WITH_VISP=OFF > "$build/configure.log" 2>&1 || { cat "$build/configure.log"; exit 1; }
cmake --build "$build" -j "$jobs" --target fuzzers

work="$(mktemp -d "${TMPDIR:-/tmp}/semvis_fuzz.XXXXXX")"
failed=()
common=(-rss_limit_mb=1024 -timeout=10)

# Every kept input must run clean (libFuzzer runs the files it is given once each).
for t in "${selected[@]}"; do
  dir="$root/fuzz/regressions/$t"
  compgen -G "$dir/*" > /dev/null || continue
  if ! "$build/fuzz/${t}_fuzzer" "${common[@]}" "$dir"/* > "$work/$t.replay.log" 2>&1; then
    tail -n 40 "$work/$t.replay.log" >&2
    echo "fuzz.sh: $t: a regression input fails again (log $work/$t.replay.log)" >&2
    failed+=("$t")
  else
    echo "fuzz.sh: $t: $(ls "$dir" | wc -l) regression inputs replayed clean"
  fi
done
if [[ $replay_only -eq 1 ]]; then
  [[ ${#failed[@]} -eq 0 ]] || exit 1
  rm -rf "$work"
  exit 0
fi

echo "fuzz.sh: fuzzing ${#selected[@]} targets for ${seconds}s each (work folder $work)"
for t in "${selected[@]}"; do
  mkdir -p "$work/$t/corpus" "$work/$t/crashes"
  cp "$root/fuzz/corpus/$t"/* "$work/$t/corpus/"
  set +e
  "$build/fuzz/${t}_fuzzer" "$work/$t/corpus" "${common[@]}" -max_total_time="$seconds" \
    -max_len="$(max_len "$t")" -print_final_stats=1 -artifact_prefix="$work/$t/crashes/" \
    > "$work/$t/fuzz.log" 2>&1
  status=$?
  set -e
  runs=$(grep -m1 '^stat::number_of_executed_units' "$work/$t/fuzz.log" | awk '{print $2}')
  rss=$(grep -m1 '^stat::peak_rss_mb' "$work/$t/fuzz.log" | awk '{print $2}')
  cov=$(grep -E '^#[0-9]+' "$work/$t/fuzz.log" | tail -n 1 | grep -oE 'cov: [0-9]+ ft: [0-9]+' || true)
  corpus=$(ls "$work/$t/corpus" | wc -l)
  if [[ $status -ne 0 ]] || compgen -G "$work/$t/crashes/*" > /dev/null; then
    tail -n 50 "$work/$t/fuzz.log" >&2
    echo "fuzz.sh: $t FAILED (exit $status); inputs kept:" >&2
    for f in "$work/$t/crashes"/*; do [[ -e "$f" ]] && echo "  $f" >&2; done
    echo "  reproduce: $build/fuzz/${t}_fuzzer FILE; after the fix keep it in" \
         "fuzz/regressions/$t/" >&2
    failed+=("$t")
  else
    printf 'fuzz.sh: %-18s %10s inputs in %ss, %s, corpus %s, peak %s MB, no crash\n' \
      "$t" "${runs:-?}" "$seconds" "${cov:-cov: ?}" "$corpus" "${rss:-?}"
  fi
done

if [[ ${#failed[@]} -gt 0 ]]; then
  echo "fuzz.sh: FAILED: ${failed[*]} (logs and inputs in $work)" >&2
  exit 1
fi
rm -rf "$work"
echo "fuzz.sh: every target ran clean"
