// The semvis viewer in a real browser (issue 18's acceptance list): Debian's headless Chromium
// driven by playwright-core. It starts `semvis serve` on a simulated scenario and a
// reconstruction folder, then, on the page: loads it, starts the session, sees the frame counter
// advance with every body ok, drags a body's outline 20 px off and sees the tracker come back
// within 0.5 px of the truth, switches ROI on and sees the measured rate rise, opens the
// reconstruction (nonzero points in the 3D view, a click on a point lists its observations),
// sends a bad control value (HTTP 400 shown, session unaffected) and saves the session (files
// checked). It also turns an outline with the wheel (10 deg), checks that --bind requires the
// printed token, and that a bad value or model path shows the server's 400 reason. Screenshots
// go to --out. Exit 0 when every check passes, 1 otherwise.
//
//   node viewer_test.js --semvis BIN --scenario FILE --recon DIR --out DIR [--chromium PATH]
//   node viewer_test.js --mock --recon DIR --out DIR     (tests/web/mock_server.js, development)
'use strict';
const assert = require('assert');
const fs = require('fs');
const { spawnSync } = require('child_process');
const path = require('path');
const { Browser, Server, WaitFor, Median, Fetch } = require('./viewer_util');

const argv = process.argv.slice(2);
const Arg = (name, fallback) => {
  const i = argv.indexOf(name);
  return i >= 0 && i + 1 < argv.length ? argv[i + 1] : fallback;
};
const out_dir = path.resolve(Arg('--out', 'web_test_out'));
fs.mkdirSync(out_dir, { recursive: true });

const results = [];
// --skip REGEX leaves out the checks whose names match (development only: the run then fails).
const skip = Arg('--skip') ? new RegExp(Arg('--skip')) : null;
async function Check(name, fn) {
  if (skip && skip.test(name)) {
    results.push({ name, ok: false, skipped: true });
    console.log(`SKIP ${name}`);
    return;
  }
  const t0 = Date.now();
  try {
    await fn();
    results.push({ name, ok: true });
    console.log(`ok   ${name} (${((Date.now() - t0) / 1000).toFixed(1)} s)`);
  } catch (e) {
    // Recorded, and the next checks still run: each starts from the session as it is.
    results.push({ name, ok: false });
    console.log(`FAIL ${name}: ${e.message}`);
  }
}

async function Main() {
  const server = await Server.Start({
    mock: argv.includes('--mock'), semvis: Arg('--semvis'), scenario: Arg('--scenario'),
    recon: Arg('--recon'), log: path.join(out_dir, 'server.log'), extra: ['--data-dir', out_dir],
  });
  const browser = await Browser.Launch(Arg('--chromium', '/usr/bin/chromium'));
  const page = await browser.newPage({ viewport: { width: 1400, height: 1300 } });
  const console_errors = [];
  page.on('pageerror', (e) => console_errors.push(e.message));
  // Script errors; not the browser's line for each 4xx response, which the bad-value checks cause.
  page.on('console', (m) => {
    if (m.type() === 'error' && !m.text().startsWith('Failed to load resource')) console_errors.push(m.text());
  });
  const shot = (name) => page.screenshot({ path: path.join(out_dir, `${name}.png`) });
  const state = () => Fetch(`${server.url}/api/state`).then((r) => r.json());
  try {
    await Check('load page', async () => {
      await page.goto(server.url + '/');
      await page.waitForFunction(() => typeof THREE !== 'undefined' && THREE.OrbitControls &&
        document.getElementById('connection').textContent === 'live', null, { timeout: 10000 });
      const s = await state();
      assert(s.bodies.length > 0, 'the scenario has no bodies');
      await page.waitForFunction((n) => document.querySelectorAll('#bodies tbody tr').length === n,
        s.bodies.length, { timeout: 5000 });
      await shot('01_loaded');
    });

    await Check('start: the frame counter advances and every body is ok', async () => {
      const f0 = Number(await page.textContent('#frame')) || 0;
      await ClickOk(page, '#start');
      await page.waitForFunction((f) => Number(document.getElementById('frame').textContent) >= f + 10 &&
        [...document.querySelectorAll('#bodies tbody tr td:nth-child(3)')].every((c) => c.textContent === 'ok'),
      f0, { timeout: 20000 });
      // The live canvas shows the server's overlay (not the empty background).
      const drawn = await page.evaluate(() => window.semvisStats.frames.filter((f) => f.drawn_ms).length);
      assert(drawn >= 5, `only ${drawn} overlays drawn`);
      await shot('02_running');
    });

    await Check('ROI on: the measured rate rises (and off again)', async () => {
      if (!(await state()).running) await ClickOk(page, '#start');
      const rates = async (n) => {
        const seen = new Map();
        await WaitFor(async () => {
          const x = await state();
          if (x.running) seen.set(x.frame, x.measured_hz);
          return seen.size >= n;
        }, 20000, `${n} frames`, 30);
        return Median([...seen.values()]);
      };
      const off = await rates(5);
      await page.fill('#target-hz', '20');
      const n = await page.evaluate(() => window.semvisStats.controls.length);
      await page.check('#roi');
      const reply = await WaitForControl(page, n);
      assert.strictEqual(reply.status, 200, `roi on: ${reply.text}`);
      await WaitFor(async () => (await state()).roi, 15000, 'ROI on');
      await new Promise((r) => setTimeout(r, 500));
      const on = await rates(10);
      console.log(`     measured rate: ROI off ${off.toFixed(2)} Hz, on ${on.toFixed(2)} Hz`);
      assert(on > 1.5 * off, `ROI on ${on.toFixed(2)} Hz is not above 1.5 x ${off.toFixed(2)} Hz`);
      await shot('05_roi');
      // And off again: the checks after this one run on full frames.
      const m = await page.evaluate(() => window.semvisStats.controls.length);
      await page.uncheck('#roi');
      const off_reply = await WaitForControl(page, m);
      assert.strictEqual(off_reply.status, 200, `roi off: ${off_reply.text}`);
      await WaitFor(async () => { const x = await state(); return !x.roi && x.kind === 'full'; }, 15000, 'full frames after ROI off');
    });

    await Check('rotate a body with the wheel while dragging: the pose turns 10 deg', async () => {
      const before = await PauseAndSync(page, state);
      const grab = await GrabPoint(page, before.bodies[0].index);
      await page.mouse.move(grab.x, grab.y);
      await page.mouse.down();
      for (let k = 0; k < 10; ++k) await page.mouse.wheel(0, 100);
      const n = await page.evaluate(() => window.semvisStats.controls.length);
      await page.mouse.up();
      const reply = await WaitForControl(page, n);
      assert.strictEqual(reply.action, 'reset_pose', `the release sent ${reply.action}`);
      await page.waitForFunction(() => window.semvisView.last_reset && window.semvisView.last_reset.rotate_deg !== 0, null, { timeout: 5000 });
      const sent = await page.evaluate(() => window.semvisView.last_reset);
      assert(sent.result.ok && sent.rotate_deg === 10 && Math.hypot(...sent.shift_px) < 0.5, `sent ${JSON.stringify(sent)}`);
      const after = await state();
      const turned = TurnDeg(before.bodies[0].pose.rotation, after.bodies[0].pose.rotation);
      assert(Math.abs(turned - 10) < 0.01, `the pose turned ${turned.toFixed(3)} deg about the optical axis, not 10 (clockwise)`);
      // Back to the tracked pose, through reset_pose with a pose.
      const res = await Fetch(`${server.url}/api/control`, { method: 'POST',
        body: JSON.stringify({ action: 'reset_pose', body: before.bodies[0].index, pose: before.bodies[0].pose }) });
      assert(res.ok, `reset_pose with a pose: ${await res.text()}`);
      await ClickOk(page, '#start');
    });

    await Check('bad control values: the 400 reason shown, the session unaffected', async () => {
      const s0 = await state();
      await page.fill('#target-hz', '-5');
      const bad_rate = await ClickControl(page, '#roi-apply');
      const message = await page.textContent('#message');
      assert.strictEqual(bad_rate.status, 400, `roi -5 Hz: ${bad_rate.status}`);
      assert(/^roi: /.test(message) && !message.includes('\n') && message === bad_rate.text, `message: ${message}`);
      assert.strictEqual(await page.getAttribute('#message', 'class'), 'error');
      await page.fill('#target-hz', '20');
      // A model file that is not there.
      await page.fill('#model-path', 'no_such_model.stl');
      const bad_model = await ClickControl(page, '#model-load');
      assert(bad_model.status === 400 && /^load_model: /.test(bad_model.text), `load_model: ${bad_model.status} ${bad_model.text}`);
      assert.strictEqual(await page.textContent('#message'), bad_model.text);
      const s1 = await state();
      assert(s1.roi === s0.roi && s1.target_hz === s0.target_hz && s1.running === s0.running &&
        s1.frame >= s0.frame, 'a bad value changed the session');
    });

    await Check('load a model (STL): the body is tracked with it', async () => {
      if (argv.includes('--mock')) throw new Error('the mock server loads no models');
      // The gripper's left arm as `semvis model` writes it: the scenario's own generator.
      fs.mkdirSync(path.join(out_dir, 'models'), { recursive: true });
      const made = spawnSync(Arg('--semvis'), ['model', 'gripper', '-o', path.join(out_dir, 'models', 'gripper.stl')], { encoding: 'utf8' });
      assert.strictEqual(made.status, 0, `semvis model: ${made.stderr}`);
      if (!(await state()).running) await ClickOk(page, '#start');
      await page.selectOption('#model-body', '0');
      await page.fill('#model-path', 'models/gripper_left.stl');
      const f0 = (await state()).frame;
      const reply = await ClickControl(page, '#model-load');
      assert.strictEqual(reply.status, 200, `load_model: ${reply.text}`);
      assert.strictEqual(await page.textContent('#message'), 'load_model: ok');
      await WaitFor(async () => {
        const x = await state();
        return x.frame >= f0 + 5 && x.bodies[0].status === 'ok' && x.bodies[0].error_px < 1.5;
      }, 20000, 'body 0 ok within 1.5 px on the loaded model');
    });

    await Check('save the session: the files are written', async () => {
      // Relative to the server's --data-dir (out_dir).
      const dir = path.join(out_dir, 'saved_session');
      fs.rmSync(dir, { recursive: true, force: true });
      const s = await state();
      await page.fill('#save-dir', 'saved_session');
      const reply = await ClickControl(page, '#save');
      assert.strictEqual(reply.status, 200, `save: ${reply.text}`);
      assert.strictEqual(await page.textContent('#message'), 'save: ok');
      CheckSavedSession(dir, s);
      await shot('07_saved');
    });
    await Check('drag a body 20 px away: the tracker re-converges within 0.5 px of the truth (3 frames)', async () => {
      const before = await PauseAndSync(page, state);
      assert(before.truth, 'the scenario has no truth');
      const body = before.bodies[0];
      const grab = await GrabPoint(page, body.index);
      await page.mouse.move(grab.x, grab.y);
      await page.mouse.down();
      for (let k = 1; k <= 10; ++k) await page.mouse.move(grab.x + 2 * k * grab.scale, grab.y);
      await shot('03_dragging');
      const n = await page.evaluate(() => window.semvisStats.controls.length);
      await page.mouse.up();
      await WaitForControl(page, n);
      await page.waitForFunction(() => window.semvisView.last_reset, null, { timeout: 5000 });
      const sent = await page.evaluate(() => window.semvisView.last_reset);
      assert(sent.result.ok, `reset_pose refused: ${sent.result.text}`);
      assert.strictEqual(sent.body, body.index);
      assert(Math.abs(sent.shift_px[0] - 20) < 0.5 && Math.abs(sent.shift_px[1]) < 0.5,
        `sent shift ${sent.shift_px}`);
      // The reset pose is the body's pose now: its outline moved by the 20 px.
      const after = await state();
      const moved = Centre(after.bodies[0].outline)[0] - Centre(body.outline)[0];
      assert(Math.abs(moved - 20) < 2, `the outline moved ${moved.toFixed(2)} px, not 20`);
      const frame_reset = after.frame;
      await ClickOk(page, '#start');
      // The trace says how it went when it fails: the error at each frame seen.
      const trace = [];
      const s = await WaitFor(async () => {
        const x = await state();
        const b = x.bodies[0];
        if (!trace.length || trace[trace.length - 1].frame !== x.frame) {
          trace.push({ frame: x.frame, status: b.status, error_px: b.error_px, event: x.event });
        }
        // Converged: three frames in a row ok and within 0.5 px (one frame's dip is not a lock).
        const last3 = trace.slice(-3);
        return last3.length === 3 && last3[0].frame > frame_reset &&
          last3.every((t) => t.status === 'ok' && t.error_px !== null && t.error_px < 0.5) ? x : null;
      }, 20000, 'error_px below 0.5 px in three frames in a row after the reset').catch((e) => {
        const seen = trace.filter((t) => t.frame > frame_reset && t.error_px !== null);
        const min = Math.min(...seen.map((t) => t.error_px));
        const last = trace[trace.length - 1] || {};
        throw new Error(`${e.message}: ${seen.length} frames after the reset, error min ${min.toFixed(2)} px, ` +
          `last frame ${last.frame} ${last.status} ${last.error_px === null ? '-' : last.error_px.toFixed(2)} px ${last.event || ''}; ` +
          `errors ${seen.map((t) => t.error_px.toFixed(1)).join(' ')}`);
      });
      console.log(`     reset at frame ${frame_reset}, error ${s.bodies[0].error_px.toFixed(3)} px at frame ${s.frame}`);
      await shot('04_reconverged');
    });

    await Check('the reconstruction: nonzero points in the 3D view, a click lists a track', async () => {
      const info = await Fetch(`${server.url}/api/recon`).then((r) => r.json());
      await page.click('#recon-load');
      await page.waitForFunction(() => /^\d+ points/.test(document.getElementById('recon-info').textContent),
        null, { timeout: 20000 });
      const shown = await page.evaluate(() => ({ count: window.semvisRecon.count,
        text: document.getElementById('recon-info').textContent }));
      assert(shown.count > 0 && shown.count === info.points, `points: page ${shown.count}, server ${info.points}`);
      assert(shown.text.startsWith(`${info.points} points`), shown.text);
      // The WebGL view drew something besides the background.
      const lit = await page.evaluate(() => {
        const gl = window.semvisRecon.renderer.getContext();
        const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight, px = new Uint8Array(4 * w * h);
        gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
        let n = 0;
        for (let i = 0; i < px.length; i += 4) if (Math.abs(px[i] - 32) + Math.abs(px[i + 1] - 32) + Math.abs(px[i + 2] - 32) > 30) n++;
        return n;
      });
      assert(lit > 100, `only ${lit} lit pixels in the 3D view`);
      // Click a point: the nearest hit's track is listed with at least two observations.
      const target = await page.evaluate(() => {
        const r = window.semvisRecon.renderer.domElement.getBoundingClientRect();
        for (let i = 0; i < window.semvisRecon.count; i += 97) {
          const [x, y] = window.semvisRecon.ScreenOf(i);
          if (x > r.left + 20 && x < r.right - 20 && y > r.top + 20 && y < r.bottom - 20) return { x, y };
        }
        return null;
      });
      assert(target, 'no point inside the view');
      await page.mouse.click(target.x, target.y);
      await page.waitForSelector('#track-count', { timeout: 5000 }).catch(async () => {
        const click = await page.evaluate(() => window.semvisRecon.last_click);
        throw new Error(`no track listed after a click at ${target.x.toFixed(1)}, ${target.y.toFixed(1)}: ${JSON.stringify(click)}`);
      });
      const track = await page.evaluate(() => Number(document.getElementById('track-count').textContent));
      assert(track >= 2, `the clicked point's track has ${track} observations`);
      await page.locator('#recon-panel').screenshot({ path: path.join(out_dir, '06_reconstruction.png') });
    });

    const controls = await page.evaluate(() => window.semvisStats.controls);
    const slowest = controls.reduce((a, c) => (c.ms > a.ms ? c : a), { ms: 0 });
    console.log(`     ${controls.length} controls, median round trip ${Median(controls.map((c) => c.ms)).toFixed(0)} ms, slowest ${slowest.action} ${slowest.ms.toFixed(0)} ms`);
    await Check('no script errors on the page', async () => {
      assert.deepStrictEqual(console_errors, [], `page errors: ${console_errors.join(' | ')}`);
    });
    await shot('99_last');
    await Check('the browser goes away: the session runs on', async () => {
      if (!(await state()).running) await ClickOk(page, '#start');
      await page.close();
      const f0 = (await state()).frame;
      await WaitFor(async () => (await state()).frame >= f0 + 5, 15000, '5 frames without the page');
    });
  } finally {
    await server.Stop();
  }
  try {
    // With the session's server stopped, so that its loop does not slow this one down.
    if (!argv.includes('--no-token')) await CheckToken(browser);
  } finally {
    await browser.close();
  }
}

// --bind 0.0.0.0 (not loopback), the reconstruction only (it starts in a moment): the server
// prints a token; requests and the page without it get 401; the page loaded with ?token=T
// loads its scripts (the cookie) and the reconstruction (the bearer header).
async function CheckToken(browser) {
  await Check('--bind: a token is required, and the page works with it', async () => {
    const mock = argv.includes('--mock');
    const server = await Server.Start({
      mock, semvis: Arg('--semvis'), open_only: !mock, recon: Arg('--recon'),
      log: path.join(out_dir, 'server_bind.log'),
      extra: mock ? ['--token', '0123456789abcdef0123456789abcdef'] : ['--bind', '0.0.0.0'],
    });
    try {
      assert(/^\w{16,}$/.test(server.token), `no token printed (${server.token})`);
      const bare = await Fetch(`${server.url}/api/recon`);
      assert.strictEqual(bare.status, 401, 'recon without the token');
      const wrong = await Fetch(`${server.url}/api/recon`, { headers: { Authorization: 'Bearer 0123' } });
      assert.strictEqual(wrong.status, 401, 'recon with a wrong token');
      const info = await Fetch(`${server.url}/api/recon`, { headers: { Authorization: `Bearer ${server.token}` } }).then((r) => r.json());
      const context = await browser.newContext();
      const page = await context.newPage();
      const refused = await page.goto(`${server.url}/`);
      assert.strictEqual(refused.status(), 401, 'the page without the token');
      await page.goto(`${server.url}/?token=${server.token}`);
      await page.waitForFunction(() => typeof THREE !== 'undefined' && THREE.OrbitControls, null, { timeout: 10000 });
      await page.click('#recon-load');
      await page.waitForFunction(() => /^\d+ points/.test(document.getElementById('recon-info').textContent), null, { timeout: 20000 });
      const count = await page.evaluate(() => window.semvisRecon.count);
      assert(count > 0 && count === info.points, `points with the token: page ${count}, server ${info.points}`);
      await page.screenshot({ path: path.join(out_dir, '08_token.png') });
      await context.close();
    } finally {
      await server.Stop();
    }
  });
}

// Clicks `selector`, which sends one control, and waits for the server's reply; returns the
// page's record of it ({action, status, ms, text}). A reply slower than 15 s is a failure.
async function ClickControl(page, selector) {
  const n = await page.evaluate(() => window.semvisStats.controls.length);
  await page.click(selector);
  return WaitForControl(page, n);
}

async function ClickOk(page, selector) {
  const reply = await ClickControl(page, selector);
  assert.strictEqual(reply.status, 200, `${reply.action}: ${reply.status} ${reply.text}`);
  return reply;
}

async function WaitForControl(page, n) {
  try {
    await page.waitForFunction((k) => window.semvisStats.controls.length > k &&
      window.semvisStats.controls[k].status !== null, n, { timeout: 15000 });
  } catch (e) {
    const pending = await page.evaluate((k) => window.semvisStats.controls[k], n);
    throw new Error(pending ? `${pending.action}: no reply after 15 s` : 'the page sent no control');
  }
  return page.evaluate((k) => window.semvisStats.controls[k], n);
}

// Pauses the session from the page and waits until the page shows the server's last frame (its
// outlines are what a drag picks); returns that state.
async function PauseAndSync(page, state) {
  const reply = await ClickControl(page, '#pause');
  assert.strictEqual(reply.status, 200, `pause: ${reply.text}`);
  const s = await WaitFor(async () => {
    const x = await state();
    return x.running ? null : x;
  }, 15000, 'the session to pause');
  await page.waitForFunction((f) => window.semvisView.state && !window.semvisView.state.running &&
    window.semvisView.state.frame === f, s.frame, { timeout: 15000 });
  return s;
}

// A point on the body's outline inside the image (20 px from its border), as far as can be from
// the other bodies' outlines (so that the press picks this body), in page pixels; and the page
// pixels per image pixel.
function GrabPoint(page, index) {
  return page.evaluate((i) => {
    const c = document.getElementById('live'), r = c.getBoundingClientRect();
    const bodies = window.semvisView.state.bodies;
    const segments = (b) => b.outline.flatMap((pl) => pl.slice(1).map((p, k) => [pl[k], p]));
    const others = bodies.filter((b) => b.index !== i).flatMap(segments);
    const Distance = (p, [a, b]) => {
      const ab = [b[0] - a[0], b[1] - a[1]], ap = [p[0] - a[0], p[1] - a[1]];
      const len2 = ab[0] * ab[0] + ab[1] * ab[1];
      const t = len2 > 0 ? Math.max(0, Math.min(1, (ap[0] * ab[0] + ap[1] * ab[1]) / len2)) : 0;
      return Math.hypot(ap[0] - t * ab[0], ap[1] - t * ab[1]);
    };
    let best = null, best_score = -1;
    for (const [a, b] of segments(bodies.find((x) => x.index === i))) {
      for (let k = 1; k < 8; ++k) {
        const p = [a[0] + (b[0] - a[0]) * k / 8, a[1] + (b[1] - a[1]) * k / 8];
        if (p[0] < 20 || p[1] < 20 || p[0] > c.width - 20 || p[1] > c.height - 20) continue;
        const score = Math.min(100, ...others.map((sg) => Distance(p, sg)));
        if (score > best_score) { best_score = score; best = p; }
      }
    }
    if (!best) return null;
    return { x: r.left + best[0] * r.width / c.width, y: r.top + best[1] * r.height / c.height, scale: r.width / c.width };
  }, index).then((g) => {
    assert(g, `body ${index} has no outline inside the image`);
    return g;
  });
}

// The angle (deg) of R_b R_a^T about the camera's z axis: clockwise on the image (u right,
// v down) for a rotation that turns x toward y.
function TurnDeg(Ra, Rb) {
  const M = (i, j) => Rb[i][0] * Ra[j][0] + Rb[i][1] * Ra[j][1] + Rb[i][2] * Ra[j][2];
  return Math.atan2(M(1, 0), M(0, 0)) * 180 / Math.PI;
}

function Centre(outline) {
  let su = 0, sv = 0, n = 0;
  for (const pl of outline) for (const [u, v] of pl) { su += u; sv += v; n++; }
  return [su / n, sv / n];
}

// The saved folder holds the poses and frames as JSON lines up to the state's frame, and the
// settings.
function CheckSavedSession(dir, s) {
  const lines = (file) => fs.readFileSync(path.join(dir, file), 'utf8').split('\n').filter(Boolean).map((l) => JSON.parse(l));
  for (const file of ['poses.jsonl', 'frames.jsonl', 'settings.json']) {
    assert(fs.existsSync(path.join(dir, file)), `${file} missing in ${dir}: ${fs.readdirSync(dir)}`);
  }
  const poses = lines('poses.jsonl');
  const frames = lines('frames.jsonl');
  assert(frames.length >= 10, `${frames.length} frames saved`);
  assert(poses.length >= frames.length * 0.5, `${poses.length} poses for ${frames.length} frames`);
  for (const p of poses) {
    assert(Array.isArray(p.rotation) && p.rotation.length === 3 && Array.isArray(p.translation) &&
      typeof p.status === 'string' && Number.isInteger(p.body) && Number.isInteger(p.frame), `bad pose ${JSON.stringify(p).slice(0, 200)}`);
  }
  const last = Math.max(...poses.map((p) => p.frame));
  assert(last >= s.frame, `saved poses end at frame ${last}, the state was at ${s.frame}`);
  const settings = JSON.parse(fs.readFileSync(path.join(dir, 'settings.json'), 'utf8'));
  assert(typeof settings === 'object' && settings !== null, 'settings.json is not an object');
  assert(!fs.readdirSync(dir).some((f) => f.endsWith('.partial') || f.endsWith('.tmp')), 'temporary files left');
}

const t0 = Date.now();
Main().then(() => {
  const seconds = ((Date.now() - t0) / 1000).toFixed(1);
  const passed = results.filter((r) => r.ok).length;
  const skipped = results.filter((r) => r.skipped).length;
  const failed = results.length - passed - skipped;
  console.log(`web viewer: ${passed} passed, ${failed} failed, ${skipped} skipped in ${seconds} s; screenshots in ${out_dir}`);
  if (failed || skipped) process.exitCode = 1;
}, (e) => {
  console.log(`web viewer: FAILED: ${e.message}`);
  process.exitCode = 1;
});
