#!/usr/bin/env bash
# The browser test of the viewer (viewer_test.js) with its set-up: playwright-core from
# package-lock.json (npm ci into WORK/node, redone only when the lock file changes), Debian's
# Chromium, and a reconstruction of the real brassica series made with this semvis (cached in
# WORK until the binary changes). Screenshots and the server log go to WORK/artefacts.
# Usage: run_viewer_test.sh SEMVIS SOURCE_DIR WORK_DIR [viewer_test.js options]
set -euo pipefail
semvis=$(realpath "$1")
src=$(realpath "$2")
work=$3
shift 3
here="$src/tests/web"
chromium=${SEMVIS_CHROMIUM:-/usr/bin/chromium}
mkdir -p "$work"
work=$(realpath "$work")

# shellcheck source=npm_setup.sh
source "$here/npm_setup.sh"
node_dir="$work/node"
semvis_web_setup "$node_dir" "$chromium" || exit 1

# The reconstruction the page browses.
recon="$work/recon_brassica"
images=("$src"/../shared/data/real/brassica/Brassica0*.jpg)
if [[ ! -f "$recon/points.ply" || "$semvis" -nt "$recon/points.ply" ]]; then
  [[ -f "${images[0]}" ]] || { echo "viewer test: no brassica images under $src/../shared/data/real/brassica"; exit 1; }
  rm -rf "$recon"
  echo "viewer test: semvis reconstruct ${#images[@]} brassica images -> $recon"
  "$semvis" reconstruct -o "$recon" "${images[@]}" > "$work/reconstruct.log" 2>&1 ||
    { echo "viewer test: semvis reconstruct failed:"; tail -5 "$work/reconstruct.log"; exit 1; }
fi

rm -rf "$work/artefacts"
NODE_PATH="$node_dir/node_modules" node "$here/viewer_test.js" --semvis "$semvis" \
  --scenario "$src/scenarios/gripper_rectangle.json" --recon "$recon" --out "$work/artefacts" \
  --chromium "$chromium" "$@"
