#!/usr/bin/env bash
# The viewer page's latency and redraw rate (issue 18), measured with the page's own timestamps
# (tests/web/viewer_bench.js): the gripper scenario at 512 x 512 full frames with the dwell
# set for about 20 Hz, the page in Debian's headless Chromium. Prints one JSON line: the median,
# p90 and max of scan end -> overlay drawn (ms), the frame rate, and the redraw rate (fps).
# Usage: bench/viewer_page_bench.sh --build BUILD [--seconds 20] [--dwell-ns 150] [--roi HZ]
#        [--semvis BIN] [--work DIR]   (default BUILD/src/semvis/apps/semvis, BUILD/tests/web/bench)
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
build="" semvis="" work="" seconds=20 dwell_ns=150 roi=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --build) build=$2; shift 2 ;;
    --semvis) semvis=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    --dwell-ns) dwell_ns=$2; shift 2 ;;
    --roi) roi=(--roi "$2"); shift 2 ;;
    *) echo "viewer_page_bench: unknown argument $1" >&2; exit 2 ;;
  esac
done
[[ -n "$build" || ( -n "$semvis" && -n "$work" ) ]] || { echo "viewer_page_bench: give --build BUILD, or --semvis BIN and --work DIR" >&2; exit 2; }
semvis=${semvis:-$build/src/semvis/apps/semvis}
work=${work:-$build/tests/web/bench}
[[ -x "$semvis" ]] || { echo "viewer_page_bench: no semvis at $semvis" >&2; exit 2; }
chromium=${SEMVIS_CHROMIUM:-/usr/bin/chromium}
mkdir -p "$work"
# shellcheck source=../tests/web/npm_setup.sh
source "$src/tests/web/npm_setup.sh"
semvis_web_setup "$work/node" "$chromium" >&2 || exit 1

scenario="$work/gripper_512.json"
/usr/bin/python3 - "$src/scenarios/gripper_rectangle.json" "$scenario" "$dwell_ns" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
s["description"] = "bench/viewer_page_bench.sh: scenarios/gripper_rectangle.json at 512 x 512, dwell %s ns" % sys.argv[3]
s["microscope"].update(width=512, height=512, dwell_ns=float(sys.argv[3]))
json.dump(s, open(sys.argv[2], "w"), indent=1)
PY
NODE_PATH="$work/node/node_modules" node "$src/tests/web/viewer_bench.js" --semvis "$semvis" \
  --scenario "$scenario" --seconds "$seconds" --chromium "$chromium" "${roi[@]}"
