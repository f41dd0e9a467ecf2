// A development stand-in for `semvis serve`: the same HTTP contract (docs/viewer.md) over a
// fake session, so that the page can be worked on without the C++ server. It is not used by
// the tests, which drive the real server. One square body circles the field; its "tracked"
// pose halves its offset from the truth each frame; ROI on raises the rate to the target.
//
//   node tests/web/mock_server.js [--port P] [--token T]
'use strict';
const http = require('http');
const fs = require('fs');
const path = require('path');
const zlib = require('zlib');

const args = process.argv.slice(2);
function Arg(name, fallback) {
  const i = args.indexOf(name);
  return i >= 0 && i + 1 < args.length ? args[i + 1] : fallback;
}
const port = Number(Arg('--port', '8090'));
const token = Arg('--token', '');
const webDir = path.resolve(__dirname, '../../web');
const threeDir = '/usr/share/javascript/three';
const kSize = 512;
const kPixelM = 1e-6;  // 1 um per pixel at z = 50 mm

// PNG encoding (grayscale 8 bit) with zlib from node and a CRC-32 table.
const crcTable = new Uint32Array(256).map((_, n) => {
  let c = n;
  for (let k = 0; k < 8; ++k) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
  return c >>> 0;
});
function Crc32(buf) {
  let c = 0xffffffff;
  for (const b of buf) c = crcTable[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}
function Chunk(type, data) {
  const len = Buffer.alloc(4);
  len.writeUInt32BE(data.length);
  const td = Buffer.concat([Buffer.from(type, 'ascii'), data]);
  const crc = Buffer.alloc(4);
  crc.writeUInt32BE(Crc32(td));
  return Buffer.concat([len, td, crc]);
}
function EncodePng(gray, w, h) {
  const raw = Buffer.alloc((w + 1) * h);
  for (let y = 0; y < h; ++y) gray.copy(raw, y * (w + 1) + 1, y * w, (y + 1) * w);
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(w, 0);
  ihdr.writeUInt32BE(h, 4);
  ihdr[8] = 8;
  ihdr[9] = 0;
  return Buffer.concat([Buffer.from([137, 80, 78, 71, 13, 10, 26, 10]), Chunk('IHDR', ihdr),
    Chunk('IDAT', zlib.deflateSync(raw, { level: 1 })), Chunk('IEND', Buffer.alloc(0))]);
}

const session = {
  frame: 0, t_s: 0, running: false, roi: false, target_hz: 20, offset: [0, 0], angle_deg: 0,
  est: [256, 256], est_angle: 0, png: null,
};
function Truth(t) { return [256 + 60 * Math.cos(0.5 * t), 256 + 60 * Math.sin(0.5 * t)]; }
function Outline(c, angle_deg) {
  const a = angle_deg * Math.PI / 180, h = 40;
  const corners = [[-h, -h], [h, -h], [h, h], [-h, h]].map(([x, y]) =>
    [c[0] + Math.cos(a) * x - Math.sin(a) * y, c[1] + Math.sin(a) * x + Math.cos(a) * y]);
  return corners.map((p, i) => [p, corners[(i + 1) % 4]]);
}
function Rate() { return session.roi ? session.target_hz : 8; }
function Step() {
  const before = Truth(session.t_s);
  session.frame += 1;
  session.t_s += 1 / Rate();
  const truth = Truth(session.t_s);
  for (let k = 0; k < 2; ++k) session.est[k] = truth[k] + 0.5 * (session.est[k] - before[k]);
  session.est_angle *= 0.5;
  const img = Buffer.alloc(kSize * kSize, 40);
  for (let y = Math.max(0, Math.round(truth[1] - 40)); y < Math.min(kSize, truth[1] + 40); ++y)
    for (let x = Math.max(0, Math.round(truth[0] - 40)); x < Math.min(kSize, truth[0] + 40); ++x)
      img[y * kSize + x] = 180;
  session.png = EncodePng(img, kSize, kSize);
  session.scan_end_ms = Date.now();
  Broadcast();
}
function State() {
  const truth = Truth(session.t_s);
  const err = Math.hypot(truth[0] - session.est[0], truth[1] - session.est[1]);
  const a = session.est_angle * Math.PI / 180;
  return {
    frame: session.frame, t_s: session.t_s, running: session.running, roi: session.roi,
    target_hz: session.target_hz, measured_hz: Rate(), estimated_hz: Rate() * 1.05, kind: session.roi ? 'roi' : 'full',
    image: { width: kSize, height: kSize }, truth: true,
    bodies: [{
      index: 0, name: 'square', status: err < 15 ? 'ok' : 'lost', reason: err < 15 ? '' : 'few samples',
      pose: {
        rotation: [[Math.cos(a), -Math.sin(a), 0], [Math.sin(a), Math.cos(a), 0], [0, 0, 1]],
        translation: [(session.est[0] - 256) * kPixelM, (session.est[1] - 256) * kPixelM, 0.05],
      },
      rms_px: 0.2, sigma_px: 0.05, error_px: err, outline: Outline(session.est, session.est_angle),
    }],
  };
}
const clients = new Set();
function Broadcast() {
  const data = Object.assign(State(), { scan_end_ms: session.scan_end_ms,
    frame_url: `/api/frame.png?n=${session.frame}` });
  for (const res of clients) res.write(`event: frame\ndata: ${JSON.stringify(data)}\n\n`);
}
let timer = null;
function SetRunning(on) {
  session.running = on;
  clearTimeout(timer);
  const tick = () => { Step(); timer = setTimeout(tick, 1000 / Rate()); };
  if (on) tick();
}

function Send(res, code, type, body) {
  res.writeHead(code, { 'Content-Type': type, 'Cache-Control': 'no-store' });
  res.end(body);
}
function Bad(res, line) { Send(res, 400, 'text/plain', line + '\n'); }
function Control(msg, res) {
  switch (msg.action) {
    case 'start': SetRunning(true); break;
    case 'pause': SetRunning(false); break;
    case 'step': Step(); break;
    case 'roi':
      if (typeof msg.on !== 'boolean') return Bad(res, 'roi: "on" must be true or false');
      if (msg.target_hz !== undefined && !(msg.target_hz > 0)) return Bad(res, `roi: target_hz ${msg.target_hz} must be > 0`);
      session.roi = msg.on;
      if (msg.target_hz !== undefined) session.target_hz = msg.target_hz;
      break;
    case 'reset_pose':
      if (msg.body !== 0) return Bad(res, `reset_pose: no body ${msg.body}`);
      if (msg.shift_px) { session.est[0] += msg.shift_px[0]; session.est[1] += msg.shift_px[1]; }
      if (msg.rotate_deg) session.est_angle += msg.rotate_deg;
      break;
    case 'save':
      if (typeof msg.dir !== 'string' || !msg.dir) return Bad(res, 'save: "dir" must be a folder');
      break;
    case 'load_model':
      return Bad(res, `load_model: the mock server loads no models (${msg.path})`);
    default: return Bad(res, `control: unknown action ${JSON.stringify(msg.action)}`);
  }
  Send(res, 200, 'application/json', JSON.stringify({ ok: true }));
}

// A small random point cloud with two affine cameras for the reconstruction browser.
const recon = (() => {
  const n = 2000, pts = new Float32Array(n * 6);
  for (let i = 0; i < n; ++i) {
    const th = 2 * Math.PI * Math.random(), ph = Math.acos(2 * Math.random() - 1), r = 100;
    pts.set([r * Math.sin(ph) * Math.cos(th), r * Math.sin(ph) * Math.sin(th), r * Math.cos(ph),
      0.3 + 0.7 * Math.random(), 0.6, 0.6], i * 6);
  }
  // A tetrahedron inside the cloud as the mesh.
  const vertices = new Float32Array([0, 0, 60, 60, 0, -30, -30, 52, -30, -30, -52, -30]);
  const triangles = new Uint32Array([0, 1, 2, 0, 2, 3, 0, 3, 1, 1, 3, 2]);
  const mesh = Buffer.concat([Buffer.from(vertices.buffer), Buffer.from(triangles.buffer)]);
  return { n, pts, mesh };
})();

const types = { '.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css' };
function Static(root, rel, res) {
  const file = path.resolve(root, '.' + path.posix.normalize('/' + rel));
  if (!file.startsWith(root + path.sep) || !fs.existsSync(file) || !fs.statSync(file).isFile())
    return Send(res, 404, 'text/plain', `not found: ${rel}\n`);
  Send(res, 200, types[path.extname(file)] || 'application/octet-stream', fs.readFileSync(file));
}

http.createServer((req, res) => {
  const url = new URL(req.url, 'http://x');
  if (token) {
    const cookie = /(?:^|;\s*)semvis_token=(\w+)/.exec(req.headers.cookie || '');
    if (req.headers.authorization !== `Bearer ${token}` && url.searchParams.get('token') !== token &&
        !(cookie && cookie[1] === token)) return Send(res, 401, 'text/plain', 'missing or wrong token\n');
    if (url.searchParams.get('token')) res.setHeader('Set-Cookie', `semvis_token=${token}; Path=/; HttpOnly; SameSite=Strict`);
  }
  if (url.pathname === '/') return Static(webDir, 'index.html', res);
  if (url.pathname.startsWith('/vendor/three/')) return Static(threeDir, url.pathname.slice(14), res);
  if (url.pathname === '/api/state') return Send(res, 200, 'application/json', JSON.stringify(State()));
  if (url.pathname === '/api/frame.png') {
    if (!session.png) return Send(res, 404, 'text/plain', 'no frame yet\n');
    return Send(res, 200, 'image/png', session.png);
  }
  if (url.pathname === '/api/events') {
    res.writeHead(200, { 'Content-Type': 'text/event-stream', 'Cache-Control': 'no-store' });
    res.write(': hello\n\n');
    clients.add(res);
    req.on('close', () => clients.delete(res));
    return;
  }
  if (url.pathname === '/api/control' && req.method === 'POST') {
    let body = '';
    req.on('data', (d) => { body += d; });
    req.on('end', () => {
      let msg;
      try { msg = JSON.parse(body); } catch (e) { return Bad(res, `control: malformed JSON: ${e.message}`); }
      Control(msg, res);
    });
    return;
  }
  if (url.pathname === '/api/recon') {
    return Send(res, 200, 'application/json', JSON.stringify({ points: recon.n, has_mesh: true, vertices: 4, triangles: 4,
      cameras: [{ rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]] },
        { rotation: [[0.98, 0, 0.17], [0, 1, 0], [-0.17, 0, 0.98]] }] }));
  }
  if (url.pathname === '/api/recon/points.bin') return Send(res, 200, 'application/octet-stream', Buffer.from(recon.pts.buffer));
  if (url.pathname === '/api/recon/mesh.bin') return Send(res, 200, 'application/octet-stream', recon.mesh);
  if (url.pathname === '/api/recon/track') {
    const i = Number(url.searchParams.get('point'));
    if (!(i >= 0 && i < recon.n)) return Bad(res, `track: point ${url.searchParams.get('point')} out of range`);
    return Send(res, 200, 'application/json', JSON.stringify({ point: i,
      observations: [{ frame: 0, image: 'a.jpg', u: 10, v: 20 }, { frame: 1, image: 'b.jpg', u: 12, v: 20 }] }));
  }
  if (!url.pathname.startsWith('/api/')) return Static(webDir, url.pathname.slice(1), res);
  Send(res, 404, 'text/plain', `unknown endpoint ${url.pathname}\n`);
}).listen(port, '127.0.0.1', () => console.log(`serving http://127.0.0.1:${port}/${token ? `?token=${token}` : ''} (mock)`));
