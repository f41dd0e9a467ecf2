#!/usr/bin/env bash
# Side by side with COLMAP (issue 5, optional): runs Debian's `colmap` (CPU: feature_extractor,
# exhaustive_matcher, mapper) and `semvis reconstruct` on the same simulated series, the
# 36-frame pollen rotation series and a +-60 degree tilt series, and prints one markdown table
# of registered frames and relative-rotation errors against the ground truth. Skips (exit 0)
# with a message when colmap is not installed.
#
# usage: scripts/colmap_compare.sh [--build DIR] [--work DIR] [SCENARIO.json ...]
#   --build DIR  Release build with the semvis executable (default build; built when missing)
#   --work DIR   simulated frames, COLMAP workspaces and outputs (default <build>/colmap_compare)
#   scenarios    default scenarios/pollen_nanohelix_36.json scenarios/pollen_tilt_60.json
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
build=build
work=""
scenarios=()
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    -*) echo "colmap_compare.sh: unknown option '$1' (see the header of $0)" >&2; exit 2 ;;
    *) scenarios+=("$1"); shift ;;
  esac
done
if ! command -v colmap >/dev/null 2>&1; then
  echo "colmap_compare.sh: colmap is not installed (apt-get install colmap); skipping"
  exit 0
fi
case "$build" in /*) ;; *) build="$root/$build" ;; esac
[ -n "$work" ] || work="$build/colmap_compare"
[ ${#scenarios[@]} -gt 0 ] || scenarios=("$root/scenarios/pollen_nanohelix_36.json"
                                         "$root/scenarios/pollen_tilt_60.json")
for s in "${scenarios[@]}"; do
  [ -f "$s" ] || { echo "colmap_compare.sh: $s: no such scenario" >&2; exit 2; }
done

semvis="$build/src/semvis/apps/semvis"
if [ ! -x "$semvis" ]; then
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$build" -j2 --target semvis >/dev/null
fi
tool="$build/colmap_compare_tool"
src="$root/scripts/colmap_compare_tool.cc"
if [ ! -x "$tool" ] || [ "$src" -nt "$tool" ]; then
  # shellcheck disable=SC2046  # pkg-config prints several words on purpose
  g++ -std=c++20 -O2 -Wall -Wextra -Werror -isystem /usr/include/eigen3 \
    -isystem /usr/include/opencv4 "$src" -o "$tool" $(pkg-config --libs opencv4)
fi
mkdir -p "$work"

rows=()
for scenario in "${scenarios[@]}"; do
  name=$(basename "$scenario" .json)
  dir="$work/$name"
  stamp="$dir/scenario.sha256"
  want=$(sha256sum "$scenario" | cut -d' ' -f1)
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "== $name: simulating"
    rm -rf "$dir"
    mkdir -p "$dir/png"
    "$semvis" simulate "$scenario" -o "$dir/frames" >/dev/null
    for f in "$dir"/frames/frame_*.tif; do
      "$tool" png "$f" "$dir/png/$(basename "$f" .tif).png"
    done
    echo "$want" >"$stamp"
  fi

  echo "== $name: semvis reconstruct"
  t0=$EPOCHREALTIME
  if "$semvis" reconstruct -o "$dir/semvis" "$dir"/frames/frame_*.tif >"$dir/semvis.json" \
      2>"$dir/semvis.log"; then
    ours=(--ours "$dir/semvis/cameras.json")
  else
    echo "   semvis reconstruct failed: $(tail -1 "$dir/semvis.log")"
    ours=()
  fi
  t_ours=$(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.0f", b - a }')

  echo "== $name: COLMAP (CPU)"
  ws="$dir/colmap"
  rm -rf "$ws"
  mkdir -p "$ws/sparse" "$ws/txt"
  t0=$EPOCHREALTIME
  {
    colmap feature_extractor --database_path "$ws/database.db" --image_path "$dir/png" \
      --ImageReader.single_camera 1 --SiftExtraction.use_gpu 0 &&
      colmap exhaustive_matcher --database_path "$ws/database.db" --SiftMatching.use_gpu 0 &&
      colmap mapper --database_path "$ws/database.db" --image_path "$dir/png" \
        --output_path "$ws/sparse"
  } >"$ws/colmap.log" 2>&1 || echo "   colmap failed: $(tail -1 "$ws/colmap.log")"
  t_colmap=$(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.0f", b - a }')
  # The mapper may split the series into several models: take the one with the most images.
  best=""
  best_count=-1
  for model in "$ws"/sparse/*/; do
    [ -f "$model/images.bin" ] || continue
    out="$ws/txt/$(basename "$model")"
    mkdir -p "$out"
    colmap model_converter --input_path "$model" --output_path "$out" --output_type TXT \
      >/dev/null 2>&1
    count=$(awk '!/^#/ && NF { n++ } END { print int(n / 2) }' "$out/images.txt")
    if [ "$count" -gt "$best_count" ]; then best="$out"; best_count=$count; fi
  done
  models=$(find "$ws/sparse" -mindepth 1 -maxdepth 1 -type d | wc -l)
  colmap_args=()
  [ -n "$best" ] && colmap_args=(--colmap "$best/images.txt" "$best/cameras.txt")
  while IFS= read -r row; do
    case "$row" in
      *"| COLMAP"*) rows+=("${row% |} ($models model(s), ${t_colmap} s) |") ;;
      *) rows+=("${row% |} (${t_ours} s) |") ;;
    esac
  done < <("$tool" compare "$dir/frames/ground_truth.jsonl" --label "$name" "${ours[@]}" \
             "${colmap_args[@]}")
  [ -n "$best" ] || rows+=("| $name | COLMAP 3.8 | 0 | 0 | - | - | - | - | no model (${t_colmap} s) |")
done

echo
echo "| series | method | registered | consecutive pairs | rotation error mean (deg) | max (deg) | angle error mean (deg) | max (deg) | notes |"
echo "|---|---|---:|---:|---:|---:|---:|---:|---|"
printf '%s\n' "${rows[@]}"
