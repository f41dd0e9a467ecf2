#!/usr/bin/env bash
# End-to-end speed and memory of `semvis reconstruct` (issue 5: 100 frames of 1024x1024 within
# 60 s on the 2-core machine, peak memory under 4 GB).
#
# usage: scripts/bench_reconstruct.sh [--build DIR] [--cache DIR] [--scenario JSON] [--out DIR]
#                                     [--semvis EXE] [-- EXTRA reconstruct OPTIONS]
#   --build DIR     Release build folder (default build; configured and built when it lacks
#                   the semvis executable)
#   --cache DIR     where the simulated series is kept between runs (default
#                   DIR_OF_BUILD/bench_cache/<scenario name>); re-simulated when the scenario
#                   file changes
#   --scenario F    default scenarios/bench_pollen_100x1024.json
#   --out DIR       reconstruction output (default <cache>/reconstruction)
#   --semvis EXE    time this executable instead of the build's (e.g. a copy of an older one)
#
# Prints the wall time and peak RSS from /usr/bin/time -v and a per-stage table built from the
# time at which each log line of the run arrived (bash's EPOCHREALTIME), plus the durations the
# stages report themselves. Exit 2 for bad usage, 1 when the reconstruction fails.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
build=build
cache=""
scenario="$root/scenarios/bench_pollen_100x1024.json"
out=""
semvis=""
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build=$2; shift 2 ;;
    --cache) cache=$2; shift 2 ;;
    --scenario) scenario=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --semvis) semvis=$2; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    *) echo "bench_reconstruct.sh: unknown argument '$1' (see the header of $0)" >&2; exit 2 ;;
  esac
done
case "$build" in /*) ;; *) build="$root/$build" ;; esac
[ -f "$scenario" ] || { echo "bench_reconstruct.sh: $scenario: no such scenario" >&2; exit 2; }
[ -x /usr/bin/time ] || { echo "bench_reconstruct.sh: /usr/bin/time is missing (apt-get install time)" >&2; exit 2; }
name=$(basename "$scenario" .json)
[ -n "$cache" ] || cache="$build/bench_cache/$name"
[ -n "$out" ] || out="$cache/reconstruction"

[ -n "$semvis" ] || semvis="$build/src/semvis/apps/semvis"
if [ ! -x "$semvis" ] && [ "$semvis" = "$build/src/semvis/apps/semvis" ]; then
  echo "== building $semvis (Release)"
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$build" -j2 --target semvis >/dev/null
fi
[ -x "$semvis" ] || { echo "bench_reconstruct.sh: no semvis executable at $semvis" >&2; exit 1; }

# Simulate once; the stamp holds the scenario's checksum.
stamp="$cache/scenario.sha256"
want=$(sha256sum "$scenario" | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "== simulating $name into $cache (once)"
  rm -rf "$cache"
  mkdir -p "$cache"
  t0=$EPOCHREALTIME
  "$semvis" simulate "$scenario" -o "$cache/frames" >/dev/null
  echo "   simulated in $(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.1f", b - a }') s"
  echo "$want" >"$stamp"
fi
shopt -s nullglob
frames=("$cache"/frames/frame_*.tif)
[ ${#frames[@]} -ge 3 ] || { echo "bench_reconstruct.sh: no frames in $cache/frames" >&2; exit 1; }

log="${out%/}.log"
timing="${out%/}.time.txt"
summary="${out%/}.summary.json"
rm -rf "$out"
echo "== semvis reconstruct: ${#frames[@]} frames of $(basename "${frames[0]}") ..., $(nproc) cores"
start=$EPOCHREALTIME
set +e
# stderr lines get their arrival time; stdout (the JSON summary) goes to a file.
/usr/bin/time -v -o "$timing" "$semvis" reconstruct -o "$out" "${extra[@]}" "${frames[@]}" \
  2> >(while IFS= read -r line; do printf '%s %s\n' "$EPOCHREALTIME" "$line"; done >"$log") \
  >"$summary"
status=$?
set -e
wait
end=$EPOCHREALTIME
if [ $status -ne 0 ]; then
  echo "bench_reconstruct.sh: reconstruct failed (exit $status); log: $log" >&2
  tail -5 "$log" >&2
  exit 1
fi

wall=$(awk -F': ' '/Elapsed \(wall clock\)/ { n = split($2, p, ":"); s = 0;
  for (i = 1; i <= n; ++i) s = s * 60 + p[i]; printf "%.2f", s }' "$timing")
user=$(awk -F': ' '/User time/ { print $2 }' "$timing")
sys=$(awk -F': ' '/System time/ { print $2 }' "$timing")
rss_kb=$(awk -F': ' '/Maximum resident set size/ { print $2 }' "$timing")
echo "wall ${wall} s, user ${user} s, system ${sys} s, peak RSS $((rss_kb / 1024)) MiB"
echo "summary: $(cut -c1-400 "$summary")"
echo
echo "| stage | s | from the log |"
echo "|---|---:|---|"
# Stage boundaries: the arrival time of the line that ends each stage. The matching and
# factorization lines also carry their own durations ("in X s").
awk -v start="$start" -v end="$end" '
  function row(stage, t0, t1, note) { printf "| %s | %.2f | %s |\n", stage, t1 - t0, note }
  { t = $1; sub(/^[^ ]+ /, ""); line = $0 }
  line ~ /^reconstructing / { t_read = t }
  line ~ /^features: / && !t_feat { t_feat = t; feat_note = line }
  line ~ /^matching: / { t_match = t; match_note = line
    if (match(line, /in [0-9.]+ s/)) match_s = substr(line, RSTART + 3, RLENGTH - 5) + 0 }
  line ~ /^tracks: / { t_tracks = t; tracks_note = line }
  line ~ /^factorization: / && !t_fact { t_fact = t }
  line ~ /^factorization: .* in [0-9.]+ s/ { fact_note = line }
  line ~ /^outlier round / { t_outlier = t; n_rounds++ }
  line ~ /^metric refinement: / { metric_note = line }
  line ~ /^bundle adjustment: / { t_ba = t; ba_note = line }
  line ~ /^meshing / { t_meshing = t }
  line ~ /^surface mesh: / { mesh_note = line }
  line ~ /^wrote / { t_wrote = t }
  END {
    if (!t_read) t_read = start
    row("read + stretch images", start, t_read, "")
    if (t_match) {
      t_feat_end = t_feat ? t_feat : t_match - match_s
      row("features (SIFT + AKAZE)", t_read, t_feat_end, feat_note)
      row("matching + two-view filter", t_feat_end, t_match, match_note)
    }
    if (t_tracks) row("tracks + measurement matrix", t_match, t_tracks, tracks_note)
    if (t_outlier) row("factorization + " n_rounds " outlier rounds", t_tracks, t_outlier, fact_note)
    if (t_outlier && t_ba && t_wrote) {
      row("metric upgrade + refinement + bundle adjustment", t_outlier, t_ba,
          metric_note (metric_note ? "; " : "") ba_note)
      if (t_meshing) {
        row("statistics", t_ba, t_meshing, "")
        row("mesh + depth-order check + writing outputs", t_meshing, t_wrote, mesh_note)
      } else {
        row("statistics + writing outputs", t_ba, t_wrote, "")
      }
      row("report", t_wrote, end, "")
    } else if (t_outlier) {
      row("metric upgrade, refinement, outputs", t_outlier, end, "")
    }
    row("total (wall)", start, end, "")
  }' "$log"
echo
echo "log: $log; /usr/bin/time: $timing; output: $out"
awk -v rss="$rss_kb" 'BEGIN { exit !(rss < 4 * 1024 * 1024) }' ||
  echo "peak RSS is over 4 GB"
