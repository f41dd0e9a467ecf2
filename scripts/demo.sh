#!/usr/bin/env bash
# The main job on the built-in simulated microscope (`make demo`): model generation, the SEM
# camera at several magnifications, a simulated gripper sequence with a contact sheet, and
# (as later stages land) tracking and reconstruction. Results go to demo-out/.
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
  -o "$out.tmp/track_poses.jsonl" "$seq"/frame_*.tif | tee "$out.tmp/track_summary.json"
"$semvis" plot "$out.tmp/track_poses.jsonl" -o "$out.tmp/track_poses.png"

rm -rf "$out"
mv "$out.tmp" "$out"
echo "demo: results in $out/"
