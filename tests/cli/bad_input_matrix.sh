#!/usr/bin/env bash
# The CLI bad-input matrix (issue 16, item 8): every subcommand with missing, empty, truncated,
# wrong-type, NaN / huge, directory-instead-of-file and unwritable-output inputs. Each case must
#   - exit with its code (2 for bad input or usage, 1 for a failure at run time),
#   - print exactly one line on stderr, and that line names the input (a given substring),
#   - leave no output under its final name,
#   - finish within 10 s and stay under 1 GB of memory (the decompression bombs and unbounded
#     sizes of the issue).
# A subcommand of `semvis --help` without a case here fails the test, so a new subcommand must
# bring its cases.
#
# Usage: bad_input_matrix.sh SEMVIS_BINARY SOURCE_DIR
set -uo pipefail
semvis=$1
source=$2
real="$source/../shared/data/real/brassica"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work" || exit 1

# ---- inputs ----------------------------------------------------------------------------------
: > empty
mkdir adir
printf '\x00\x01\x02garbage\xff\xfe\n' > garbage
printf 'not json at all' > notjson.json
printf '{"fu": 1e999}' > huge.json
"$semvis" model probe -o probe.stl > /dev/null 2>&1
# One real simulated frame with its camera and truth, for the tracker's cases.
"$semvis" simulate "$source/scenarios/gripper_static_200x.json" --frames 1 -o sim > /dev/null 2>&1
"$semvis" model gripper -o gripper.stl > /dev/null 2>&1
printf '{"spacing_px": 1e-9}' > options_tiny.json
python3 - "$source" <<'PY'
import struct, sys
src = sys.argv[1]
png = bytearray(open(src + "/fuzz/corpus/image/gray8.png", "rb").read())
png[16:24] = struct.pack(">II", 65000, 65000)
open("bomb.png", "wb").write(png)
jpg = bytearray(open(src + "/fuzz/corpus/image/grey.jpg", "rb").read())
i = jpg.find(b"\xff\xc0")
jpg[i + 5:i + 9] = struct.pack(">HH", 30000, 30000)
open("bomb.jpg", "wb").write(jpg)
open("truncated.jpg", "wb").write(open(src + "/fuzz/corpus/image/rgb.jpg", "rb").read()[:200])
PY
cp "$source/fuzz/regressions/sem_tiff/claims_40000x40000.tif" bomb.tif
cp "$source/fuzz/corpus/image/gray8.png" ok.png
python3 -c "open('zeros.txt', 'w').write('0 0 0\n' * 6)"
python3 -c "open('ones.txt', 'w').write('1 2 3\n' * 6)"
printf 'P5 1 1 255\n\x80' > one_px.pgm
mkdir -p clash && mkdir clash/points.ply  # a folder where reconstruct writes a file
printf '{"frame": 0, "bodies": [' > poses_cut.jsonl
printf '{"rotation_vector": [0, 0, 0], "translation": [0, 0, 0.01]}' > pose.json
printf '{"rotation_vector": [0, 0, 1e999], "translation": [0, 0, 0.01]}' > pose_huge.json
unwritable="$work/empty/out"   # the parent is a file: ENOTDIR, whoever runs the test
scenario="$source/scenarios/gripper_static_200x.json"

# ---- the matrix ------------------------------------------------------------------------------
# case NAME EXIT NAMES OUTPUT -- ARGS...: OUTPUT is a path that must not exist afterwards ("-":
# none); NAMES is a substring the one stderr line must contain.
failures=0
cases=0
covered=" "
run_case() {
  local name=$1 want=$2 names=$3 output=$4
  shift 5
  cases=$((cases + 1))
  covered+="$1 "
  rm -rf out.* 2> /dev/null
  timeout -k 2 10 /usr/bin/time -f %M -o rss.txt "$semvis" "$@" > stdout.txt 2> stderr.txt
  local rc=$?
  local rss_kb
  rss_kb=$(tail -1 rss.txt 2> /dev/null | grep -Eo '^[0-9]+$' || echo 0)
  local lines
  lines=$(grep -c '' stderr.txt)
  local problem=""
  if [[ $rc -eq 124 || $rc -eq 137 ]]; then
    problem="ran past 10 s"
  elif [[ $rc -ne $want ]]; then
    problem="exit $rc, expected $want"
  elif [[ $lines -ne 1 ]]; then
    problem="$lines lines on stderr, expected 1"
  elif ! grep -qF -- "$names" stderr.txt; then
    problem="stderr does not name '$names'"
  elif [[ $output != "-" && -e $output ]]; then
    problem="left $output behind"
  elif [[ $rss_kb -gt 1048576 ]]; then
    problem="peak RSS $((rss_kb / 1024)) MB, over 1 GB"
  fi
  if [[ -n $problem ]]; then
    failures=$((failures + 1))
    echo "FAIL $name: $problem: semvis $*"
    sed 's/^/    stderr: /' stderr.txt | head -5
  fi
}

# camera
run_case camera-nan 2 "--magnification" - -- camera --magnification nan --working-distance 0.01
run_case camera-huge 2 "--magnification" - -- camera --magnification 1e308 --working-distance 0.01 --width 512 --height 512
run_case camera-text 2 "--width" - -- camera --magnification 500 --working-distance 0.01 --width abc
# scan-time
run_case scan-time-nan 2 "--dwell-ns" - -- scan-time --width 100 --height 100 --dwell-ns nan
run_case scan-time-regions 2 "--regions" - -- scan-time --width 100 --height 100 --dwell-ns 250 --regions 400000000
# info
run_case info-missing 2 "nothere.tif" - -- info nothere.tif
run_case info-empty 2 "empty" - -- info empty
run_case info-dir 2 "adir" - -- info adir
run_case info-garbage 2 "garbage" - -- info garbage
run_case info-png-bomb 2 "bomb.png" - -- info bomb.png
run_case info-jpeg-bomb 2 "bomb.jpg" - -- info bomb.jpg
run_case info-tiff-bomb 2 "bomb.tif" - -- info bomb.tif
run_case info-truncated 2 "truncated.jpg" - -- info truncated.jpg
# model
run_case model-unknown 2 "warp" - -- model warp -o out.stl
run_case model-unwritable 2 "$unwritable" "$unwritable.stl" -- model probe -o "$unwritable.stl"
run_case model-gripper-unwritable 2 "$unwritable" - -- model gripper -o "$unwritable.stl"
run_case model-mask-missing 2 "nomask.png" out.stl -- model from-mask --mask nomask.png --pixel-size 1e-6 --thickness 1e-6 -o out.stl
run_case model-mask-bomb 2 "bomb.png" out.stl -- model from-mask --mask bomb.png --pixel-size 1e-6 --thickness 1e-6 -o out.stl
# mesh-info
run_case mesh-info-empty 2 "empty" - -- mesh-info empty
run_case mesh-info-dir 2 "adir" - -- mesh-info adir
run_case mesh-info-garbage 2 "garbage" - -- mesh-info garbage
# track
track=(track --camera sim/camera.json --model gripper_left.stl --model gripper_right.stl
       --ground-truth sim/ground_truth.jsonl)
run_case track-bad-image 2 "truncated.jpg" out.jsonl -- "${track[@]}" -o out.jsonl sim/frame_0000.tif truncated.jpg
run_case track-bad-image-overlay 2 "truncated.jpg" out.overlay -- "${track[@]}" -o out.jsonl --overlay out.overlay \
  sim/frame_0000.tif truncated.jpg
run_case track-camera-notjson 2 "notjson.json" out.jsonl -- track --camera notjson.json --model probe.stl \
  --init pose.json -o out.jsonl sim/frame_0000.tif
run_case track-camera-huge 2 "huge.json" out.jsonl -- track --camera huge.json --model probe.stl --init pose.json \
  -o out.jsonl sim/frame_0000.tif
run_case track-pose-huge 2 "pose_huge.json" out.jsonl -- track --camera sim/camera.json --model probe.stl \
  --init pose_huge.json -o out.jsonl sim/frame_0000.tif
run_case track-model-dir 2 "adir" out.jsonl -- track --camera sim/camera.json --model adir --init pose.json \
  -o out.jsonl sim/frame_0000.tif
run_case track-options-tiny 2 "spacing_px" out.jsonl -- "${track[@]}" --options options_tiny.json -o out.jsonl sim/frame_0000.tif
run_case track-options-notjson 2 "notjson.json" out.jsonl -- "${track[@]}" --options notjson.json -o out.jsonl sim/frame_0000.tif
run_case track-unwritable 2 "$unwritable" - -- "${track[@]}" -o "$unwritable.jsonl" sim/frame_0000.tif
run_case track-summary-unwritable 2 "$unwritable" out.jsonl -- "${track[@]}" -o out.jsonl --summary "$unwritable.txt" sim/frame_0000.tif
# live
run_case live-nan 2 "--duration" out.live -- live "$scenario" --duration nan -o out.live
run_case live-scenario-garbage 2 "garbage" out.live -- live garbage --duration 0.1 -o out.live
run_case live-unwritable 2 "$unwritable" - -- live "$scenario" --duration 0.1 -o "$unwritable"
# plot
run_case plot-dev-zero 2 "/dev/zero" out.png -- plot /dev/zero -o out.png
run_case plot-cut 2 "poses_cut.jsonl" out.png -- plot poses_cut.jsonl -o out.png
run_case plot-dir 2 "adir" out.png -- plot adir -o out.png
# force
run_case force-missing 2 "nothere.jsonl" out.force -- force nothere.jsonl --stiffness 0.03 -o out.force
run_case force-nan 2 "--stiffness" out.force -- force poses_cut.jsonl --stiffness nan -o out.force
# simulate
run_case simulate-garbage 2 "garbage" out.sim -- simulate garbage -o out.sim
run_case simulate-huge-json 2 "huge.json" out.sim -- simulate huge.json -o out.sim
run_case simulate-dwell-nan 2 "--dwell-ns" out.sim -- simulate "$scenario" --dwell-ns nan -o out.sim
run_case simulate-sheet-unwritable 2 "$unwritable" out.sim -- simulate "$scenario" --frames 1 -o out.sim \
  --contact-sheet "$unwritable.png"
run_case simulate-seed-negative 2 "--seed" out.sim -- simulate "$scenario" --seed -1 -o out.sim
# factorize
run_case factorize-garbage 2 "garbage" out.json -- factorize --measurements garbage --mask garbage --rank 3 -o out.json
run_case factorize-missing 2 "nothere.txt" out.json -- factorize --measurements nothere.txt --mask ones.txt --rank 3 \
  -o out.json
run_case factorize-restarts 2 "--restarts" out.json -- factorize --measurements ones.txt --mask ones.txt --rank 3 \
  --restarts 1000000000 -o out.json
run_case factorize-zero-mask 2 "zeros.txt" out.json -- factorize --measurements ones.txt --mask zeros.txt --rank 2 \
  -o out.json
# reconstruct
run_case reconstruct-truncated 2 "truncated.jpg" out.rec -- reconstruct -o out.rec ok.png ok.png truncated.jpg
run_case reconstruct-bomb 2 "bomb.png" out.rec -- reconstruct -o out.rec ok.png ok.png bomb.png
run_case reconstruct-one 2 "image" out.rec -- reconstruct -o out.rec ok.png
run_case reconstruct-dir 2 "adir" out.rec -- reconstruct -o out.rec ok.png ok.png adir
run_case reconstruct-one-pixel 2 "one_px.pgm" out.rec -- reconstruct -o out.rec one_px.pgm one_px.pgm one_px.pgm
run_case reconstruct-clash 2 "points.ply" - -- reconstruct -o clash ok.png ok.png ok.png
run_case reconstruct-unwritable 2 "$unwritable" - -- reconstruct -o "$unwritable" ok.png ok.png ok.png
# calibrate
run_case calibrate-dir 2 "adir" out.calib -- calibrate -o out.calib adir adir adir
run_case calibrate-truncated 2 "truncated.jpg" out.calib -- calibrate -o out.calib ok.png ok.png truncated.jpg
# drift
run_case drift-missing 2 "nothere.png" out.drift -- drift -o out.drift ok.png ok.png nothere.png --interval-s 1
run_case drift-interval-nan 2 "--interval-s" out.drift -- drift -o out.drift ok.png ok.png ok.png --interval-s nan
# optics-fit
run_case optics-fit-garbage 2 "garbage" out.optics -- optics-fit -o out.optics garbage
run_case optics-fit-dir 2 "adir" out.optics -- optics-fit -o out.optics adir
# serve (each case ends before the server would start; a port in use is a run-time failure)
python3 -c "
import socket, time
s = socket.socket(); s.bind(('127.0.0.1', 0)); s.listen(1)
open('busy_port', 'w').write(str(s.getsockname()[1])); time.sleep(600)" &
busy_pid=$!
for _ in $(seq 50); do [[ -s busy_port ]] && break; sleep 0.1; done
run_case serve-scenario-missing 2 "nothere.json" - -- serve --scenario nothere.json --port 0
run_case serve-scenario-garbage 2 "garbage" - -- serve --scenario garbage --port 0
run_case serve-replay-empty 2 "adir" - -- serve --replay adir --camera sim/camera.json --model probe.stl \
  --init pose.json --port 0
run_case serve-open-file 2 "garbage" - -- serve --scenario "$scenario" --open garbage --port 0
run_case serve-port-range 2 "port 70000" - -- serve --scenario "$scenario" --port 70000
run_case serve-port-busy 1 "$(cat busy_port)" - -- serve --scenario "$scenario" --port "$(cat busy_port)"
kill "$busy_pid" 2> /dev/null
# dense
run_case dense-missing 2 "nothere" - -- dense nothere
run_case dense-file 2 "garbage" - -- dense garbage
run_case dense-empty-dir 2 "adir" - -- dense adir
# profile
run_case profile-missing 2 "nothere.tif" - -- profile nothere.tif --from 0,0 --to 5,5
run_case profile-garbage 2 "garbage" - -- profile garbage --from 0,0 --to 5,5
run_case profile-dir 2 "adir" - -- profile adir --from 0,0 --to 5,5
run_case profile-tiff-bomb 2 "bomb.tif" - -- profile bomb.tif --from 0,0 --to 5,5
run_case profile-not-float 2 "ok.png" - -- profile ok.png --from 0,0 --to 5,5

# Every subcommand has a case.
subcommands=$("$semvis" --help 2>&1 | awk '/^ *[a-z][a-z-]+  /{print $1}')
for sub in $subcommands; do
  if [[ $covered != *" $sub "* ]]; then
    failures=$((failures + 1))
    echo "FAIL coverage: subcommand '$sub' has no case in $(basename "$0")"
  fi
done
echo "bad_input_matrix: $cases cases over $(wc -w <<< "$subcommands") subcommands, $failures failure(s)"
[[ $failures -eq 0 ]]
