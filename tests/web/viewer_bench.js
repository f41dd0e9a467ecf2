// The page's latency and redraw rate (issue 18: <= 50 ms median from a simulated scan's end to
// its overlay on the page at 20 Hz; 30 fps redraw with a 512 x 512 image). Starts `semvis
// serve` on --scenario, opens the page in headless Chromium, starts the session, and after
// --warmup-s reads the page's own timestamps (window.semvisStats) for --seconds: per frame the
// server's scan end (scan_end_ms) and the time the page drew its overlay; each second the
// redraws of the last second. Prints one JSON line.
//
//   node viewer_bench.js --semvis BIN --scenario FILE [--seconds 20] [--warmup-s 3] [--roi HZ]
'use strict';
const { Browser, Server, Sleep, Median, Fetch } = require('./viewer_util');
const os = require('os');
const path = require('path');

const argv = process.argv.slice(2);
const Arg = (name, fallback) => {
  const i = argv.indexOf(name);
  return i >= 0 && i + 1 < argv.length ? argv[i + 1] : fallback;
};

function Quantile(xs, q) {
  const s = [...xs].sort((a, b) => a - b);
  return s.length ? s[Math.min(s.length - 1, Math.floor(q * s.length))] : null;
}

async function Main() {
  const seconds = Number(Arg('--seconds', '20'));
  const warmup_s = Number(Arg('--warmup-s', '3'));
  const roi_hz = Arg('--roi');
  const server = await Server.Start({ mock: argv.includes('--mock'), semvis: Arg('--semvis'),
    scenario: Arg('--scenario'), log: path.join(os.tmpdir(), `viewer_bench_${process.pid}.log`) });
  const browser = await Browser.Launch(Arg('--chromium', '/usr/bin/chromium'));
  try {
    const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
    await page.goto(server.url + '/');
    await page.waitForFunction(() => document.getElementById('connection').textContent === 'live');
    if (roi_hz) {
      const res = await Fetch(`${server.url}/api/control`, { method: 'POST',
        body: JSON.stringify({ action: 'roi', on: true, target_hz: Number(roi_hz) }) });
      if (!res.ok) throw new Error(`roi: ${await res.text()}`);
    }
    await page.click('#start');
    await Sleep(1000 * warmup_s);
    const first = await page.evaluate(() => {
      const f = window.semvisStats.frames;
      return f.length ? f[f.length - 1].frame : -1;
    });
    const fps = [];
    for (let s = 0; s < seconds; ++s) {
      await Sleep(1000);
      fps.push(await page.evaluate(() => window.semvisStats.fps));
    }
    const got = await page.evaluate((after) => ({
      frames: window.semvisStats.frames.filter((f) => f.frame > after),
      image: window.semvisView.state.image,
    }), first);
    const state = await Fetch(`${server.url}/api/state`).then((r) => r.json());
    const drawn = got.frames.filter((f) => f.drawn_ms !== undefined);
    const latency = drawn.map((f) => f.drawn_ms - f.scan_end_ms);
    const stage = (key) => Median(drawn.filter((f) => f[key] !== undefined).map((f) => f[key] - f.scan_end_ms));
    const span_s = got.frames.length > 1 ? (got.frames[got.frames.length - 1].scan_end_ms - got.frames[0].scan_end_ms) / 1000 : NaN;
    console.log(JSON.stringify({
      image: got.image, roi: state.roi, frames: got.frames.length, drawn: drawn.length,
      frame_hz: (got.frames.length - 1) / span_s, measured_hz: state.measured_hz,
      latency_ms: { median: Median(latency), p90: Quantile(latency, 0.9), max: Math.max(...latency) },
      // Medians from the scan's end: the push received, the image fetched, decoded.
      stages_ms: { event: stage('event_ms'), fetched: stage('fetched_ms'), decoded: stage('decoded_ms') },
      // The page's own share: the push received -> the overlay drawn.
      page_ms: { median: Median(drawn.map((f) => f.drawn_ms - f.event_ms)), p90: Quantile(drawn.map((f) => f.drawn_ms - f.event_ms), 0.9) },
      redraw_fps: { median: Median(fps), min: Math.min(...fps) }, seconds,
    }));
  } finally {
    await browser.close();
    await server.Stop();
  }
}

Main().catch((e) => { console.error(`viewer bench: ${e.message}`); process.exitCode = 1; });
