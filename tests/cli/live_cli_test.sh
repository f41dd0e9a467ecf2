#!/usr/bin/env bash
# `semvis live` at the command line: bad input exits 2 with one line on stderr naming the input,
# leaving no output under a final name; a short ROI session writes complete poses.jsonl and
# frames.jsonl (no *.partial left) and a summary line with the issue's fields.
# Usage: live_cli_test.sh SEMVIS SOURCE_DIR
set -uo pipefail
semvis=$1
src=$2
scenario="$src/scenarios/gripper_rectangle.json"
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_live_cli.XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0

expect_usage() {  # NAME ARGS...: exit 2, exactly one stderr line, no outputs under final names
  local name=$1
  shift
  "$semvis" live "$@" > "$work/out" 2> "$work/err"
  local rc=$?
  local lines
  lines=$(grep -c . "$work/err")
  if [[ $rc -ne 2 || $lines -ne 1 ]]; then
    echo "FAIL $name: exit $rc, $lines stderr lines: $(head -c 300 "$work/err")"
    failures=$((failures + 1))
  elif compgen -G "$work/o/*" > /dev/null; then
    echo "FAIL $name: left $(ls "$work/o")"
    failures=$((failures + 1))
  else
    echo "ok   $name: $(cat "$work/err")"
  fi
}

printf '{"microscope": {"magnification": 200}, "bodies": []}' > "$work/no_bodies.json"
python_free_outside() {  # the gripper 5 mm to the side: out of the 500 um field
  awk '/"translation_um"/ { print "        \"translation_um\": [5000, -200, -25],"; skip = 4; next }
       skip > 0 { skip--; if ($0 ~ /\]/) skip = 0; next } { print }' "$scenario" > "$work/outside.json"
}
python_free_outside

expect_usage "zero duration" "$scenario" --duration 0 -o "$work/o"
expect_usage "negative duration" "$scenario" --duration -1 -o "$work/o"
expect_usage "nan duration" "$scenario" --duration nan -o "$work/o"
expect_usage "inf duration" "$scenario" --duration inf -o "$work/o"
expect_usage "text duration" "$scenario" --duration abc -o "$work/o"
expect_usage "missing scenario" "$work/none.json" -o "$work/o"
expect_usage "scenario without bodies" "$work/no_bodies.json" -o "$work/o"
expect_usage "body outside the field" "$work/outside.json" -o "$work/o"
expect_usage "unknown fault" "$scenario" --fault bogus:0.1 -o "$work/o"
expect_usage "fault probability above 1" "$scenario" --fault beam_blanked:2 -o "$work/o"
expect_usage "target rate without --roi" "$scenario" --target-hz 30 -o "$work/o"
expect_usage "negative target rate" "$scenario" --roi --target-hz -5 -o "$work/o"
expect_usage "unwritable output" "$scenario" -o /proc/semvis_nope/o

# A short ROI session with an unreachable target: one warning, runs at the best reachable rate.
if ! "$semvis" live "$scenario" --roi --target-hz 5000 --duration 0.3 --no-compute-time -o "$work/run" \
    > "$work/summary" 2> "$work/err"; then
  echo "FAIL short session: exit $?: $(cat "$work/err")"
  failures=$((failures + 1))
else
  for key in frames tracked_to_end mean_measured_hz mean_error_px max_error_px; do
    grep -q "\"$key\":" "$work/summary" || { echo "FAIL summary lacks $key"; failures=$((failures + 1)); }
  done
  grep -q '"target_reachable":false' "$work/summary" || { echo "FAIL summary: target_reachable not false"; failures=$((failures + 1)); }
  grep -q "out of reach" "$work/err" || { echo "FAIL no warning for the unreachable target"; failures=$((failures + 1)); }
  frames=$(grep -o '"frames":[0-9]*' "$work/summary" | cut -d: -f2)
  [[ $(wc -l < "$work/run/frames.jsonl") -eq $frames ]] || { echo "FAIL frames.jsonl lines != frames"; failures=$((failures + 1)); }
  [[ $(wc -l < "$work/run/poses.jsonl") -eq $((2 * frames)) ]] || { echo "FAIL poses.jsonl lines != 2 x frames"; failures=$((failures + 1)); }
  compgen -G "$work/run/*.partial" > /dev/null && { echo "FAIL a .partial file was left"; failures=$((failures + 1)); }
  grep -q '"error_px"' "$work/run/poses.jsonl" || { echo "FAIL poses.jsonl without error_px"; failures=$((failures + 1)); }
  echo "ok   short session: $frames frames"
fi

if [[ $failures -ne 0 ]]; then
  echo "$failures failure(s)"
  exit 1
fi
