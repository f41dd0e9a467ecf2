#!/usr/bin/env bash
# `semvis calibrate` at the command line: bad input exits 2 with one stderr line naming the input
# and writes no calib.json; a simulated 4-frame tilt series (semvis simulate) calibrates, writes a
# calib.json that names every frame, and prints a one-line summary with the regime.
# Usage: calibrate_cli_test.sh SEMVIS SOURCE_DIR
set -uo pipefail
semvis=$1
src=$2
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_calibrate_cli.XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0

expect_usage() {  # NAME ARGS...: exit 2, one stderr line, no calib.json
  local name=$1
  shift
  "$semvis" calibrate "$@" -o "$work/calib.json" > "$work/out" 2> "$work/err"
  local rc=$?
  local lines
  lines=$(grep -c . "$work/err")
  if [[ $rc -ne 2 || $lines -ne 1 || -e "$work/calib.json" ]]; then
    echo "FAIL $name: exit $rc, $lines stderr lines: $(head -c 300 "$work/err")"
    failures=$((failures + 1))
  else
    echo "ok   $name: $(cat "$work/err")"
  fi
}

# The 100x specimen at 400 px and a 100 us slow scan (16 s a frame; the stage steps every 30 s).
sed -e 's/"width": 1000/"width": 400/; s/"height": 1000/"height": 400/' \
    -e 's/"dwell_ns": 2000/"dwell_ns": 100000/; s/"step_period_s": 2.0/"step_period_s": 30.0/' \
    -e 's/"frame_interval_s": 2.0/"frame_interval_s": 30.0/' \
    "$src/scenarios/specimen_tilt_100x_wd15.json" > "$work/series.json"
"$semvis" simulate "$work/series.json" --frames 4 -o "$work/sim" > /dev/null 2>&1 ||
  { echo "FAIL simulate"; exit 1; }
mapfile -t frames < <(ls "$work"/sim/*.tif)
if [[ ${#frames[@]} -lt 4 ]]; then echo "FAIL simulate wrote ${#frames[@]} frames"; exit 1; fi
printf 'P5\n8 8\n255\n' > "$work/flat.pgm"
head -c 64 /dev/zero | tr '\0' '\200' >> "$work/flat.pgm"
printf 'P5\n9 8\n255\n' > "$work/other.pgm"
head -c 72 /dev/urandom >> "$work/other.pgm"

expect_usage "two images" "${frames[0]}" "${frames[1]}"
expect_usage "missing file" "${frames[0]}" "${frames[1]}" "$work/none.tif"
expect_usage "sizes differ" "${frames[0]}" "${frames[1]}" "$work/other.pgm"
expect_usage "flat field" "$work/flat.pgm" "$work/flat.pgm" "$work/flat.pgm"
expect_usage "tilt count" "${frames[@]}" --tilts 1,2
expect_usage "bad tilts" "${frames[@]}" --tilts a,b,c,d

"$semvis" calibrate "${frames[@]}" --tilts -6,-3,0,3 -o "$work/calib.json" > "$work/out" 2> "$work/err"
rc=$?
if [[ $rc -ne 0 || $(grep -c . "$work/out") -ne 1 ]] || ! grep -Eq '"regime":"(perspective|parallel)"' "$work/out" ||
   ! grep -q '"tilt_source": "given"' "$work/calib.json" ||
   [[ $(grep -c '"file"' "$work/calib.json") -ne 4 ]]; then
  echo "FAIL calibrate: exit $rc: $(cat "$work/out") $(tail -2 "$work/err")"
  failures=$((failures + 1))
else
  echo "ok   calibrate: $(cat "$work/out")"
fi
exit $((failures > 0))
