#!/usr/bin/env bash
# The main job on the built-in simulated microscope (`make demo`): model generation, the SEM
# camera at several magnifications, a simulated gripper sequence with a contact sheet, and
# tracking of the gripper arms with a one-paragraph summary, force sensing with a simulated
# nanospring (probe and cantilever tracked, load curve fitted), and 3D reconstruction of a simulated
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
  --summary "$out.tmp/track_summary.txt" --compensate-scan-motion \
  -o "$out.tmp/track_poses.jsonl" "$seq"/frame_*.tif > "$out.tmp/track_summary.json"
"$semvis" plot "$out.tmp/track_poses.jsonl" --ground-truth "$seq/ground_truth.jsonl" -o "$out.tmp/track_poses.png"
cat "$out.tmp/track_summary.txt"

echo "== live closed loop (sec. 4.6): scan, track, plan the next regions, scan; rectangle path at 135 um/s =="
# Tracking starts at rest; the path starts at 0.3 s. Full frames against regions of interest at
# 5x the full frame's rate; the host's compute time is charged to the simulated clock.
for mode in full roi; do
  flags=(); [[ $mode == roi ]] && flags=(--roi --target-hz 30)
  "$semvis" live scenarios/gripper_rectangle.json "${flags[@]}" --speed-um-s 135 --motion-start 0.3 \
    --duration 1.5 -o "$out.tmp/live_$mode" > "$out.tmp/live_$mode.json"
  summary=$(cat "$out.tmp/live_$mode.json")
  field() { grep -o "\"$1\":[^,}]*" <<< "$summary" | cut -d: -f2; }
  printf '%-4s %s frames, %.1f Hz measured, tracked to the end: %s, image error mean %.2f px, max %.2f px\n' \
    "$mode" "$(field frames)" "$(field mean_measured_hz)" "$(field tracked_to_end)" "$(field mean_error_px)" \
    "$(field max_error_px)"
done
"$semvis" plot --kind rates "$out.tmp/live_roi/frames.jsonl" -o "$out.tmp/live_rates.png"
"$semvis" plot --kind trajectory "$out.tmp/live_full/poses.jsonl" "$out.tmp/live_roi/poses.jsonl" \
  -o "$out.tmp/live_trajectories.png"

echo "== force sensing (sec. 4.9.1): probe, nanospring and AFM cantilever (k_c = 0.03 N/m), 1000x, 54 frames =="
force="$out.tmp/force_nanospring"
"$semvis" simulate scenarios/force_nanospring.json -o "$force" > /dev/null
"$semvis" track --se2 --camera "$force/camera.json" \
  --model "$out.tmp/models/probe.stl" --model "$out.tmp/models/cantilever.stl" \
  --ground-truth "$force/ground_truth.jsonl" -o "$out.tmp/force_poses.jsonl" "$force"/frame_*.tif > /dev/null
# The spring hangs from the cantilever's tip apex, model point (215, 0, -15) um.
force_summary=$("$semvis" force "$out.tmp/force_poses.jsonl" --stiffness 0.03 \
  --cantilever-point-um 215 0 -15 -o "$out.tmp/force")
k_s=$(grep -o '"stiffness_n_per_m":[^,}]*' <<< "$force_summary" | cut -d: -f2)
ci90=$(grep -o '"ci90":\[[^]]*\]' <<< "$force_summary" | cut -d: -f2 | tr -d '[]')
truth=$(grep -o 'k_s = [0-9.]* N/m' scenarios/force_nanospring.json | head -1 | cut -d' ' -f3)
awk -v k="$k_s" -v ci="$ci90" -v t="$truth" 'BEGIN { split(ci, c, ",");
  printf "spring stiffness %.5f N/m, 90%% CI [%.5f, %.5f] N/m; truth %.5f N/m (%+.2f%%); plot: force/force.png\n",
         k, c[1], c[2], t, 100 * (k - t) / t }'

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

echo "== the Python module (python/examples, headless matplotlib): simulate and track; reconstruct and calibrate a series =="
pymodule="$(cd "$build" && pwd)/python"
if PYTHONPATH="$pymodule" /usr/bin/python3 -c "import semvis" 2> /dev/null; then
  mkdir -p "$out.tmp/python"
  PYTHONPATH="$pymodule" MPLBACKEND=Agg /usr/bin/python3 python/examples/simulate_and_track.py -o "$out.tmp/python"
  if compgen -G "$real/*.jpg" > /dev/null; then
    PYTHONPATH="$pymodule" MPLBACKEND=Agg /usr/bin/python3 python/examples/reconstruct_series.py "$real" \
      -o "$out.tmp/python"
    # Target-free calibration of the same series (sec. 3.4; its tilts are not in the files: estimated).
    PYTHONPATH="$pymodule" MPLBACKEND=Agg /usr/bin/python3 python/examples/calibrate.py "$real" \
      -o "$out.tmp/python" 2> >(grep -v "levenberg_marquardt\|InitGoogleLogging" >&2)
  fi
else
  echo "(skipping the Python examples: the module is not built; configure with -DSEMVIS_BUILD_PYTHON=ON)"
fi

rm -rf "$out"
mv "$out.tmp" "$out"
echo "demo: results in $out/"

# The live viewer (issue 18, docs/viewer.md) on the demo's own session and reconstruction.
recon="$out/reconstruction_brassica"
[[ -d "$recon" ]] || recon="$out/reconstruction_pollen"
echo "demo: to watch and steer the live session and turn the reconstruction in a browser, run"
echo "  $semvis serve --scenario scenarios/gripper_rectangle.json --open $recon"
echo "and open http://127.0.0.1:8080/ (Ctrl-C stops the server)"
