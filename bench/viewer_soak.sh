#!/usr/bin/env bash
# Soak of `semvis serve` (issue 18): a simulated ROI session in real time with a client
# connected as the page is (the event stream read, each frame's overlay fetched, the state
# polled), the server's RSS sampled from /proc every few seconds. The bar: RSS within 10 MB of
# its value after the warm-up. Prints one JSON line (frames, RSS after warm-up, max and last
# after it, growth in MiB, pass).
# Usage: bench/viewer_soak.sh --build BUILD [--duration-s 3600] [--warmup-s 60] [--roi-hz 20]
#        [--scenario FILE] [--sample-s 5]
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
build="" duration_s=3600 warmup_s=60 roi_hz=20 sample_s=5
scenario="$src/scenarios/gripper_rectangle.json"
while [[ $# -gt 0 ]]; do
  case $1 in
    --build) build=$2; shift 2 ;;
    --duration-s) duration_s=$2; shift 2 ;;
    --warmup-s) warmup_s=$2; shift 2 ;;
    --roi-hz) roi_hz=$2; shift 2 ;;
    --scenario) scenario=$2; shift 2 ;;
    --sample-s) sample_s=$2; shift 2 ;;
    *) echo "viewer_soak: unknown argument $1" >&2; exit 2 ;;
  esac
done
[[ -n "$build" ]] || { echo "viewer_soak: --build BUILD is required" >&2; exit 2; }
semvis="$build/src/semvis/apps/semvis"
[[ -x "$semvis" ]] || { echo "viewer_soak: no semvis at $semvis" >&2; exit 2; }
work=$(mktemp -d "${TMPDIR:-/tmp}/semvis_viewer_soak.XXXXXX")
server_pid=""
cleanup() {
  [[ -n "$server_pid" ]] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT

: > "$work/server.log"
"$semvis" serve --port 0 --scenario "$scenario" --roi --target-hz "$roi_hz" --start --data-dir "$work" \
  > "$work/server.log" 2>&1 &
server_pid=$!
for _ in $(seq 300); do
  grep -q '^serving http://' "$work/server.log" && break
  kill -0 "$server_pid" 2>/dev/null || { echo "viewer_soak: semvis serve exited: $(tail -3 "$work/server.log")" >&2; exit 1; }
  sleep 0.1
done
url=$(grep -o '^serving http://[^ ]*' "$work/server.log" | head -1 | cut -d' ' -f2)
[[ -n "$url" ]] || { echo "viewer_soak: no 'serving http://' line" >&2; exit 1; }

/usr/bin/python3 - "$url" "$server_pid" "$duration_s" "$warmup_s" "$sample_s" <<'PY'
import json, sys, threading, time, urllib.request
url, pid, duration, warmup, sample = sys.argv[1].rstrip("/"), int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])
stop = threading.Event()
frames = [0]

def rss_kib():
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")

def client():
    # The page: read the event stream, fetch each frame's overlay, poll the state now and then.
    with urllib.request.urlopen(url + "/api/events", timeout=30) as stream:
        data = None
        for raw in stream:
            if stop.is_set():
                return
            line = raw.decode().rstrip("\n")
            if line.startswith("data: "):
                data = json.loads(line[6:])
            elif line == "" and data is not None:
                urllib.request.urlopen(url + data["frame_url"], timeout=30).read()
                frames[0] += 1
                if frames[0] % 50 == 0:
                    urllib.request.urlopen(url + "/api/state", timeout=30).read()
                data = None

t = threading.Thread(target=client, daemon=True)
t.start()
start = time.time()
samples = []
while time.time() - start < duration:
    time.sleep(sample)
    samples.append((time.time() - start, rss_kib()))
    if not t.is_alive():
        break
stop.set()
after = [kib for ts, kib in samples if ts >= warmup]
base = after[0] if after else float("nan")
growth = (max(after) - base) / 1024 if after else float("nan")
print(json.dumps({"bench": "viewer_soak", "duration_s": round(time.time() - start, 1), "frames": frames[0],
                  "client_alive": t.is_alive(),
                  "rss_after_warmup_mib": round(base / 1024, 2), "rss_max_after_warmup_mib": round(max(after) / 1024, 2) if after else None,
                  "rss_last_mib": round(samples[-1][1] / 1024, 2) if samples else None,
                  "growth_mib": round(growth, 2), "pass": bool(after) and growth <= 10 and t.is_alive()}))
PY
