#!/usr/bin/env bash
# Soak test of the live loop (issue 13): one long ROI session on the simulated SEM
# (`semvis live --roi --no-compute-time`), its resident set size sampled from /proc/PID/status
# once a second into a CSV; reports the RSS after warm-up (10% of the run's samples), at the
# end, and their difference. Goal: flat within 5 MB.
#
#   scripts/live_soak.sh --build DIR [--frames N] [--scenario FILE] [--speed UM_S] [--out DIR]
#                        [--max-wall S]
#
# N (default 100000) frames are reached by sizing --duration from the ROI rate of a short
# calibration run of the same scenario. With --max-wall the session is stopped (SIGTERM) after
# S seconds of wall time if it has not ended, and the report covers the frames it reached (read
# from DIR/session/frames.jsonl.partial). Run from the repository root.
set -euo pipefail

build="" frames=100000 scenario="scenarios/gripper_rectangle.json" speed=28 out="" max_wall=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --build) build="$2"; shift 2 ;;
    --frames) frames="$2"; shift 2 ;;
    --scenario) scenario="$2"; shift 2 ;;
    --speed) speed="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --max-wall) max_wall="$2"; shift 2 ;;
    *) echo "usage: $0 --build DIR [--frames N] [--scenario FILE] [--speed UM_S] [--out DIR] [--max-wall S]" >&2
       exit 2 ;;
  esac
done
[[ -n "$build" ]] || { echo "$0: --build DIR is required" >&2; exit 2; }
semvis="$build/src/semvis/apps/semvis"
[[ -x "$semvis" ]] || { echo "$0: $semvis: not built (cmake --build $build --target semvis)" >&2; exit 2; }
[[ "$frames" =~ ^[0-9]+$ && "$frames" -ge 100 ]] || { echo "$0: --frames $frames: need an integer >= 100" >&2; exit 2; }
[[ "$max_wall" =~ ^[0-9]+$ ]] || { echo "$0: --max-wall $max_wall: need an integer number of seconds" >&2; exit 2; }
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
start=$SECONDS
stopped=0
while kill -0 "$pid" 2> /dev/null; do
  rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2> /dev/null || true)
  [[ -n "$rss" ]] && echo "$((SECONDS - start)),$rss" >> "$csv"
  if [[ "$max_wall" -gt 0 && $((SECONDS - start)) -ge "$max_wall" ]]; then
    kill -TERM "$pid"
    stopped=1
  fi
  sleep 1
done
wait "$pid" || [[ "$stopped" == 1 ]]

python3 - "$csv" "$out/summary.json" "$out/session" << 'EOF'
import csv, json, os, sys
rows = [(float(r["elapsed_s"]), int(r["rss_kb"])) for r in csv.DictReader(open(sys.argv[1]))]
try:
    summary = json.load(open(sys.argv[2]))
    summary["stopped_early"] = False
except (OSError, ValueError):  # stopped by --max-wall: count the frames written so far
    with open(os.path.join(sys.argv[3], "frames.jsonl.partial")) as f:
        summary = {"frames": sum(1 for _ in f), "tracked_to_end": None, "mean_measured_hz": None,
                   "max_error_px": None, "stopped_early": True}
if len(rows) < 10:
    sys.exit(f"only {len(rows)} RSS samples: the run was too short to judge")
warm = rows[len(rows) // 10]
end = rows[-1]
peak = max(r[1] for r in rows)
diff_mb = (end[1] - warm[1]) / 1024.0
print(json.dumps({"frames": summary["frames"], "stopped_early": summary["stopped_early"],
                  "tracked_to_end": summary["tracked_to_end"],
                  "mean_measured_hz": summary["mean_measured_hz"], "max_error_px": summary["max_error_px"],
                  "wall_s": end[0], "samples": len(rows),
                  "rss_warm_mb": round(warm[1] / 1024.0, 2), "rss_warm_at_s": warm[0],
                  "rss_end_mb": round(end[1] / 1024.0, 2), "rss_peak_mb": round(peak / 1024.0, 2),
                  "rss_growth_mb": round(diff_mb, 2), "flat_within_5mb": abs(diff_mb) <= 5.0}))
EOF
echo "RSS samples: $csv; session output: $out/session" >&2
