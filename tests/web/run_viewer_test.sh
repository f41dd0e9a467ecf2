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

for tool in node npm; do
  command -v "$tool" > /dev/null || { echo "viewer test: $tool not found (scripts/setup.sh installs nodejs and npm)"; exit 1; }
done
[[ -x "$chromium" ]] || { echo "viewer test: no Chromium at $chromium (scripts/setup.sh installs chromium)"; exit 1; }
[[ -d /usr/share/javascript/three ]] || { echo "viewer test: /usr/share/javascript/three missing (scripts/setup.sh installs libjs-three)"; exit 1; }

# playwright-core, exactly as locked.
node_dir="$work/node"
if ! cmp -s "$here/package-lock.json" "$node_dir/package-lock.json" || [[ ! -d "$node_dir/node_modules/playwright-core" ]]; then
  rm -rf "$node_dir"
  mkdir -p "$node_dir"
  cp "$here/package.json" "$here/package-lock.json" "$node_dir/"
  echo "viewer test: npm ci (playwright-core) in $node_dir"
  (cd "$node_dir" && npm ci --no-audit --no-fund --prefer-offline --loglevel=error) ||
    { echo "viewer test: npm ci failed in $node_dir"; exit 1; }
fi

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
