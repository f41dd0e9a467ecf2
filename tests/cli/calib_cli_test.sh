#!/usr/bin/env bash
# `semvis drift`, `semvis optics-fit` and `--calibration` at the command line (issue 14): bad
# input exits 2 with one line on stderr naming the input and leaves no output file; a drift
# series of the simulator (10 nm/min, scenarios/drift_10000x.json) and 12 synthetic calibrations
# (scripts/calib_synthetic.py, one outlier) give the summary's fields and numbers; a calib.json of
# another image size fed to track and simulate is one clear line, exit 2.
# Usage: calib_cli_test.sh SEMVIS SOURCE_DIR
set -uo pipefail
semvis=$1
src=$2
py=/usr/bin/python3
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_calib_cli.XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0

expect_usage() {  # NAME OUTPUT COMMAND ARGS...: exit 2, one stderr line, OUTPUT not written
  local name=$1 output=$2
  shift 2
  "$semvis" "$@" > "$work/out" 2> "$work/err"
  local rc=$?
  local lines
  lines=$(grep -c . "$work/err")
  if [[ $rc -ne 2 || $lines -ne 1 ]]; then
    echo "FAIL $name: exit $rc, $lines stderr lines: $(head -c 300 "$work/err")"
    failures=$((failures + 1))
  elif [[ -e $output ]]; then
    echo "FAIL $name: wrote $output"
    failures=$((failures + 1))
  else
    echo "ok   $name: $(cat "$work/err")"
  fi
}

check() {  # NAME PYTHON-EXPRESSION (on j, the JSON file $3)
  if "$py" -c "import json,sys; j=json.load(open(sys.argv[1])); sys.exit(0 if ($2) else 1)" "$3"; then
    echo "ok   $1"
  else
    echo "FAIL $1: $2 on $3"
    failures=$((failures + 1))
  fi
}

# A drift series: 11 frames a minute apart at 10,000x (512 px), 10 nm/min along (0.8, 0.6).
"$semvis" simulate "$src/scenarios/drift_10000x.json" -o "$work/series" > /dev/null 2>&1 ||
  { echo "FAIL simulate drift_10000x.json"; exit 1; }
frames=("$work"/series/frame_*.tif)
cp "${frames[0]}" "$work/lonely.tif"
"$semvis" model specimen -o "$work/specimen.stl" > /dev/null 2>&1

expect_usage "drift: two images" "$work/d.json" drift "${frames[0]}" "${frames[1]}" -o "$work/d.json"
expect_usage "drift: missing image" "$work/d.json" drift "${frames[@]:0:3}" "$work/none.tif" -o "$work/d.json"
expect_usage "drift: no frame times" "$work/d.json" drift "${frames[0]}" "${frames[1]}" "$work/lonely.tif" -o "$work/d.json"
expect_usage "drift: times count" "$work/d.json" drift "${frames[@]:0:3}" --times 0,60 -o "$work/d.json"
expect_usage "drift: times decrease" "$work/d.json" drift "${frames[@]:0:3}" --times 0,60,30 -o "$work/d.json"
expect_usage "drift: zero interval" "$work/d.json" drift "${frames[@]:0:3}" --interval-s 0 -o "$work/d.json"
expect_usage "drift: one tile" "$work/d.json" drift "${frames[@]:0:3}" --tiles 1 -o "$work/d.json"
for k in 0 1 2; do  # a flat field: 128 x 128 grey PGMs of one value
  { printf 'P5\n128 128\n255\n'; head -c 16384 /dev/zero | tr '\0' '\200'; } > "$work/flat_$k.pgm"
done
expect_usage "drift: flat field" "$work/d.json" drift "$work"/flat_*.pgm --interval-s 60 -o "$work/d.json"
expect_usage "drift: not an image" "$work/d.json" drift "${frames[@]:0:2}" "$src/scenarios/drift_10000x.json" \
  --interval-s 60 -o "$work/d.json"

"$semvis" drift "${frames[@]}" -o "$work/drift.json" --corrected "$work/corrected" > "$work/summary.json" 2> "$work/err"
rc=$?
if [[ $rc -ne 0 ]]; then
  echo "FAIL drift on the series: exit $rc: $(cat "$work/err")"
  failures=$((failures + 1))
else
  check "drift: summary is one JSON line with the verdicts" \
    "j['frames'] == 11 and j['time_source'] == 'line files' and j['uniform'] and j['linear']" "$work/summary.json"
  check "drift: 10 nm/min within 5%" "abs(j['speed_nm_per_min'] - 10) < 0.5" "$work/drift.json"
  check "drift: direction (0.8, 0.6) within 5%" \
    "abs(j['rate_nm_per_min'][0] - 8) < 0.5 and abs(j['rate_nm_per_min'][1] - 6) < 0.5" "$work/drift.json"
  check "drift: 16 tiles and 11 frames" "len(j['tiles']) == 16 and len(j['frames']) == 11" "$work/drift.json"
  n=$(ls "$work"/corrected/*.tif 2> /dev/null | wc -l)
  if [[ $n -eq 11 ]]; then echo "ok   drift: 11 corrected frames"; else echo "FAIL drift: $n corrected frames"; failures=$((failures + 1)); fi
  "$semvis" drift "$work"/corrected/*.tif --interval-s 60 -o "$work/after.json" > /dev/null 2>&1
  check "drift: the corrected series drifts < 0.02 px/min" "j['speed_px_per_min'] < 0.02" "$work/after.json"
fi

# optics-fit on 12 synthetic calibrations, one 5% off.
"$py" "$src/scripts/calib_synthetic.py" "$work/calibs" --outlier 4 --relative-sigma 0.002 > /dev/null
calibs=("$work"/calibs/calib_*.json)
expect_usage "optics-fit: eleven calibrations" "$work/o.json" optics-fit "${calibs[@]:0:11}" -o "$work/o.json"
expect_usage "optics-fit: missing file" "$work/o.json" optics-fit "${calibs[@]}" "$work/none.json" -o "$work/o.json"
printf '{"regime": "perspective"}' > "$work/broken.json"
expect_usage "optics-fit: broken calibration" "$work/o.json" optics-fit "${calibs[@]}" "$work/broken.json" -o "$work/o.json"
expect_usage "optics-fit: bad confidence" "$work/o.json" optics-fit "${calibs[@]}" --confidence 2 -o "$work/o.json"
"$py" - "${calibs[0]}" "$work/no_wd.json" <<'EOF'
import json, sys
j = json.load(open(sys.argv[1])); j["working_distance_m"] = None; json.dump(j, open(sys.argv[2], "w"))
EOF
expect_usage "optics-fit: no working distance" "$work/o.json" optics-fit "${calibs[@]}" "$work/no_wd.json" -o "$work/o.json"

if "$semvis" optics-fit "${calibs[@]}" -o "$work/optics.json" > "$work/summary.json" 2> "$work/err"; then
  check "optics-fit: one outlier flagged, the 5% one (75x, WD 15 mm)" \
    "j['outliers'] == 1 and j['dof'] == 9 and [c['file'].split('/')[-1] for c in j['calibrations'] if c['outlier']] == ['calib_75x_wd15.json']" \
    "$work/optics.json"
  check "optics-fit: lambda and d_o within 1% and inside their 95% intervals" \
    "abs(j['lambda_per_m'] * 0.1143 - 1) < 0.01 and abs(j['offset_m'] / 0.040 - 1) < 0.01 and \
     j['lambda_ci_per_m'][0] <= 1 / 0.1143 <= j['lambda_ci_per_m'][1] and j['offset_ci_m'][0] <= 0.040 <= j['offset_ci_m'][1]" \
    "$work/optics.json"
  check "optics-fit: summary line" "j['calibrations'] == 12 and j['outliers'] == 1" "$work/summary.json"
else
  echo "FAIL optics-fit: $(cat "$work/err")"
  failures=$((failures + 1))
fi

# --calibration: an optics.json feeds simulate; a calib.json of another size is one clear line.
if "$semvis" simulate "$src/scenarios/drift_10000x.json" --frames 1 --calibration "$work/optics.json" \
     -o "$work/with_optics" > /dev/null 2> "$work/err"; then
  echo "ok   simulate --calibration optics.json"
else
  echo "FAIL simulate --calibration optics.json: $(cat "$work/err")"
  failures=$((failures + 1))
fi
expect_usage "simulate: calib.json of 1000x1000 for 512x512" "$work/sim/frame_0000.tif" \
  simulate "$src/scenarios/drift_10000x.json" --calibration "${calibs[0]}" -o "$work/sim"
expect_usage "simulate: not a calibration" "$work/sim/frame_0000.tif" \
  simulate "$src/scenarios/drift_10000x.json" --calibration "$src/scenarios/drift_10000x.json" -o "$work/sim"
printf '{"rotation": [[1, 0, 0], [0, -1, 0], [0, 0, -1]], "translation": [0, 0, 0.05]}' > "$work/init.json"
expect_usage "track: calib.json of 1000x1000 for 512x512 images" "$work/poses.jsonl" \
  track --calibration "${calibs[0]}" --model "$work/specimen.stl" --init "$work/init.json" \
  -o "$work/poses.jsonl" "${frames[@]:0:2}"
expect_usage "track: --camera and --calibration" "$work/poses.jsonl" \
  track --calibration "$work/optics.json" --camera "$work/series/camera.json" --model "$work/specimen.stl" \
  --init "$work/init.json" -o "$work/poses.jsonl" "${frames[@]:0:2}"
expect_usage "reconstruct: calib.json of 1000x1000 for 512x512 images" "$work/rec/points.ply" \
  reconstruct --camera perspective --calibration "${calibs[0]}" -o "$work/rec" "${frames[@]:0:3}"

if [[ $failures -ne 0 ]]; then
  echo "$failures failures"
  exit 1
fi
echo "all passed"
