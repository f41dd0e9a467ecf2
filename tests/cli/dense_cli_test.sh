#!/usr/bin/env bash
# `semvis dense` at the command line (issue 17): bad input exits 2 with one stderr line and
# writes no dense.ply; a stopped run leaves no dense.ply; the real brassica and pollen-a series
# (semvis reconstruct, then semvis dense) give >= 300,000 points with a mean reprojection
# consistency <= 0.5 px, a dense.ply of that many vertices and the report's renders.
# Usage: dense_cli_test.sh SEMVIS SOURCE_DIR
set -uo pipefail
semvis=$1
src=$2
real="$src/../shared/data/real"
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_dense_cli.XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0
fail() { echo "FAIL $*"; failures=$((failures + 1)); }
[[ -d "$real/brassica" && -d "$real/pollen-a" ]] || { echo "FAIL no real series under $real"; exit 1; }

expect_usage() {  # NAME DIR ARGS...: exit 2, one stderr line, no dense.ply in DIR
  local name=$1 dir=$2
  shift 2
  "$semvis" dense "$dir" "$@" > "$work/out" 2> "$work/err"
  local rc=$?
  local lines
  lines=$(grep -c . "$work/err")
  if [[ $rc -ne 2 || $lines -ne 1 || -e "$dir/dense.ply" ]]; then
    fail "$name: exit $rc, $lines stderr lines: $(head -c 300 "$work/err")"
  else
    echo "ok   $name: $(cat "$work/err")"
  fi
}

for series in brassica pollen-a; do
  # pollen-a with a pixel size (metric: a height map too), brassica without (pixels: none).
  scale=(); [[ $series == pollen-a ]] && scale=(--pixel-size 1e-7)
  "$semvis" reconstruct --no-mesh --no-report "${scale[@]}" -o "$work/$series" "$real/$series"/*.jpg \
    > /dev/null 2> "$work/rec.err" || { fail "reconstruct $series: $(tail -1 "$work/rec.err")"; continue; }
  "$semvis" dense "$work/$series" > "$work/out" 2> "$work/err"
  rc=$?
  summary=$(cat "$work/out")
  if [[ $rc -ne 0 || $(grep -c . "$work/out") -ne 1 ]]; then
    fail "dense $series: exit $rc: $(tail -2 "$work/err")"
    continue
  fi
  if ! /usr/bin/python3 - "$work/out" "$work/$series/dense.ply" "$series" <<'PY'
import json, os, sys
j = json.load(open(sys.argv[1]))
folder = os.path.dirname(sys.argv[2])
assert j["mesh"]["written"] and j["mesh"]["triangles"] > 1000, j["mesh"]
assert os.path.getsize(os.path.join(folder, "dense_mesh.ply")) > 0
if sys.argv[3] == "pollen-a":
    assert j["height_map"]["written"], j["height_map"]
    assert j["height_map"]["width"] > 100 and abs(j["height_map"]["pixel_size_m"] - 1.5e-7) < 1e-7
    assert os.path.getsize(os.path.join(folder, "height.tif")) > 0
    assert os.path.getsize(os.path.join(folder, "height.png")) > 0
else:
    assert not j["height_map"]["written"] and "pixels" in j["height_map"]["reason"], j["height_map"]
    assert not os.path.exists(os.path.join(folder, "height.tif"))
header = open(sys.argv[2], "rb").read(1000).split(b"end_header")[0].decode()
vertices = int(header.split("element vertex ")[1].split()[0])
assert j["dense_points"] >= 300000, j["dense_points"]
assert j["mean_consistency_px"] <= 0.5, j["mean_consistency_px"]
assert vertices == j["dense_points"], (vertices, j["dense_points"])
assert len(j["pairs"]) >= 2
PY
  then
    fail "dense $series: $summary"
  elif [[ ! -s "$work/$series/report/dense_view_0.png" || ! -s "$work/$series/report/dense.md" ]]; then
    fail "dense $series: no renders"
  else
    echo "ok   dense $series: $(head -c 160 "$work/out")"
  fi
done

dir="$work/brassica"
if [[ -f "$dir/cameras.json" ]]; then
  # A stopped run: the one final file appears complete or not at all.
  rm -f "$dir/dense.ply"
  "$semvis" dense "$dir" --no-report > /dev/null 2>&1 &
  pid=$!
  sleep 1
  kill -TERM "$pid" 2> /dev/null
  wait "$pid" 2> /dev/null
  if [[ -e "$dir/dense.ply" ]]; then
    fail "stopped run left dense.ply"
  else
    echo "ok   stopped run: no dense.ply"
  fi

  mkdir -p "$work/one" "$work/same" "$work/missing"
  cp "$dir/points.ply" "$work/one/" && cp "$dir/points.ply" "$work/same/" && cp "$dir/points.ply" "$work/missing/"
  /usr/bin/python3 - "$dir/cameras.json" "$work" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
one = dict(c, frames=c["frames"][:1])
same = dict(c, frames=[dict(f, rotation=c["frames"][0]["rotation"]) for f in c["frames"]])
missing = dict(c, frames=[dict(f, file="/nonexistent/" + str(i) + ".jpg") for i, f in enumerate(c["frames"])])
for name, j in (("one", one), ("same", same), ("missing", missing)):
    json.dump(j, open(sys.argv[2] + "/" + name + "/cameras.json", "w"))
PY
  expect_usage "one frame" "$work/one"
  expect_usage "no baseline" "$work/same"
  expect_usage "missing image" "$work/missing"
  expect_usage "bad block size" "$dir" --block-size 4
  expect_usage "bad baseline window" "$dir" --min-baseline 10 --max-baseline 5
fi
mkdir -p "$work/empty"
expect_usage "no cameras.json" "$work/empty"
expect_usage "not a folder" "$work/nothing"
exit $((failures > 0))
