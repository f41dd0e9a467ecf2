#!/usr/bin/env bash
# playwright-core exactly as tests/web/package-lock.json locks it, installed with `npm ci` into
# NODE_DIR (redone only when the lock file changes); checks node, npm, Chromium and three.js.
# Usage: source npm_setup.sh NODE_DIR CHROMIUM   (then NODE_PATH=NODE_DIR/node_modules)
semvis_web_setup() {
  local node_dir=$1 chromium=$2 here
  here=$(dirname "${BASH_SOURCE[0]}")
  local tool
  for tool in node npm; do
    command -v "$tool" > /dev/null || { echo "web set-up: $tool not found (scripts/setup.sh installs nodejs and npm)"; return 1; }
  done
  [[ -x "$chromium" ]] || { echo "web set-up: no Chromium at $chromium (scripts/setup.sh installs chromium)"; return 1; }
  [[ -d /usr/share/javascript/three ]] || { echo "web set-up: /usr/share/javascript/three missing (scripts/setup.sh installs libjs-three)"; return 1; }
  if ! cmp -s "$here/package-lock.json" "$node_dir/package-lock.json" || [[ ! -d "$node_dir/node_modules/playwright-core" ]]; then
    rm -rf "$node_dir"
    mkdir -p "$node_dir"
    cp "$here/package.json" "$here/package-lock.json" "$node_dir/"
    echo "web set-up: npm ci (playwright-core) in $node_dir"
    (cd "$node_dir" && npm ci --no-audit --no-fund --prefer-offline --loglevel=error) ||
      { echo "web set-up: npm ci failed in $node_dir"; return 1; }
  fi
}
