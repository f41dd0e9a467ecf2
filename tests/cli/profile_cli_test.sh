#!/usr/bin/env bash
# `semvis profile` at the command line (issue 17, item 4): a float TIFF from another writer
# (Pillow: no semvis description, 1e5 pixels/cm = 100 nm) with a 1 um step at column 40 and a
# 10 nm sine ripple; the profile, Sa/Sq and the step height; bad input exits 2 with one line
# naming the input and writes no CSV.
# Usage: profile_cli_test.sh SEMVIS
set -uo pipefail
semvis=$1
py=/usr/bin/python3
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_profile_cli.XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0
fail() { echo "FAIL $*"; failures=$((failures + 1)); }

"$py" - "$work/step.tif" <<'PY' 2>/dev/null || { echo "cannot write the test TIFF with $py (PIL)"; exit 1; }
import sys
import numpy as np
from PIL import Image
z = np.zeros((50, 80), np.float32)
z[:, 40:] = 1e-6
z += (1e-8 * np.sin(np.arange(80)))[None, :].astype(np.float32)
Image.fromarray(z, mode="F").save(sys.argv[1], resolution=(1e5, 1e5), resolution_unit=3)
PY

# Profile to stdout: 80 samples, 100 nm apart, the step between u = 39 and 40.
"$semvis" profile "$work/step.tif" --from 0,25 --to 79,25 > "$work/p.csv" || fail "profile exit $?"
[[ $(wc -l < "$work/p.csv") -eq 81 ]] || fail "profile rows: $(wc -l < "$work/p.csv")"
"$py" - "$work/p.csv" <<'PY' || fail "profile values"
import sys, math
rows = [l.split(",") for l in open(sys.argv[1]).read().split()[1:]]
d = [float(r[0]) for r in rows]; z = [float(r[3]) for r in rows]
assert abs(d[-1] - 79e-7) < 1e-15, d[-1]
for u in (10, 39, 40, 70):
    want = (1e-6 if u >= 40 else 0) + 1e-8 * math.sin(u)
    assert abs(z[u] - want) < 1e-12, (u, z[u], want)
PY

# Roughness of the left half (the ripple: Sq 7.0 nm) and the step (1 um within 1 nm), as JSON.
"$semvis" profile "$work/step.tif" --region 0,0,30,49 --step 2,2,35,47 --step 45,2,77,47 \
  --from 0,0 --to 79,49 -o "$work/diag.csv" > "$work/m.json" || fail "measure exit $?"
"$py" - "$work/m.json" <<'PY' || fail "measurements: $(cat "$work/m.json")"
import sys, json
m = json.load(open(sys.argv[1]))
assert abs(m["pixel_size_m"] - 1e-7) < 1e-15
r = m["roughness"]; s = m["step_height"]
assert r["pixels"] == 31 * 50 and 6.5e-9 < r["sq_m"] < 7.5e-9 and r["sa_m"] < r["sq_m"], r
assert abs(s["height_m"] - 1e-6) < 1e-9, s
assert m["profile"]["samples"] == 93  # floor(hypot(79, 49)) + 1, m["profile"]
PY
[[ -s $work/diag.csv ]] || fail "no profile CSV"

expect_usage() {  # NAME COMMAND ARGS...: exit 2, one stderr line naming NEEDLE, no CSV
  local name=$1 needle=$2
  shift 2
  rm -f "$work/bad.csv"
  "$semvis" "$@" > /dev/null 2> "$work/err"
  local rc=$?
  if [[ $rc -ne 2 || $(grep -c . "$work/err") -ne 1 ]] || ! grep -q -- "$needle" "$work/err"; then
    fail "$name: exit $rc: $(head -c 300 "$work/err")"
  elif [[ -e $work/bad.csv ]]; then
    fail "$name: wrote a CSV"
  else
    echo "ok   $name: $(cat "$work/err")"
  fi
}
expect_usage missing "missing.tif" profile "$work/missing.tif" --region 0,0,1,1
printf 'not a tiff' > "$work/text.tif"
expect_usage not_tiff "text.tif" profile "$work/text.tif" --from 0,0 --to 1,1 -o "$work/bad.csv"
expect_usage outside "step.tif" profile "$work/step.tif" --from 0,0 --to 80,0 -o "$work/bad.csv"
expect_usage region "leaves" profile "$work/step.tif" --region 0,0,100,1
expect_usage one_step "--step" profile "$work/step.tif" --step 0,0,5,5
expect_usage overlap "overlap" profile "$work/step.tif" --step 0,0,10,10 --step 5,5,20,20
expect_usage bad_pair "--from" profile "$work/step.tif" --from 1,a --to 2,2
expect_usage nothing "nothing to measure" profile "$work/step.tif"

[[ $failures -eq 0 ]] && echo "all passed"
exit $((failures > 0))
