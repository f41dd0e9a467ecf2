#!/usr/bin/env bash
# Speed of `semvis calibrate` (issue 14: one calibration of 7 images of 1024 x 1024 in <= 20 s):
# simulates the 100x specimen tilted -6..+6 deg in 2 deg steps at 1024 px (100 us slow scan),
# then times the command end to end (reading the TIFFs, matching, bundle adjustment, writing).
# Usage: scripts/calib_bench.sh [SEMVIS] [RUNS]   (default build/src/semvis/apps/semvis, 3 runs)
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
semvis=${1:-$src/build/src/semvis/apps/semvis}
runs=${2:-3}
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_calib_bench.XXXXXX")
trap 'rm -rf "$work"' EXIT
sed -e 's/"width": 1000/"width": 1024/; s/"height": 1000/"height": 1024/' \
    -e 's/"dwell_ns": 2000/"dwell_ns": 100000/; s/"step_period_s": 2.0/"step_period_s": 200.0/' \
    -e 's/"frame_interval_s": 2.0/"frame_interval_s": 200.0/; s/"step_deg": 3/"step_deg": 2/' \
    "$src/scenarios/specimen_tilt_100x_wd15.json" > "$work/series.json"
"$semvis" simulate "$work/series.json" --frames 7 -o "$work/sim" > /dev/null
for run in $(seq 1 "$runs"); do
  start=$(date +%s.%N)
  "$semvis" calibrate "$work"/sim/frame_*.tif --tilts -6,-4,-2,0,2,4,6 -o "$work/calib.json" \
    > "$work/summary" 2> /dev/null
  end=$(date +%s.%N)
  printf 'run %d: %.2f s  %s\n' "$run" "$(echo "$end - $start" | bc)" "$(cat "$work/summary")"
done
