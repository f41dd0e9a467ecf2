#!/usr/bin/env bash
# `semvis reconstruct` outputs (issue 17): with the defaults on the real brassica series every
# output is written and the summary's mesh is ok; when the mesh cannot be made (here: a 1 MB
# memory budget for the Poisson stage) mesh.ply is absent, the summary says why, and
# points.ply, cameras.json, colmap/ and the report are still written; a second default run
# (on 1 thread) gives byte-identical points.ply, cameras.json and mesh.ply; bad options exit 2.
# (sfm/reproducible compares 1 and 2 threads and two runs in the library as well.)
# Usage: reconstruct_cli_test.sh SEMVIS SOURCE_DIR
set -uo pipefail
semvis=$1
src=$2
images=("$src/../shared/data/real/brassica"/*.jpg)
[[ -f "${images[0]}" ]] || { echo "skip: no brassica series under $src/../shared"; exit 0; }
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_reconstruct_cli.XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0
fail() { echo "FAIL $*"; failures=$((failures + 1)); }

# NAME DIR EXPECT_MESH (1/0) MESSAGE_PART ARGS...: runs, checks the files and the summary.
run_case() {
  local name=$1 dir=$2 expect_mesh=$3 part=$4
  shift 4
  "$semvis" reconstruct "$@" -o "$dir" "${images[@]}" > "$work/$name.out" 2> "$work/$name.err"
  local rc=$?
  [[ $rc -eq 0 ]] || { fail "$name: exit $rc: $(tail -2 "$work/$name.err")"; return; }
  for f in points.ply cameras.json colmap/points3D.txt; do
    [[ -s "$dir/$f" ]] || fail "$name: $f missing"
  done
  if [[ $expect_mesh -eq 1 ]]; then
    [[ -s "$dir/mesh.ply" ]] || fail "$name: mesh.ply missing"
  else
    [[ ! -e "$dir/mesh.ply" ]] || fail "$name: mesh.ply written although the mesh failed"
  fi
  /usr/bin/python3 - "$work/$name.out" "$expect_mesh" "$part" <<'PY' || fail "$name: summary"
import json, sys
s = json.loads(open(sys.argv[1]).read().splitlines()[-1])
mesh = s["mesh"]
assert s["points"] == 7320, s["points"]
assert mesh["ok"] == (sys.argv[2] == "1"), mesh
assert sys.argv[3] in mesh["message"], mesh["message"]
print("ok  ", s["points"], "points, mesh", mesh)
PY
}

run_case default "$work/a" 1 "" --no-report
run_case again "$work/b" 1 "" --no-report --threads 1
run_case no_memory "$work/d" 0 "memory budget of 1 MB" --mesh-memory-mb 1
[[ -s "$work/d/report/report.md" ]] || fail "no_memory: report/report.md missing"
for f in points.ply cameras.json mesh.ply; do
  cmp -s "$work/a/$f" "$work/b/$f" || fail "second run (--threads 1): $f differs"
done
# (No mesh, no depth-order decision: no_memory's cloud is the unmirrored one, so its
# points.ply differs from a's in the sign of z; the summary above checked its 7,320 points.)

for bad in "--mesh-cpu-s -1" "--mesh-memory-mb nan" "--threads -2"; do
  # shellcheck disable=SC2086
  "$semvis" reconstruct $bad -o "$work/bad" "${images[@]}" > /dev/null 2> "$work/bad.err"
  rc=$?
  if [[ $rc -ne 2 || $(grep -c . "$work/bad.err") -ne 1 || -e "$work/bad/points.ply" ]]; then
    fail "$bad: exit $rc: $(head -c 300 "$work/bad.err")"
  else
    echo "ok   $bad: $(cat "$work/bad.err")"
  fi
done
[[ $failures -eq 0 ]] && echo "all passed" || exit 1
