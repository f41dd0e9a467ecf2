#!/usr/bin/env bash
# The drift of Fig. 3.13 on the simulator: one 10 nm/min drift (scenarios/drift_10000x.json,
# along (0.8, 0.6)) imaged at several magnifications (the specimen scaled by
# scripts/calib_campaign_scenarios.py), a frame every 5 min for an hour, each series measured
# by semvis drift. Prints a markdown table: M, pixel size, px/min, nm/min, error, uniform, linear.
# usage: scripts/drift_sweep.sh [--semvis PATH] [--out DIR] [--magnifications 100,1000,10000]
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
src=$(dirname "$here")
semvis="$src/build/src/semvis/apps/semvis"
out=drift-sweep-out
magnifications=100,1000,10000
while [[ $# -gt 0 ]]; do
  case $1 in
    --semvis) semvis=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --magnifications) magnifications=$2; shift 2 ;;
    *) echo "drift_sweep.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
[[ -x $semvis ]] || { echo "drift_sweep.sh: $semvis is not an executable (give --semvis)" >&2; exit 2; }
mkdir -p "$out" || exit 1
/usr/bin/python3 "$here/calib_campaign_scenarios.py" "$src/scenarios/drift_10000x.json" "$out/scenarios" \
  --magnifications "$magnifications" --working-distances-mm 10 --frames 13 --frame-interval-s 300 \
  > "$out/scenarios.txt" || exit 1
echo "| M | pixel (nm) | rate (px/min) | rate (nm/min) | error vs 10 nm/min | uniform | linear (line rms px) |"
echo "|---|---|---|---|---|---|---|"
while read -r scenario m wd; do
  name=$(basename "$scenario" .json)
  "$semvis" simulate "$scenario" -o "$out/$name" > /dev/null || exit 1
  "$semvis" drift "$out/$name"/frame_*.tif -o "$out/$name.drift.json" > /dev/null || exit 1
  /usr/bin/python3 -c "
import json, sys
d = json.load(open(sys.argv[1]))
print(f\"| {float(sys.argv[2]):g}x | {d['pixel_size_m'] * 1e9:.2f} | {d['speed_px_per_min']:.4g} | {d['speed_nm_per_min']:.3f} | \"
      f\"{100 * (d['speed_nm_per_min'] / 10 - 1):+.2f}% | {d['uniform']} | {d['linear']} ({d['line_residual_rms_px']:.4f}) |\")" \
    "$out/$name.drift.json" "$m"
done < "$out/scenarios.txt"
