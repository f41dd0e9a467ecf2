// Shared by the viewer test and bench: start `semvis serve` (or the mock) on a free port,
// launch Debian's Chromium through playwright-core, and poll with a deadline.
'use strict';
const { spawn } = require('child_process');
const fs = require('fs');
const net = require('net');
const path = require('path');
const { chromium } = require('playwright-core');

function FreePort() {
  return new Promise((resolve, reject) => {
    const srv = net.createServer();
    srv.on('error', reject);
    srv.listen(0, '127.0.0.1', () => {
      const { port } = srv.address();
      srv.close(() => resolve(port));
    });
  });
}

const Sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// Polls fn() every period_ms until it returns a truthy value (returned) or timeout_ms passes.
async function WaitFor(fn, timeout_ms, what, period_ms = 50) {
  const end = Date.now() + timeout_ms;
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() > end) throw new Error(`timed out after ${timeout_ms} ms waiting for ${what}`);
    await Sleep(period_ms);
  }
}

function Median(xs) {
  const s = [...xs].sort((a, b) => a - b);
  return s.length ? s[Math.floor(s.length / 2)] : NaN;
}

const Fetch = (url, init) => fetch(url, Object.assign({ cache: 'no-store' }, init));

const Server = {
  // options: {mock, semvis, scenario, recon, open_only (no session: --open only), log,
  // extra: [args]}. Resolves once the server prints its address.
  async Start(options) {
    const port = await FreePort();
    let cmd, args;
    if (options.mock) {
      cmd = process.execPath;
      args = [path.join(__dirname, 'mock_server.js'), '--port', String(port)];
    } else {
      if (!options.semvis || !(options.scenario || options.open_only)) throw new Error('need --semvis BIN and --scenario FILE (or --mock)');
      cmd = options.semvis;
      args = ['serve', '--port', String(port)];
      if (!options.open_only) args.push('--scenario', options.scenario);
      if (options.recon) args.push('--open', options.recon);
    }
    args.push(...(options.extra || []));
    const log = fs.openSync(options.log, 'w');
    const child = spawn(cmd, args, { stdio: ['ignore', log, log] });
    let exited = null;
    child.on('exit', (code, signal) => { exited = { code, signal }; });
    child.on('error', (e) => { exited = { code: e.message, signal: null }; });
    const url = `http://127.0.0.1:${port}`;
    // Ready once it prints "serving http://ADDR:PORT/[?token=T]".
    let token = '';
    try {
      await WaitFor(async () => {
        const text = fs.readFileSync(options.log, 'utf8');
        if (exited) throw new Error(`${path.basename(cmd)} ${args.join(' ')} exited (${exited.code ?? exited.signal}): ${text.trim().slice(-500)}`);
        const m = /serving http:\/\/\S+?\/(\?token=(\w+))?(\s|$)/.exec(text);
        if (m) token = m[2] || '';
        return !!m;
      }, 30000, `${cmd} to print "serving http://..."`, 100);
    } catch (e) {
      child.kill('SIGKILL');
      throw e;
    }
    return {
      url, token, child, pid: child.pid,
      async Stop() {
        if (exited) return exited;
        child.kill('SIGTERM');
        const end = Date.now() + 5000;
        while (!exited && Date.now() < end) await Sleep(50);
        if (!exited) child.kill('SIGKILL');
        return exited;
      },
    };
  },
};

const Browser = {
  // Headless Chromium from Debian; SwiftShader gives WebGL without a GPU. Compositing in
  // software: through SwiftShader's GL it held 14-19 redraws/s on this 2-core machine, in
  // software 61 (the mock server, a 512 x 512 image).
  Launch(executable) {
    return chromium.launch({
      executablePath: executable, headless: true,
      args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--disable-gpu-compositing',
        '--disable-background-timer-throttling', '--disable-renderer-backgrounding'],
    });
  },
};

module.exports = { Browser, Server, WaitFor, Median, Fetch, Sleep, FreePort };
