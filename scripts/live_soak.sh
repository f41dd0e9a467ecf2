#!/usr/bin/env bash
# Soak test of the live loop (issue 13): one long ROI session on the simulated SEM
# (`semvis live --roi --no-compute-time`), its resident set size sampled from /proc/PID/status
# once a second into a CSV; reports the RSS after warm-up (10% of the run's samples), at the
# end, and their difference. Goal: flat within 5 MB.
#
#   scripts/live_soak.sh --build DIR [--frames N] [--scenario FILE] [--speed UM_S] [--out DIR]
#
# N (default 100000) frames are reached by sizing --duration from the ROI rate of a short
# calibration run of the same scenario. Run from the repository root.
set -euo pipefail

build="" frames=100000 scenario="scenarios/gripper_rectangle.json" speed=28 out=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --build) build="$2"; shift 2 ;;
    --frames) frames="$2"; shift 2 ;;
    --scenario) scenario="$2"; shift 2 ;;
    --speed) speed="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    *) echo "usage: $0 --build DIR [--frames N] [--scenario FILE] [--speed UM_S] [--out DIR]" >&2; exit 2 ;;
  esac
done
[[ -n "$build" ]] || { echo "$0: --build DIR is required" >&2; exit 2; }
semvis="$build/src/semvis/apps/semvis"
[[ -x "$semvis" ]] || { echo "$0: $semvis: not built (cmake --build $build --target semvis)" >&2; exit 2; }
[[ "$frames" =~ ^[0-9]+$ && "$frames" -ge 100 ]] || { echo "$0: --frames $frames: need an integer >= 100" >&2; exit 2; }
[[ -f "$scenario" ]] || { echo "$0: $scenario: no such scenario" >&2; exit 2; }
out="${out:-$(mktemp -d /tmp/live_soak.XXXXXX)}"
mkdir -p "$out"

# Calibration: frames per simulated second of this scenario's ROI loop (deterministic).
"$semvis" live "$scenario" --roi --no-compute-time --speed-um-s "$speed" --duration 2 -o "$out/calibrate" \
  > "$out/calibrate.json"
rate=$(python3 -c 'import json,sys; s=json.load(open(sys.argv[1])); print(s["frames"] / 2.0)' "$out/calibrate.json")
duration=$(python3 -c 'import sys; print("%.3f" % (1.02 * int(sys.argv[1]) / float(sys.argv[2])))' "$frames" "$rate")
echo "calibration: $rate frames per simulated s; --duration $duration for $frames frames" >&2

csv="$out/rss.csv"
echo "elapsed_s,rss_kb" > "$csv"
"$semvis" live "$scenario" --roi --no-compute-time --speed-um-s "$speed" --duration "$duration" -o "$out/session" \
  > "$out/summary.json" &
pid=$!
start=$(date +%s.%N)
while kill -0 "$pid" 2> /dev/null; do
  rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2> /dev/null || true)
  [[ -n "$rss" ]] && echo "$(python3 -c "print('%.1f' % ($(date +%s.%N) - $start))"),$rss" >> "$csv"
  sleep 1
done
wait "$pid"

python3 - "$csv" "$out/summary.json" << 'EOF'
import csv, json, sys
rows = [(float(r["elapsed_s"]), int(r["rss_kb"])) for r in csv.DictReader(open(sys.argv[1]))]
summary = json.load(open(sys.argv[2]))
if len(rows) < 10:
    sys.exit(f"only {len(rows)} RSS samples: the run was too short to judge")
warm = rows[len(rows) // 10]
end = rows[-1]
peak = max(r[1] for r in rows)
diff_mb = (end[1] - warm[1]) / 1024.0
print(json.dumps({"frames": summary["frames"], "tracked_to_end": summary["tracked_to_end"],
                  "mean_measured_hz": summary["mean_measured_hz"], "max_error_px": summary["max_error_px"],
                  "wall_s": end[0], "samples": len(rows),
                  "rss_warm_mb": round(warm[1] / 1024.0, 2), "rss_warm_at_s": warm[0],
                  "rss_end_mb": round(end[1] / 1024.0, 2), "rss_peak_mb": round(peak / 1024.0, 2),
                  "rss_growth_mb": round(diff_mb, 2), "flat_within_5mb": abs(diff_mb) <= 5.0}))
EOF
echo "RSS samples: $csv; session output: $out/session" >&2
