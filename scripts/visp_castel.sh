#!/usr/bin/env bash
# semvis against ViSP on ViSP's real castle video (issue 12, "Defaults on data we did not
# make" and "Speed"), optional: needs Debian's libvisp-dev and visp-images-data (skips, exit 0,
# with a message when the data is missing).
#
# Both trackers run at their DEFAULTS from the same initial pose, the sequence's own
# chateau.0.pos (tx ty tz in metres, theta-u in radians: ViSP's saved pose for image 0):
#   semvis:  semvis track --camera camera.json --model chateau.cao --init init.json IMAGES
#            (camera.json from chateau.xml's px py u0 v0, no distortion, as ViSP uses it)
#   ViSP:    visp_track_images (bench/visp): vpMbGenericTracker, edges only, library defaults,
#            only the camera and the model set; a second ViSP run uses the sequence's own
#            chateau.xml (range 8, step 5, face angles 70/80) for reference.
# castel ships no ground-truth poses. The reference is ViSP's dense-depth tracker on the
# sequence's depth images (visp_rgbd_reference: a sensor neither edge tracker sees); each
# tracker's agreement with it and with the other is the mean image distance of the model's
# visible edge points between the two poses (bench_visp_castel compare). Overlays of the last
# frame for each go to OUT/overlays: LOOK at them, a model that slid off fails even when no
# tracker says `lost`.
#
# Timing: the whole process (start-up, model, every image read from disk, tracking, pose file)
# of `semvis track` and of visp_track_images, alternated REPS times, each pinned with
# `taskset -c 0` and OMP_NUM_THREADS=1; medians of wall and of CPU (user + sys) time and their
# ratios. `uptime` is printed before and after: the machine may be shared.
#
# usage: scripts/visp_castel.sh [--build DIR] [--out DIR] [--reps N] [--semvis-options FILE ...]
#   --build DIR   build with semvis and the bench/visp targets (default build)
#   --out DIR     outputs (default <build>/visp_castel)
#   --reps N      timing repetitions (default 7)
#   --semvis-options FILE  also run semvis with these tracker options (accuracy rows only)
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
build=build
out=""
reps=7
variants=()
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --reps) reps=$2; shift 2 ;;
    --semvis-options) variants+=("$2"); shift 2 ;;
    *) echo "visp_castel.sh: unknown argument '$1' (see the header of $0)" >&2; exit 2 ;;
  esac
done
case "$build" in /*) ;; *) build="$root/$build" ;; esac
[ -n "$out" ] || out="$build/visp_castel"
[[ "$reps" =~ ^[1-9][0-9]*$ ]] || { echo "visp_castel.sh: --reps: expected a positive integer, got '$reps'" >&2; exit 2; }

data="${VISP_INPUT_IMAGE_PATH:-/usr/share/visp-images-data/ViSP-images}/mbt-depth/castel"
if [ ! -f "$data/chateau.cao" ]; then
  echo "visp_castel.sh: $data/chateau.cao not found (apt-get install visp-images-data); skipping"
  exit 0
fi
semvis="$build/src/semvis/apps/semvis"
visp="$build/bench/visp/visp_track_images"
castel="$build/bench/visp/bench_visp_castel"
reference="$build/bench/visp/visp_rgbd_reference"
for t in "$semvis" "$visp" "$castel" "$reference"; do
  if [ ! -x "$t" ]; then
    echo "visp_castel.sh: $t missing: cmake --build $build --target semvis visp_track_images" \
         "bench_visp_castel visp_rgbd_reference (needs libvisp-dev)" >&2
    exit 2
  fi
done
for v in "${variants[@]}"; do [ -f "$v" ] || { echo "visp_castel.sh: $v: no such options file" >&2; exit 2; }; done
mkdir -p "$out/overlays"

# Camera and initial pose, from the sequence's own files.
xml_value() { sed -n "s:.*<$1>\([^<]*\)</$1>.*:\1:p" "$data/chateau.xml" | head -1; }
px=$(xml_value px); py=$(xml_value py); u0=$(xml_value u0); v0=$(xml_value v0)
for v in "$px" "$py" "$u0" "$v0"; do
  [[ "$v" =~ ^[0-9.]+$ ]] || { echo "visp_castel.sh: $data/chateau.xml: no camera px/py/u0/v0" >&2; exit 2; }
done
images=("$data"/castel/image_*.pgm)
frames=${#images[@]}
read -r w h < <(sed -n 2p "${images[0]}")
printf '{"model": "perspective", "fu": %s, "fv": %s, "s": 0, "u0": %s, "v0": %s, "width": %s, "height": %s}\n' \
  "$px" "$py" "$u0" "$v0" "$w" "$h" > "$out/camera.json"
mapfile -t pos < <(grep -v '^[[:space:]]*$' "$data/chateau.0.pos")
[ ${#pos[@]} -ge 6 ] || { echo "visp_castel.sh: $data/chateau.0.pos: expected 6 values" >&2; exit 2; }
printf '{"rotation_vector": [%s, %s, %s], "translation": [%s, %s, %s]}\n' \
  "${pos[3]}" "${pos[4]}" "${pos[5]}" "${pos[0]}" "${pos[1]}" "${pos[2]}" > "$out/init.json"

run_semvis() {  # OUTPUT [OPTIONS.json | --overlay DIR]
  local output=$1
  shift
  local opts=()
  if [ $# -ge 2 ]; then opts=("$@"); elif [ $# -eq 1 ]; then opts=(--options "$1"); fi
  "$semvis" track --camera "$out/camera.json" --model "$data/chateau.cao" --init "$out/init.json" \
    "${opts[@]}" -o "$output" "${images[@]}"
}
run_visp() {  # OUTPUT [CONFIG.xml]
  if [ $# -lt 2 ]; then
    "$visp" --cao "$data/chateau.cao" --camera "$px" "$py" "$u0" "$v0" --init-pos "$data/chateau.0.pos" -o "$1" "${images[@]}"
  else
    "$visp" --cao "$data/chateau.cao" --config "$2" --init-pos "$data/chateau.0.pos" -o "$1" "${images[@]}"
  fi
}

echo "== accuracy runs ($frames frames of $data/castel)"
# With the CLI's own overlays (samples coloured by weight) of every frame.
run_semvis "$out/semvis.jsonl" --overlay "$out/overlays/semvis_frames" > "$out/semvis_summary.json" 2> "$out/semvis_warnings.txt"
run_semvis "$out/semvis_summary_run.jsonl" --summary "$out/semvis_summary.txt" > /dev/null 2>&1
run_visp "$out/visp.jsonl" > "$out/visp_summary.json"
run_visp "$out/visp_xml.jsonl" "$data/chateau.xml" > "$out/visp_xml_summary.json"
# The SR300 depth distortion (inverse Brown-Conrady) of ViSP's castle example; the depth
# camera's px py u0 v0 come from chateau_depth.xml.
"$reference" --dir "$data/castel" --frames "$frames" --cao "$data/chateau.cao" --init-pos "$data/chateau.0.pos" \
  --depth-config "$data/chateau_depth.xml" --depth-M-color "$data/depth_M_color.txt" \
  --distortion 0.165056542 -0.0508309528 0.00435937941 0.00541406544 0.250085592 \
  -o "$out/reference.jsonl" > "$out/reference_summary.json"
runs=(semvis visp visp_xml)
labels=("semvis track, defaults" "ViSP vpMbGenericTracker edges, library defaults" "ViSP edges, the sequence's chateau.xml")
for i in "${!variants[@]}"; do
  name="semvis_variant$i"
  run_semvis "$out/$name.jsonl" "${variants[$i]}" > "$out/${name}_summary.json" 2> "$out/${name}_warnings.txt"
  runs+=("$name")
  labels+=("semvis track --options $(basename "${variants[$i]}"): $(tr -d '\n' < "${variants[$i]}")")
done

last=$((frames - 1))
lastimg="${images[$last]}"
"$castel" compare --camera "$out/camera.json" --model "$data/chateau.cao" --a "$out/reference.jsonl" \
  --b "$out/reference.jsonl" --overlay-image "$lastimg" --overlay-frame "$last" --out-dir "$out/overlays/reference" >/dev/null
mv "$out/overlays/reference/overlay_a.png" "$out/overlays/reference_last.png"
rm -rf "$out/overlays/reference"
table="$out/summary.md"
{
  echo "| tracker | frames | lost (self-reported) | vs depth reference: mean / last-frame px | vs ViSP defaults: mean / last-frame px |"
  echo "|---|---|---|---|---|"
} > "$table"
for i in "${!runs[@]}"; do
  r=${runs[$i]}
  ref=$("$castel" compare --camera "$out/camera.json" --model "$data/chateau.cao" --a "$out/$r.jsonl" \
    --b "$out/reference.jsonl" --overlay-image "$lastimg" --overlay-frame "$last" --out-dir "$out/overlays/$r")
  mv "$out/overlays/$r/overlay_a.png" "$out/overlays/${r}_last.png"
  rm -rf "$out/overlays/$r"
  other=$("$castel" compare --camera "$out/camera.json" --model "$data/chateau.cao" --a "$out/$r.jsonl" --b "$out/visp.jsonl")
  printf '| %s | %s | %s | %.1f / %.1f | %.1f / %.1f |\n' "${labels[$i]}" "$(jq .frames <<<"$ref")" \
    "$(jq .a_lost <<<"$ref")" "$(jq .mean_image_distance_px <<<"$ref")" \
    "$(jq .last_frame_mean_image_distance_px <<<"$ref")" "$(jq .mean_image_distance_px <<<"$other")" \
    "$(jq .last_frame_mean_image_distance_px <<<"$other")" >> "$table"
done

echo "== timing: $reps x (semvis track, visp_track_images), alternated, taskset -c 0, OMP_NUM_THREADS=1"
load_before=$(uptime)
# Wall time, and CPU time (user + sys: what a shared machine's load changes least).
TIMEFORMAT='%R %U %S'
timed() {  # FILE COMMAND...: appends "wall cpu" to FILE
  local file=$1
  shift
  local t
  t=$({ time "$@" >/dev/null 2>&1; } 2>&1 | tail -1)
  awk '{printf "%s %.3f\n", $1, $2 + $3}' <<<"$t" >> "$file"
}
rm -f "$out/timing_semvis.txt" "$out/timing_visp.txt"
for ((k = 0; k < reps; ++k)); do
  timed "$out/timing_semvis.txt" env OMP_NUM_THREADS=1 taskset -c 0 "$semvis" track --camera "$out/camera.json" \
    --model "$data/chateau.cao" --init "$out/init.json" -o "$out/timing_semvis.jsonl" "${images[@]}"
  timed "$out/timing_visp.txt" env OMP_NUM_THREADS=1 taskset -c 0 "$visp" --cao "$data/chateau.cao" \
    --camera "$px" "$py" "$u0" "$v0" --init-pos "$data/chateau.0.pos" -o "$out/timing_visp.jsonl" "${images[@]}"
done
load_after=$(uptime)
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
sw=$(cut -d' ' -f1 "$out/timing_semvis.txt" | median); vw=$(cut -d' ' -f1 "$out/timing_visp.txt" | median)
sc=$(cut -d' ' -f2 "$out/timing_semvis.txt" | median); vc=$(cut -d' ' -f2 "$out/timing_visp.txt" | median)
visp_ms=$(jq -s 'map(.track_ms) | add' "$out/visp.jsonl")
{
  echo
  printf 'Whole process, %d frames, median of %d (taskset -c 0, OMP_NUM_THREADS=1): wall semvis track %.3f s, ViSP %.3f s, ratio semvis / ViSP %.2f; CPU (user + sys) semvis %.3f s, ViSP %.3f s, ratio %.2f.\n' \
    "$frames" "$reps" "$sw" "$vw" "$(echo "$sw / $vw" | bc -l)" "$sc" "$vc" "$(echo "$sc / $vc" | bc -l)"
  printf 'ViSP track() calls alone: %.1f ms for %d frames (visp_track_images); semvis: see its --summary line below.\n' "$visp_ms" "$frames"
  echo "All runs, wall and CPU seconds: semvis $(tr '\n' ';' < "$out/timing_semvis.txt") ViSP $(tr '\n' ';' < "$out/timing_visp.txt")"
  echo "Load before: $load_before"
  echo "Load after: $load_after"
  echo "ViSP settings (library defaults): $(jq -c .settings "$out/visp_summary.json")"
  echo "semvis: $(cat "$out/semvis_summary.json")"
  echo "semvis summary: $(cat "$out/semvis_summary.txt")"
  echo "Overlays of frame $last: $out/overlays/*_last.png"
} >> "$table"
cat "$table"
