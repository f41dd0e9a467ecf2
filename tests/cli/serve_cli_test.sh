#!/usr/bin/env bash
# `semvis serve` at the command line (issue 18, bad input): exit 2 with one line naming the input
# for bad usage (nothing to serve, a replay folder without images, a bad speed, a scenario
# without bodies, a missing web root); a port in use is one line and exit 1; a served session
# answers, stops on SIGTERM with exit 0.
# Usage: serve_cli_test.sh SEMVIS SOURCE_DIR
set -uo pipefail
semvis=$1
src=$2
scenario="$src/scenarios/gripper_static_200x.json"
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_serve_cli.XXXXXX")
server=""
trap '[[ -n "$server" ]] && kill "$server" 2>/dev/null; rm -rf "$work"' EXIT
failures=0

expect() {  # CODE NAME PATTERN ARGS...: that exit code, one stderr line matching PATTERN
  local code=$1 name=$2 pattern=$3
  shift 3
  timeout 60 "$semvis" serve "$@" > "$work/out" 2> "$work/err"
  local rc=$? lines
  lines=$(grep -c . "$work/err")
  if [[ $rc -ne $code || $lines -ne 1 ]] || ! grep -q -- "$pattern" "$work/err"; then
    echo "FAIL $name: exit $rc (want $code), $lines stderr lines: $(head -c 300 "$work/err")"
    failures=$((failures + 1))
  else
    echo "ok   $name: $(cat "$work/err")"
  fi
}

mkdir -p "$work/empty"
printf '{"microscope": {"magnification": 200}, "bodies": []}' > "$work/no_bodies.json"
expect 2 "nothing to serve" "give --scenario, --replay or --open" --port 0
expect 2 "replay folder without images" "empty: no image files" --port 0 --replay "$work/empty" --camera c.json
expect 2 "replay of a missing file" "no such image file" --port 0 --replay "$work/missing.png"
expect 2 "negative speed" "--speed -1" --port 0 --scenario "$scenario" --speed -1
expect 2 "target rate without ROI" "--target-hz needs --roi" --port 0 --scenario "$scenario" --target-hz 20
expect 2 "scenario without bodies" "no bodies" --port 0 --scenario "$work/no_bodies.json"
expect 2 "missing web root" "--web-root" --port 0 --scenario "$scenario" --web-root "$work/none"
expect 2 "missing reconstruction" "not a folder" --port 0 --open "$work/none"

# A session on a free port; then the same port again: in use, exit 1.
"$semvis" serve --port 0 --scenario "$scenario" --speed 0 --start > "$work/serve.out" 2> "$work/serve.err" &
server=$!
for _ in $(seq 300); do grep -q '^serving http://' "$work/serve.out" && break; sleep 0.1; done
url=$(grep -o '^serving http://[^ ]*' "$work/serve.out" | cut -d' ' -f2)
port=${url##*:}
port=${port%/}
if [[ -z "$url" ]]; then
  echo "FAIL serve: no 'serving http://' line: $(cat "$work/serve.err")"
  failures=$((failures + 1))
else
  echo "ok   serving at $url"
  expect 1 "port in use" "127.0.0.1:$port: cannot listen" --port "$port" --scenario "$scenario"
  if ! curl -sf "${url}api/state" | grep -q '"bodies"'; then
    echo "FAIL serve: /api/state did not answer"
    failures=$((failures + 1))
  fi
  kill -TERM "$server"
  wait "$server"
  rc=$?
  server=""
  if [[ $rc -ne 0 ]]; then
    echo "FAIL serve: exit $rc after SIGTERM: $(tail -2 "$work/serve.err")"
    failures=$((failures + 1))
  else
    echo "ok   SIGTERM: exit 0"
  fi
fi

[[ $failures -eq 0 ]] && echo "serve_cli: all passed" || echo "serve_cli: $failures failed"
exit $((failures > 0))
