// The semvis live viewer (docs/viewer.md, "The page"). Plain ES2020, no build step; three.js
// r111 and its OrbitControls come from Debian's libjs-three through /vendor/three/.
//
// Data flow: /api/events pushes one `frame` event per scan (the state JSON plus scan_end_ms and
// frame_url); the page fetches frame_url, decodes it off the main thread (createImageBitmap)
// and draws the newest decoded image at once, with the bodies' outlines over it (redrawn on
// every animation frame while the session runs or an outline is dragged).
// window.semvisStats records, per frame, the server's scan end and the time the image was drawn
// (both Date.now() milliseconds on the same machine) and the redraw rate, for
// bench/viewer_page_bench.sh.
'use strict';

// ---------------------------------------------------------------------------------------------
// Access: the token of `semvis serve --bind` comes as ?token=T on the first load and is then sent
// as a bearer header (kept in sessionStorage so that a reload without the query still works).
const token = (() => {
  const from_query = new URLSearchParams(location.search).get('token');
  if (from_query) sessionStorage.setItem('semvis_token', from_query);
  return from_query || sessionStorage.getItem('semvis_token') || '';
})();

function Api(path, init = {}) {
  const headers = Object.assign({}, init.headers || {});
  if (token) headers.Authorization = `Bearer ${token}`;
  return fetch(path, Object.assign({}, init, { headers, cache: 'no-store' }));
}

const $ = (id) => document.getElementById(id);

function ShowMessage(text, is_error) {
  const m = $('message');
  m.textContent = text;
  m.className = is_error ? 'error' : '';
}

// Posts one control message; the server's one-line reason is shown on HTTP 400.
async function Control(msg) {
  const t0 = performance.now();
  const entry = { action: msg.action, status: null, ms: null, sent_ms: Date.now() };
  stats.controls.push(entry);
  if (stats.controls.length > kStatsKeep) stats.controls.shift();
  try {
    const res = await Api('/api/control', {
      method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(msg),
    });
    const text = (await res.text()).trim();
    Object.assign(entry, { status: res.status, ms: performance.now() - t0, text });
    if (!res.ok) {
      // The server's reason names the action and the field already.
      ShowMessage(text || `${msg.action}: HTTP ${res.status}`, true);
      return { ok: false, status: res.status, text };
    }
    ShowMessage(`${msg.action}: ok`, false);
    // A control publishes no frame event (pause, a reset pose): read the state it left.
    RefreshState();
    return { ok: true, status: res.status, text };
  } catch (e) {
    Object.assign(entry, { status: 0, ms: performance.now() - t0, text: e.message });
    ShowMessage(`${msg.action}: ${e.message}`, true);
    return { ok: false, status: 0, text: e.message };
  }
}

// ---------------------------------------------------------------------------------------------
// Statistics for the latency and redraw benches.
const kStatsKeep = 5000;
const stats = {
  frames: [],        // {frame, scan_end_ms, event_ms, fetched_ms, decoded_ms, drawn_ms}
  redraw_times: [],  // performance.now() of the last second's redraws
  redraws: 0,
  fps: 0,
  controls: [],      // {action, status, ms, text, sent_ms}: each control (status null while pending)
  Record(entry) {
    this.frames.push(entry);
    if (this.frames.length > kStatsKeep) this.frames.splice(0, this.frames.length - kStatsKeep);
  },
  // Median of drawn_ms - scan_end_ms over the frames drawn since `since_frame`.
  LatencyMedian(since_frame = -1) {
    const d = this.frames.filter((f) => f.frame > since_frame && f.drawn_ms !== undefined &&
      f.scan_end_ms !== undefined).map((f) => f.drawn_ms - f.scan_end_ms).sort((a, b) => a - b);
    return d.length ? d[Math.floor(d.length / 2)] : null;
  },
};
window.semvisStats = stats;

// ---------------------------------------------------------------------------------------------
// Session state and its history for the plots.
const kHistory = 600;
const view = {
  state: null,
  history: [],            // {frame, t_s, measured_hz, estimated_hz, target_hz, bodies: [{xyz, angles, ok, error_px}]}
  bitmap: null,           // the newest decoded overlay
  bitmap_frame: -1,
  drawn_frame: -1,
  image_in_flight: false,
  pending_image: null,    // {url, frame} of a frame that came while an image was loading
  // {body, start, now: [u, v] (image px), angle_deg, centre: [u, v], rotate_from: the pointer's
  // angle about the centre when shift went down (null without shift), base_angle}
  drag: null,
  dirty: true,
  plots_dirty: true,
};
window.semvisView = view;

// ZYX Euler angles (deg) of a rotation matrix given as rows: R = Rz(rz) Ry(ry) Rx(rx).
function EulerDeg(R) {
  const d = 180 / Math.PI;
  const ry = Math.asin(Math.max(-1, Math.min(1, -R[2][0])));
  return [Math.atan2(R[2][1], R[2][2]) * d, ry * d, Math.atan2(R[1][0], R[0][0]) * d];
}

function PoseSummary(body) {
  const p = body.pose || {};
  const t = p.translation || [NaN, NaN, NaN];
  const R = p.rotation || [[NaN, NaN, NaN], [NaN, NaN, NaN], [NaN, NaN, NaN]];
  return { xyz: [t[0] * 1e6, t[1] * 1e6, t[2] * 1e6], angles: EulerDeg(R) };
}

function Fixed(x, digits) {
  return x === null || x === undefined || !Number.isFinite(x) ? '-' : x.toFixed(digits);
}

function OnState(state) {
  view.state = state;
  $('frame').textContent = state.frame >= 0 ? state.frame : '-';
  $('time').textContent = Fixed(state.t_s, 3);
  $('running').textContent = state.running ? 'running' : 'paused';
  $('running').className = state.running ? 'running' : '';
  $('measured-hz').textContent = Fixed(state.measured_hz, 1);
  $('estimated-hz').textContent = Fixed(state.estimated_hz, 1);
  $('scan-kind').textContent = state.kind || '';
  // The loop's event (lost, searching, reacquired, ...) and why; a run-time error of the session.
  $('event').textContent = [state.event, state.detail, state.error].filter(Boolean).join(': ');
  if (document.activeElement !== $('roi')) $('roi').checked = !!state.roi;
  const live = $('live');
  if (state.image && (live.width !== state.image.width || live.height !== state.image.height)) {
    live.width = state.image.width;
    live.height = state.image.height;
  }
  UpdateTable(state);
  UpdateBodySelect(state);
  const last = view.history[view.history.length - 1];
  if (!last || last.frame !== state.frame) {
    view.history.push({
      frame: state.frame, t_s: state.t_s, measured_hz: state.measured_hz,
      estimated_hz: state.estimated_hz, target_hz: state.roi ? state.target_hz : null,
      bodies: state.bodies.map((b) => Object.assign(PoseSummary(b),
        { ok: b.status === 'ok', error_px: b.error_px })),
    });
    if (view.history.length > kHistory) view.history.shift();
  }
  view.dirty = true;
  view.plots_dirty = true;
}

function UpdateTable(state) {
  const tbody = $('bodies').tBodies[0];
  while (tbody.rows.length > state.bodies.length) tbody.deleteRow(-1);
  state.bodies.forEach((b, i) => {
    const row = tbody.rows[i] || tbody.insertRow();
    while (row.cells.length < 13) row.insertCell();
    const s = PoseSummary(b);
    const cells = [b.index, b.name, b.status, b.reason || '', Fixed(s.xyz[0], 2), Fixed(s.xyz[1], 2),
      Fixed(s.xyz[2] / 1e3, 4), Fixed(s.angles[0], 2), Fixed(s.angles[1], 2), Fixed(s.angles[2], 2),
      Fixed(b.rms_px, 3), Fixed(b.sigma_px, 3), Fixed(b.error_px, 3)];
    cells.forEach((c, k) => { row.cells[k].textContent = String(c); });
    row.className = b.status === 'ok' ? 'ok' : 'not-ok';
    row.dataset.body = b.index;
  });
}

function UpdateBodySelect(state) {
  const select = $('model-body');
  if (select.options.length === state.bodies.length) return;
  select.innerHTML = '';
  for (const b of state.bodies) select.add(new Option(`${b.index} ${b.name}`, b.index));
}

// ---------------------------------------------------------------------------------------------
// The push channel: Server-Sent Events read through fetch, so that the bearer header is sent
// (EventSource cannot send headers). Reconnects after a second when the stream ends.
async function ReadEvents() {
  for (;;) {
    try {
      const res = await Api('/api/events', { headers: { Accept: 'text/event-stream' } });
      if (res.status === 404) {
        // `semvis serve --open DIR` alone: a reconstruction to browse, no session to watch.
        $('connection').textContent = 'no session';
        ShowMessage((await res.text()).trim(), false);
        return;
      }
      if (!res.ok) throw new Error(`events: HTTP ${res.status}`);
      $('connection').textContent = 'live';
      $('connection').className = 'live';
      const reader = res.body.getReader();
      const decoder = new TextDecoder();
      let buffer = '';
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buffer += decoder.decode(value, { stream: true });
        let end;
        while ((end = buffer.indexOf('\n\n')) >= 0) {
          OnEventBlock(buffer.slice(0, end));
          buffer = buffer.slice(end + 2);
        }
      }
    } catch (e) {
      ShowMessage(e.message, true);
    }
    $('connection').textContent = 'reconnecting';
    $('connection').className = '';
    await new Promise((r) => setTimeout(r, 1000));
  }
}

function OnEventBlock(block) {
  let type = 'message';
  const data = [];
  for (const line of block.split('\n')) {
    if (line.startsWith('event:')) type = line.slice(6).trim();
    else if (line.startsWith('data:')) data.push(line.slice(5).replace(/^ /, ''));
  }
  if (type !== 'frame' || !data.length) return;
  const event_ms = Date.now();
  const msg = JSON.parse(data.join('\n'));
  stats.Record({ frame: msg.frame, scan_end_ms: msg.scan_end_ms, event_ms });
  OnState(msg);
  if (msg.frame_url) LoadImage(msg.frame_url, msg.frame);
}

// Keeps one image request in flight; a frame that arrives meanwhile replaces the pending one,
// so a slow page skips frames instead of queueing them.
async function LoadImage(url, frame) {
  if (view.image_in_flight) {
    view.pending_image = { url, frame };
    return;
  }
  view.image_in_flight = true;
  try {
    const res = await Api(url);
    if (res.ok) {
      const blob = await res.blob();
      const fetched_ms = Date.now();
      const bitmap = await createImageBitmap(blob);
      const entry = stats.frames.findLast((f) => f.frame === frame);
      if (entry) Object.assign(entry, { fetched_ms, decoded_ms: Date.now() });
      if (frame >= view.bitmap_frame) {
        if (view.bitmap) view.bitmap.close();
        view.bitmap = bitmap;
        view.bitmap_frame = frame;
        // Drawn at once rather than on the next animation frame: that wait (8 ms on average at
        // 60 Hz) would add to the latency, and the animation frame redraws it anyway.
        DrawLive();
        NoteDrawn();
      } else {
        bitmap.close();
      }
    }
  } catch (e) {
    ShowMessage(`frame ${frame}: ${e.message}`, true);
  }
  view.image_in_flight = false;
  const next = view.pending_image;
  view.pending_image = null;
  if (next) LoadImage(next.url, next.frame);
}

// ---------------------------------------------------------------------------------------------
// The live canvas: the overlay image, then each body's outline (at its dragged pose while
// dragged). Redraws on every animation frame while the session runs or a drag is on.
function DragTransform(drag) {
  const a = drag.angle_deg * Math.PI / 180, c = Math.cos(a), s = Math.sin(a);
  const dx = drag.now[0] - drag.start[0], dy = drag.now[1] - drag.start[1];
  return ([u, v]) => {
    const x = u - drag.centre[0], y = v - drag.centre[1];
    return [drag.centre[0] + c * x - s * y + dx, drag.centre[1] + s * x + c * y + dy];
  };
}

function DrawLive() {
  const canvas = $('live');
  const ctx = canvas.getContext('2d');
  if (view.bitmap) {
    ctx.drawImage(view.bitmap, 0, 0, canvas.width, canvas.height);
  } else {
    ctx.fillStyle = '#222';
    ctx.fillRect(0, 0, canvas.width, canvas.height);
  }
  const state = view.state;
  if (!state || !$('show-outline').checked) return;
  ctx.lineWidth = 1.5;
  for (const b of state.bodies) {
    const dragged = view.drag && view.drag.body === b.index;
    const map = dragged ? DragTransform(view.drag) : (p) => p;
    ctx.strokeStyle = dragged ? '#ffd400' : (b.status === 'ok' ? 'rgba(0,220,255,0.8)' : 'rgba(255,120,0,0.9)');
    ctx.beginPath();
    for (const polyline of b.outline || []) {
      polyline.forEach((p, k) => {
        const [u, v] = map(p);
        if (k === 0) ctx.moveTo(u, v); else ctx.lineTo(u, v);
      });
    }
    ctx.stroke();
  }
}

// The newest image is on the canvas now (the browser shows it at its next composite, within
// one display frame); frames skipped over keep no drawn_ms.
function NoteDrawn() {
  if (view.bitmap_frame <= view.drawn_frame) return;
  const shown = stats.frames.findLast((f) => f.frame === view.bitmap_frame);
  if (shown && shown.drawn_ms === undefined) shown.drawn_ms = Date.now();
  view.drawn_frame = view.bitmap_frame;
}

function RenderLoop(now) {
  const running = view.state && view.state.running;
  if (view.dirty || running || view.drag) {
    DrawLive();
    view.dirty = false;
    stats.redraws += 1;
    stats.redraw_times.push(now);
    while (stats.redraw_times.length && stats.redraw_times[0] < now - 1000) stats.redraw_times.shift();
    stats.fps = stats.redraw_times.length;
    NoteDrawn();
  }
  if (view.plots_dirty) {
    DrawPlots();
    view.plots_dirty = false;
  }
  requestAnimationFrame(RenderLoop);
}

// ---------------------------------------------------------------------------------------------
// Dragging an outline: press near a body's outline (within kPickPx image pixels), drag to move
// it, hold shift (or turn the wheel) to rotate it about its outline's centre; release sends
// reset_pose with the shift (px) and rotation (deg, about the optical axis, image x toward y).
const kPickPx = 12;

function CanvasPoint(ev) {
  const canvas = $('live');
  const r = canvas.getBoundingClientRect();
  return [(ev.clientX - r.left) * canvas.width / r.width, (ev.clientY - r.top) * canvas.height / r.height];
}

function SegmentDistance(p, a, b) {
  const ab = [b[0] - a[0], b[1] - a[1]], ap = [p[0] - a[0], p[1] - a[1]];
  const len2 = ab[0] * ab[0] + ab[1] * ab[1];
  const t = len2 > 0 ? Math.max(0, Math.min(1, (ap[0] * ab[0] + ap[1] * ab[1]) / len2)) : 0;
  return Math.hypot(ap[0] - t * ab[0], ap[1] - t * ab[1]);
}

// The body whose outline passes nearest to p (image px), if within kPickPx; else null.
function PickBody(p) {
  let best = null, best_d = kPickPx;
  for (const b of (view.state ? view.state.bodies : [])) {
    for (const polyline of b.outline || []) {
      for (let k = 1; k < polyline.length; ++k) {
        const d = SegmentDistance(p, polyline[k - 1], polyline[k]);
        if (d < best_d) { best_d = d; best = b; }
      }
    }
  }
  return best;
}

function OutlineCentre(body) {
  let su = 0, sv = 0, n = 0;
  for (const polyline of body.outline || []) for (const [u, v] of polyline) { su += u; sv += v; n += 1; }
  return n ? [su / n, sv / n] : [0, 0];
}

function AngleAbout(c, p) { return Math.atan2(p[1] - c[1], p[0] - c[0]) * 180 / Math.PI; }

function OnPointerDown(ev) {
  const p = CanvasPoint(ev);
  const body = PickBody(p);
  if (!body) return;
  ev.preventDefault();
  $('live').setPointerCapture(ev.pointerId);
  view.drag = { body: body.index, start: p, now: p, angle_deg: 0, centre: OutlineCentre(body),
    rotate_from: ev.shiftKey ? AngleAbout(OutlineCentre(body), p) : null, base_angle: 0 };
}

function OnPointerMove(ev) {
  const drag = view.drag;
  if (!drag) return;
  const p = CanvasPoint(ev);
  if (ev.shiftKey) {
    // Shift turns the outline about its centre by the pointer's angle; the shift stays.
    if (drag.rotate_from === null) { drag.rotate_from = AngleAbout(drag.centre, p); drag.base_angle = drag.angle_deg; }
    drag.angle_deg = drag.base_angle + AngleAbout(drag.centre, p) - drag.rotate_from;
  } else {
    if (drag.rotate_from !== null) {
      // Leaving shift: continue the shift from here.
      drag.rotate_from = null;
      drag.start = [p[0] - (drag.now[0] - drag.start[0]), p[1] - (drag.now[1] - drag.start[1])];
    }
    drag.now = p;
  }
  view.dirty = true;
}

function OnWheel(ev) {
  if (!view.drag) return;
  ev.preventDefault();
  view.drag.angle_deg += ev.deltaY > 0 ? 1 : -1;
  view.dirty = true;
}

async function OnPointerUp() {
  const drag = view.drag;
  if (!drag) return;
  const shift = [drag.now[0] - drag.start[0], drag.now[1] - drag.start[1]];
  const msg = { action: 'reset_pose', body: drag.body, shift_px: shift, rotate_deg: drag.angle_deg };
  const result = await Control(msg);
  view.drag = null;
  view.dirty = true;
  view.last_reset = Object.assign({ result }, msg);
}

// ---------------------------------------------------------------------------------------------
// Plots over time (canvas-drawn): translation, angles, error against the truth, and the
// estimated against the measured frame rate (Fig. 4.12).
const kColors = ['#e6194b', '#3cb44b', '#4363d8', '#f58231', '#911eb4', '#42d4f4'];

function DrawChart(canvas, title, series) {
  const ctx = canvas.getContext('2d');
  const w = canvas.width, h = canvas.height, left = 52, right = 8, top = 18, bottom = 18;
  ctx.fillStyle = '#fff';
  ctx.fillRect(0, 0, w, h);
  ctx.fillStyle = '#000';
  ctx.font = '11px sans-serif';
  ctx.fillText(title, left, 12);
  let t0 = Infinity, t1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const s of series) for (const [t, y] of s.points) {
    if (!Number.isFinite(y)) continue;
    t0 = Math.min(t0, t); t1 = Math.max(t1, t); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
  }
  if (!(t1 >= t0) || !(y1 >= y0)) return;
  if (t1 === t0) t1 = t0 + 1;
  if (y1 - y0 < 1e-9) { y0 -= 0.5; y1 += 0.5; }
  const X = (t) => left + (t - t0) / (t1 - t0) * (w - left - right);
  const Y = (y) => top + (y1 - y) / (y1 - y0) * (h - top - bottom);
  ctx.strokeStyle = '#999';
  ctx.strokeRect(left, top, w - left - right, h - top - bottom);
  ctx.fillText(y1.toPrecision(4), 2, top + 8);
  ctx.fillText(y0.toPrecision(4), 2, h - bottom);
  ctx.fillText(`${t0.toFixed(2)} s`, left, h - 4);
  ctx.fillText(`${t1.toFixed(2)} s`, w - right - 50, h - 4);
  let legend_x = left + ctx.measureText(title).width + 12;
  series.forEach((s, i) => {
    ctx.strokeStyle = s.color || kColors[i % kColors.length];
    ctx.setLineDash(s.dash || []);
    ctx.beginPath();
    let pen = false;
    for (const [t, y] of s.points) {
      if (!Number.isFinite(y)) { pen = false; continue; }
      if (pen) ctx.lineTo(X(t), Y(y)); else ctx.moveTo(X(t), Y(y));
      pen = true;
    }
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = ctx.strokeStyle;
    ctx.fillText(s.name, legend_x, 12);
    legend_x += ctx.measureText(s.name).width + 10;
  });
}

function BodySeries(pick, names, units) {
  const n_bodies = view.history.length ? view.history[view.history.length - 1].bodies.length : 0;
  const series = [];
  for (let b = 0; b < n_bodies; ++b) {
    names.forEach((name, k) => series.push({
      name: n_bodies > 1 ? `${b}:${name}` : name, color: kColors[k], dash: b ? [4, 3] : [],
      points: view.history.filter((hst) => hst.bodies[b]).map((hst) => [hst.t_s, pick(hst.bodies[b], k, b)]),
    }));
  }
  return series;
}

function DrawPlots() {
  if (!view.history.length) return;
  // z is tens of mm and moves by microns: plotted against its first value, so that one axis fits.
  const z0 = view.history[0].bodies.map((b) => b.xyz[2]);
  DrawChart($('plot-translation'), 'x, y, z - z0 um', BodySeries((b, k, i) => (k < 2 ? b.xyz[k] : b.xyz[2] - z0[i]), ['x', 'y', 'z-z0']));
  DrawChart($('plot-angles'), 'angles deg', BodySeries((b, k) => b.angles[k], ['rx', 'ry', 'rz']));
  const truth = view.state && view.state.truth;
  DrawChart($('plot-error'), truth ? 'error vs truth px' : 'error px (no truth)',
    truth ? BodySeries((b) => (b.error_px === null ? NaN : b.error_px), ['error']) : []);
  const rate = (key) => view.history.map((hst) => [hst.t_s, hst[key] === null ? NaN : hst[key]]);
  DrawChart($('plot-rate'), 'rate Hz (Fig. 4.12)', [
    { name: 'measured', color: kColors[0], points: rate('measured_hz') },
    { name: 'estimated', color: kColors[2], dash: [4, 3], points: rate('estimated_hz') },
    { name: 'target', color: '#777', dash: [1, 3], points: rate('target_hz') },
  ]);
}

// ---------------------------------------------------------------------------------------------
// The reconstruction browser: points (float32 x, y, z, r, g, b per point), the mesh and the
// cameras of the folder `semvis serve --open DIR` serves, in a WebGL view with orbit controls.
// A click on a point fetches its track's observations.
const recon = { renderer: null, scene: null, camera: null, controls: null, points: null,
  mesh: null, cameras: null, count: 0, positions: null, info: null };
window.semvisRecon = recon;

function CreateReconView() {
  const container = $('recon-view');
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setSize(container.clientWidth, container.clientHeight);
  renderer.setClearColor(0x202020);
  container.appendChild(renderer.domElement);
  recon.renderer = renderer;
  recon.scene = new THREE.Scene();
  recon.scene.add(new THREE.AmbientLight(0x808080));
  const light = new THREE.DirectionalLight(0xffffff, 0.7);
  light.position.set(1, 1, 2);
  recon.scene.add(light);
  recon.camera = new THREE.PerspectiveCamera(40, container.clientWidth / container.clientHeight, 0.1, 1e7);
  recon.controls = new THREE.OrbitControls(recon.camera, renderer.domElement);
  recon.controls.addEventListener('change', RenderRecon);
  renderer.domElement.addEventListener('click', OnReconClick);
}

function RenderRecon() {
  if (recon.renderer) recon.renderer.render(recon.scene, recon.camera);
}

async function FetchOk(path) {
  const res = await Api(path);
  if (!res.ok) throw new Error(`${path}: ${(await res.text()).trim() || res.status}`);
  return res;
}

async function LoadRecon() {
  try {
    const info = await (await FetchOk('/api/recon')).json();
    if (!recon.renderer) CreateReconView();
    for (const key of ['points', 'mesh', 'cameras']) {
      if (recon[key]) { recon.scene.remove(recon[key]); recon[key] = null; }
    }
    recon.info = info;
    const data = new Float32Array(await (await FetchOk('/api/recon/points.bin')).arrayBuffer());
    AddPoints(data);
    if (info.has_mesh) AddMesh(await (await FetchOk('/api/recon/mesh.bin')).arrayBuffer(), info.vertices, info.triangles);
    AddCameras(info.cameras || []);
    FrameView();
    $('recon-info').textContent = `${recon.count} points, ${(info.cameras || []).length} cameras` +
      (recon.mesh ? `, mesh ${recon.mesh_triangles} triangles` : ', no mesh');
    RenderRecon();
  } catch (e) {
    $('recon-info').textContent = `reconstruction: ${e.message}`;
  }
}

function AddPoints(data) {
  const n = Math.floor(data.length / 6);
  const positions = new Float32Array(3 * n), colors = new Float32Array(3 * n);
  // Colours may come as 0..1 or 0..255.
  let max_colour = 0;
  for (let i = 0; i < n; ++i) for (let k = 3; k < 6; ++k) max_colour = Math.max(max_colour, data[6 * i + k]);
  const scale = max_colour > 1.0001 ? 1 / 255 : 1;
  for (let i = 0; i < n; ++i) {
    for (let k = 0; k < 3; ++k) {
      positions[3 * i + k] = data[6 * i + k];
      colors[3 * i + k] = data[6 * i + 3 + k] * scale;
    }
  }
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  geometry.setAttribute('color', new THREE.BufferAttribute(colors, 3));
  geometry.computeBoundingSphere();
  const material = new THREE.PointsMaterial({ size: 2, sizeAttenuation: false, vertexColors: THREE.VertexColors });
  recon.points = new THREE.Points(geometry, material);
  recon.scene.add(recon.points);
  recon.count = n;
  recon.positions = positions;
}

// mesh.bin: float32 x y z per vertex, then uint32 a b c per triangle; the counts are the
// summary's "vertices" and "triangles".
function AddMesh(buffer, v, t) {
  if (buffer.byteLength !== 12 * v + 12 * t) throw new Error(`mesh.bin: ${buffer.byteLength} bytes do not hold ${v} vertices and ${t} triangles`);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(buffer, 0, 3 * v), 3));
  geometry.setIndex(new THREE.BufferAttribute(new Uint32Array(buffer, 12 * v, 3 * t), 1));
  geometry.computeVertexNormals();
  const material = new THREE.MeshLambertMaterial({ color: 0xb0b0c0, side: THREE.DoubleSide,
    transparent: true, opacity: 0.85 });
  recon.mesh = new THREE.Mesh(geometry, material);
  recon.mesh.visible = $('recon-mesh').checked;
  recon.mesh_triangles = t;
  recon.scene.add(recon.mesh);
}

// Cameras: each with `rotation` (camera_from_world rows). Affine cameras look along their third
// row; the frustum is drawn as a box-shaped view volume in front of the cloud.
function AddCameras(cameras) {
  const sphere = recon.points ? recon.points.geometry.boundingSphere : new THREE.Sphere(new THREE.Vector3(), 1);
  const group = new THREE.Group();
  const r = sphere.radius || 1;
  for (const [i, cam] of cameras.entries()) {
    const R = cam.rotation;
    if (!R) continue;
    const ax = new THREE.Vector3(R[0][0], R[0][1], R[0][2]);
    const ay = new THREE.Vector3(R[1][0], R[1][1], R[1][2]);
    const az = new THREE.Vector3(R[2][0], R[2][1], R[2][2]);
    const eye = sphere.center.clone().addScaledVector(az, -1.6 * r);
    const w = 0.3 * r, depth = 0.4 * r;
    const corner = (sx, sy, d) => eye.clone().addScaledVector(ax, sx * w).addScaledVector(ay, sy * w).addScaledVector(az, d);
    const near = [[-1, -1], [1, -1], [1, 1], [-1, 1]].map(([sx, sy]) => corner(sx, sy, 0));
    const far = [[-1, -1], [1, -1], [1, 1], [-1, 1]].map(([sx, sy]) => corner(sx, sy, depth));
    const pts = [];
    for (let k = 0; k < 4; ++k) {
      pts.push(near[k], near[(k + 1) % 4], far[k], far[(k + 1) % 4], near[k], far[k]);
    }
    pts.push(corner(0, 0, 0), corner(0, -1.4, 0));  // "up" tick: the image's -v direction
    const geometry = new THREE.BufferGeometry().setFromPoints(pts);
    group.add(new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color: kColors[i % kColors.length] })));
  }
  group.visible = $('recon-cameras').checked;
  recon.cameras = group;
  recon.scene.add(group);
}

function FrameView() {
  const sphere = recon.points.geometry.boundingSphere;
  recon.controls.target.copy(sphere.center);
  // Obliquely from the front (the cameras look along +z), so that the frusta show in depth.
  const from = new THREE.Vector3(0.8, -0.5, -1).normalize().multiplyScalar(4.5 * (sphere.radius || 1));
  recon.camera.position.copy(sphere.center).add(from);
  recon.camera.up.set(0, -1, 0);  // image v points down
  recon.camera.near = 0.01 * (sphere.radius || 1);
  recon.camera.far = 100 * (sphere.radius || 1);
  recon.camera.updateProjectionMatrix();
  recon.controls.update();
}

// Screen position (CSS px, relative to the canvas) of point i: used by the page test.
recon.ScreenOf = (i) => {
  const v = new THREE.Vector3(recon.positions[3 * i], recon.positions[3 * i + 1], recon.positions[3 * i + 2]);
  v.project(recon.camera);
  const r = recon.renderer.domElement.getBoundingClientRect();
  return [r.left + (v.x + 1) / 2 * r.width, r.top + (1 - v.y) / 2 * r.height];
};

async function OnReconClick(ev) {
  if (!recon.points) return;
  const r = recon.renderer.domElement.getBoundingClientRect();
  const mouse = new THREE.Vector2((ev.clientX - r.left) / r.width * 2 - 1, -(ev.clientY - r.top) / r.height * 2 + 1);
  const raycaster = new THREE.Raycaster();
  raycaster.params.Points.threshold = 1.5 * recon.points.geometry.boundingSphere.radius / 200;
  raycaster.setFromCamera(mouse, recon.camera);
  const hits = raycaster.intersectObject(recon.points);
  recon.last_click = { x: ev.clientX, y: ev.clientY, hits: hits.length };
  if (!hits.length) return;
  hits.sort((a, b) => a.distanceToRay - b.distanceToRay);
  await ShowTrack(hits[0].index);
}

async function ShowTrack(index) {
  const panel = $('recon-track');
  try {
    const track = await (await FetchOk(`/api/recon/track?point=${index}`)).json();
    const obs = track.observations || [];
    const rows = obs.map((o) => `<tr><td>${o.frame}</td><td>${Escape(o.image || '')}</td>` +
      `<td>${Fixed(o.u, 2)}</td><td>${Fixed(o.v, 2)}</td></tr>`).join('');
    panel.innerHTML = `<p>point <b id="track-point">${index}</b>: <b id="track-count">${obs.length}</b> observations</p>` +
      `<table><thead><tr><th>frame</th><th>image</th><th>u px</th><th>v px</th></tr></thead><tbody>${rows}</tbody></table>`;
    recon.track = track;
  } catch (e) {
    panel.textContent = `track of point ${index}: ${e.message}`;
  }
}

function Escape(s) {
  return String(s).replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' }[c]));
}

// ---------------------------------------------------------------------------------------------
async function RefreshState() {
  try {
    const res = await Api('/api/state');
    if (res.ok) OnState(await res.json());
  } catch (e) {
    ShowMessage(`state: ${e.message}`, true);
  }
}

function Wire() {
  $('start').onclick = () => Control({ action: 'start' });
  $('pause').onclick = () => Control({ action: 'pause' });
  $('step').onclick = () => Control({ action: 'step' });
  $('roi-apply').onclick = () => Control({ action: 'roi', on: $('roi').checked, target_hz: Number($('target-hz').value) });
  $('roi').onchange = () => $('roi-apply').onclick();
  $('model-load').onclick = () => Control({ action: 'load_model', body: Number($('model-body').value), path: $('model-path').value });
  $('save').onclick = () => Control({ action: 'save', dir: $('save-dir').value });
  $('show-outline').onchange = () => { view.dirty = true; };
  $('recon-load').onclick = LoadRecon;
  $('recon-mesh').onchange = () => { if (recon.mesh) recon.mesh.visible = $('recon-mesh').checked; RenderRecon(); };
  $('recon-cameras').onchange = () => { if (recon.cameras) recon.cameras.visible = $('recon-cameras').checked; RenderRecon(); };
  const live = $('live');
  live.addEventListener('pointerdown', OnPointerDown);
  live.addEventListener('pointermove', OnPointerMove);
  live.addEventListener('pointerup', OnPointerUp);
  live.addEventListener('wheel', OnWheel, { passive: false });
}

Wire();
RefreshState();
ReadEvents();
requestAnimationFrame(RenderLoop);
