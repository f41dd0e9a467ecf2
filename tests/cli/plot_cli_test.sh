#!/usr/bin/env bash
# `semvis plot` and its figures: with /usr/bin/python3 and matplotlib the PNG is plots.py's
# (1400 px wide with the truth's error column, 700 without) and nothing is warned; without Python
# (SEMVIS_PYTHON, SEMVIS_PLOTS_PY pointing nowhere, a plots.py that fails or hangs past
# SEMVIS_PLOTS_TIMEOUT_S) one warning line and the raster figure (960 px wide); bad input exits 2
# with one line and writes nothing; a short `semvis live` session writes each pose's truth and its
# rates and trajectory figures draw.
# Usage: plot_cli_test.sh SEMVIS SOURCE_DIR
set -uo pipefail
semvis=$1
src=$2
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_plot_cli.XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0
fail() {
  echo "FAIL $1"
  failures=$((failures + 1))
}
png_width() { od -An -tu1 -j16 -N4 "$1" | awk '{ print $1 * 16777216 + $2 * 65536 + $3 * 256 + $4 }'; }

# Two bodies, three frames, with covariances; the simulator's ground truth for them.
for f in 0 1 2; do
  for b in 0 1; do
    printf '{"frame":%d,"body":%d,"rotation":[[1,0,0],[0,1,0],[0,0,1]],"translation":[%s,-2e-4,0.05],"covariance":[[1e-14,0,0,0,0,0],[0,1e-14,0,0,0,0],[0,0,1e-12,0,0,0],[0,0,0,1e-6,0,0],[0,0,0,0,1e-6,0],[0,0,0,0,0,1e-6]],"status":"ok"}\n' \
      "$f" "$b" "$f.0e-5"
  done
done > "$work/poses.jsonl"
for f in 0 1 2; do
  for name in left right; do
    printf '{"frame":%d,"body":"%s","time_s":%s,"pose":{"rotation":[[1,0,0],[0,1,0],[0,0,1]],"translation":[%s,-2e-4,0.05]}}\n' \
      "$f" "$name" "0.$f" "$f.1e-5"
  done
done > "$work/gt.jsonl"

expect_figure() {  # NAME WIDTH WARNINGS ENV... -- ARGS...: exit 0, a PNG of WIDTH px, WARNINGS stderr lines
  local name=$1 width=$2 warnings=$3
  shift 3
  local envs=()
  while [[ $1 != -- ]]; do envs+=("$1"); shift; done
  shift
  rm -f "$work/out.png"
  env "${envs[@]}" "$semvis" plot "$@" -o "$work/out.png" > /dev/null 2> "$work/err"
  local rc=$? lines
  lines=$(grep -c . "$work/err")
  if [[ $rc -ne 0 || ! -s $work/out.png ]]; then
    fail "$name: exit $rc, $(head -c 300 "$work/err")"
  elif [[ $(png_width "$work/out.png") -ne $width || $lines -ne $warnings ]]; then
    fail "$name: $(png_width "$work/out.png") px wide (expected $width), $lines warning lines: $(head -c 300 "$work/err")"
  elif [[ $warnings -gt 0 ]] && ! grep -q "drawn without matplotlib" "$work/err"; then
    fail "$name: the warning does not say the figure is the raster one: $(cat "$work/err")"
  else
    echo "ok   $name: $(png_width "$work/out.png") px $(cat "$work/err")"
  fi
}

expect_figure "matplotlib with the truth" 1400 0 SEMVIS_UNUSED=1 -- "$work/poses.jsonl" --ground-truth "$work/gt.jsonl"
expect_figure "matplotlib without the truth" 700 0 SEMVIS_UNUSED=1 -- "$work/poses.jsonl"
expect_figure "no python" 960 1 SEMVIS_PYTHON="$work/no/python3" -- "$work/poses.jsonl"
expect_figure "no plots.py" 960 1 SEMVIS_PLOTS_PY="$work/no/plots.py" -- "$work/poses.jsonl"
printf 'import sys\nprint("plots.py: needs numpy and matplotlib: none here", file=sys.stderr)\nsys.exit(3)\n' > "$work/fails.py"
expect_figure "plots.py without matplotlib" 960 1 SEMVIS_PLOTS_PY="$work/fails.py" -- "$work/poses.jsonl"
if ! grep -q "needs numpy and matplotlib: none here" "$work/err"; then
  fail "the warning does not carry plots.py's own line: $(cat "$work/err")"
fi

printf 'import time\ntime.sleep(60)\n' > "$work/hangs.py"
start=$SECONDS
expect_figure "plots.py that hangs, killed" 960 1 SEMVIS_PLOTS_PY="$work/hangs.py" SEMVIS_PLOTS_TIMEOUT_S=0.5 -- "$work/poses.jsonl"
grep -q "killed after 0.5 s" "$work/err" || fail "the warning does not say the script was killed: $(cat "$work/err")"
[[ $((SECONDS - start)) -lt 30 ]] || fail "the hanging plots.py was not killed"
expect_figure "bad timeout" 960 1 SEMVIS_PLOTS_TIMEOUT_S=soon -- "$work/poses.jsonl"

# A short live session: its poses carry the simulator's truth, and both live figures draw.
if "$semvis" live "$src/scenarios/gripper_rectangle.json" --roi --duration 0.3 -o "$work/live" > /dev/null 2> "$work/err"; then
  /usr/bin/python3 -c 'import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
assert rows and all(set(r["truth"]) == {"rotation", "translation"} for r in rows), rows[0]' "$work/live/poses.jsonl" \
    || fail "live poses.jsonl lines without \"truth\""
  expect_figure "live rates (Fig. 4.12)" 1000 0 SEMVIS_UNUSED=1 -- --kind rates "$work/live/frames.jsonl"
  expect_figure "live trajectory (Fig. 4.11)" 1000 0 SEMVIS_UNUSED=1 -- --kind trajectory "$work/live/poses.jsonl"
else
  fail "semvis live: $(head -c 300 "$work/err")"
fi

expect_usage() {  # NAME ARGS...: exit 2, one stderr line, no PNG
  local name=$1
  shift
  rm -f "$work/out.png"
  "$semvis" plot "$@" -o "$work/out.png" > /dev/null 2> "$work/err"
  local rc=$? lines
  lines=$(grep -c . "$work/err")
  if [[ $rc -ne 2 || $lines -ne 1 || -e $work/out.png ]]; then
    fail "$name: exit $rc, $lines stderr lines, png $([[ -e $work/out.png ]] && echo written || echo absent): $(head -c 300 "$work/err")"
  else
    echo "ok   $name: $(cat "$work/err")"
  fi
}
printf '{"frame":0,"body":0}\n' > "$work/no_pose.jsonl"
printf '{"frame":0,"body":"left"}\n' > "$work/bad_gt.jsonl"
expect_usage "missing file" "$work/none.jsonl"
expect_usage "no pose" "$work/no_pose.jsonl"
expect_usage "bad ground truth" "$work/poses.jsonl" --ground-truth "$work/bad_gt.jsonl"
expect_usage "ground truth for rates" --kind rates "$work/poses.jsonl" --ground-truth "$work/gt.jsonl"

if [[ $failures -gt 0 ]]; then
  echo "$failures failure(s)"
  exit 1
fi
echo "all passed"
