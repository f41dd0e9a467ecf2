#!/usr/bin/env bash
# Speed of `semvis dense` (issue 17: 7 frames of 1024 x 1024 in <= 60 s): simulates a 7-frame
# eucentric tilt series of the textured pollen grain at 1024 x 1024 (scenarios/
# pollen_tilt_60_1024.json, started at -15 deg: steps of 5 deg to +15 deg), reconstructs it
# (sparse, no mesh, no report), then times `semvis dense` on the result (wall clock and peak
# memory by /usr/bin/time) and prints one line of JSON per run.
#
# usage: bench/dense_speed.sh [--build DIR] [--work DIR] [--runs N] [--threads N]
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
build="$here/build"
work="${TMPDIR:-/tmp}/semvis_dense_speed"
runs=1
threads=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --build) build="$2"; shift 2 ;;
    --work) work="$2"; shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    *) echo "dense_speed.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
semvis="$build/src/semvis/apps/semvis"
[[ -x "$semvis" ]] || { echo "dense_speed.sh: $semvis not built" >&2; exit 2; }
mkdir -p "$work"
scenario="$work/pollen_tilt_7x1024.json"
/usr/bin/python3 - "$here/scenarios/pollen_tilt_60_1024.json" "$scenario" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
s["description"] = "bench/dense_speed.sh: pollen_tilt_60_1024.json from -15 deg, 7 frames of 5 deg"
s["sequence"]["frames"] = 7
for b in s["bodies"]:
    for t in b.get("trajectory", []):
        if t.get("type") == "rotation":
            t["angle0_deg"] = -15
json.dump(s, open(sys.argv[2], "w"), indent=2)
PY
if [[ ! -f "$work/series/.done" ]]; then
  rm -rf "$work/series"
  "$semvis" simulate -o "$work/series" "$scenario" >/dev/null
  touch "$work/series/.done"
fi
frames=("$work"/series/frame_*.tif)
if [[ ! -f "$work/sparse/cameras.json" ]]; then
  "$semvis" reconstruct --no-mesh --no-report -o "$work/sparse" "${frames[@]}" > "$work/sparse.json"
fi
echo "{\"sparse\": $(cat "$work/sparse.json")}"
for ((i = 0; i < runs; ++i)); do
  /usr/bin/time -f "%e %M" -o "$work/time.txt" \
    "$semvis" dense --no-report --threads "$threads" -o "$work/dense.ply" "$work/sparse" \
    > "$work/dense.json" 2> "$work/dense.err"
  read -r wall kb < "$work/time.txt"
  /usr/bin/python3 - "$work/dense.json" "$wall" "$kb" "${#frames[@]}" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
print(json.dumps({"frames": int(sys.argv[4]), "dense_points": j["dense_points"],
                  "pairs": len(j["pairs"]), "mean_consistency_px": round(j["mean_consistency_px"], 4),
                  "wall_s": float(sys.argv[2]), "peak_mib": round(int(sys.argv[3]) / 1024, 1),
                  "pair_s": [round(p["seconds"], 2) for p in j["pairs"]],
                  "fusion_s": round(j["fusion_seconds"], 2)}))
PY
done
