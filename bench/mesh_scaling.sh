#!/usr/bin/env bash
# Scaling of the mesh stage (issue 17: time and memory near-linear in the points): runs
# bench_surface_mesh (sfm/surface_mesh_bench.cc: ReconstructSurfaceMesh with its defaults on a
# grain + substrate cloud with 3% far points) once per size, each in its own process under
# /usr/bin/time, and prints a Markdown table: points, points Poisson saw, outliers removed,
# triangles, mesh wall time (Google Benchmark's), the process's CPU time (user + system, the
# cloud's generation and the Poisson child included) and peak RSS (the child included: wait4
# reports the larger of the process and its reaped children).
#
# usage: bench/mesh_scaling.sh [--build DIR] [--sizes "10000 100000 1000000"]
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
build="$here/build"
sizes="10000 100000 1000000"
while [[ $# -gt 0 ]]; do
  case "$1" in
    --build) build="$2"; shift 2 ;;
    --sizes) sizes="$2"; shift 2 ;;
    *) echo "mesh_scaling.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
bench="$build/src/semvis/sfm/bench_surface_mesh"
[[ -x "$bench" ]] || { echo "mesh_scaling.sh: $bench not built (target bench_surface_mesh)" >&2; exit 2; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
echo "| points | to Poisson | outliers | triangles | ok | mesh wall s | process CPU s | peak RSS MB |"
echo "|---:|---:|---:|---:|---:|---:|---:|---:|"
for n in $sizes; do
  /usr/bin/time -v "$bench" --benchmark_filter="BM_SurfaceMesh/$n/" --benchmark_format=json \
    >"$work/out.json" 2>"$work/err.txt" || { cat "$work/err.txt" >&2; exit 1; }
  rss_kb=$(sed -n 's/.*Maximum resident set size (kbytes): //p' "$work/err.txt")
  user_s=$(sed -n 's/.*User time (seconds): //p' "$work/err.txt")
  sys_s=$(sed -n 's/.*System time (seconds): //p' "$work/err.txt")
  /usr/bin/python3 - "$work/out.json" "$rss_kb" "$user_s" "$sys_s" <<'PY'
import json, sys
b = json.load(open(sys.argv[1]))["benchmarks"][0]
rss_mb = int(sys.argv[2]) / 1024
cpu_s = float(sys.argv[3]) + float(sys.argv[4])
print(f"| {int(b['points'])} | {int(b['poisson_points'])} | {int(b['outliers'])} | "
      f"{int(b['triangles'])} | {int(b['ok'])} | {b['real_time']:.2f} | {cpu_s:.2f} | {rss_mb:.0f} |")
PY
done
