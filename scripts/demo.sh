#!/usr/bin/env bash
# The main job on the built-in simulated microscope (`make demo`): model generation, the SEM
# camera at several magnifications, a simulated gripper sequence with a contact sheet, and
# tracking of the gripper arms with a one-paragraph summary, and 3D reconstruction of a simulated
# pollen rotation series and of the real brassica series. Results go to demo-out/.
set -euo pipefail
build=${1:-build}
semvis="$build/src/semvis/apps/semvis"
out=demo-out
rm -rf "$out.tmp"
mkdir -p "$out.tmp/models"

echo "== models (appendix B generators, metres) =="
for kind in gripper cantilever probe sphere pollen specimen; do
  "$semvis" model "$kind" -o "$out.tmp/models/$kind.stl"
done

echo "== SEM camera (eq. 3.7) and projection regime (sec. 3.3), 512x512, WD 10 mm =="
for mag in 200 500 1000 5000; do
  "$semvis" camera --magnification "$mag" --working-distance 0.010 --width 512 --height 512 --model auto
done

echo "== simulated SEM: gripper on the rectangle path (Table 4.7), 200x, 500x500 at 500 ns =="
seq="$out.tmp/gripper_rectangle"
"$semvis" simulate scenarios/gripper_rectangle.json -o "$seq" --frames 16 \
  --contact-sheet "$out.tmp/gripper_rectangle_contact_sheet.png"

echo "== tracking the gripper arms (SE(3), perspective, from the first frame's true pose) =="
"$semvis" track --camera "$seq/camera.json" \
  --model "$out.tmp/models/gripper_left.stl" --model "$out.tmp/models/gripper_right.stl" \
  --ground-truth "$seq/ground_truth.jsonl" --overlay "$out.tmp/track_overlay" \
  --summary "$out.tmp/track_summary.txt" \
  -o "$out.tmp/track_poses.jsonl" "$seq"/frame_*.tif > "$out.tmp/track_summary.json"
"$semvis" plot "$out.tmp/track_poses.jsonl" -o "$out.tmp/track_poses.png"
cat "$out.tmp/track_summary.txt"

echo "== 3D reconstruction: simulated pollen grain on a nanohelix, 36 frames over 360 degrees =="
pollen="$out.tmp/pollen_nanohelix"
"$semvis" simulate scenarios/pollen_nanohelix_36.json -o "$pollen"
"$semvis" reconstruct -o "$out.tmp/reconstruction_pollen" "$pollen"/frame_*.tif

real=../shared/data/real/brassica
if compgen -G "$real/*.jpg" > /dev/null; then
  echo "== 3D reconstruction: real SEM images, brassica pollen, 4 views =="
  "$semvis" reconstruct -o "$out.tmp/reconstruction_brassica" "$real"/*.jpg
else
  echo "(skipping the real brassica series: $real not found next to this checkout)"
fi

rm -rf "$out"
mv "$out.tmp" "$out"
echo "demo: results in $out/"
