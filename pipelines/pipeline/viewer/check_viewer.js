#!/usr/bin/env node
// Opens a report.html in headless Chromium (software WebGL: SwiftShader) over the DevTools protocol on a pipe,
// and records what the report's browser test checks:
//   OUT/before.png   the viewer's canvas once it has rendered
//   OUT/after.png    the same after a scripted orbit (a mouse drag across the canvas)
//   OUT/mesh.png     when the page has a mesh: the mesh alone (its checkbox on, the points' off)
//   OUT/result.json  {state, frames, requests, console, exceptions, camera_click, mesh_shown, canvas}
// Every request the page makes is recorded (file:, data: and blob: ones too), and so is every console message
// and uncaught exception. No dependency beyond Node.js itself (18 or later).
//
// Usage: node check_viewer.js --chromium /usr/bin/chromium --page report.html --out DIR [--timeout_s 90]
'use strict';
const { spawn } = require('child_process');
const fs = require('fs');
const path = require('path');

function parseArgs(argv) {
  const args = { chromium: 'chromium', timeout_s: 90 };
  for (let i = 2; i < argv.length; i += 2) {
    const key = argv[i].replace(/^--/, '');
    if (!(key in { chromium: 1, page: 1, out: 1, timeout_s: 1 }) || i + 1 >= argv.length) {
      throw new Error('check_viewer: bad argument ' + argv[i]);
    }
    args[key] = argv[i + 1];
  }
  if (!args.page || !args.out) throw new Error('check_viewer: --page and --out are required');
  return args;
}

class Browser {
  constructor(binary, profile) {
    this.next = 1;
    this.pending = new Map();
    this.listeners = [];
    this.buffer = '';
    this.proc = spawn(binary, [
      '--headless=new', '--no-sandbox', '--remote-debugging-pipe', '--user-data-dir=' + profile,
      '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
      '--no-first-run', '--no-default-browser-check', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--disable-extensions', '--window-size=1280,1000',
      'about:blank',
    ], { stdio: ['ignore', 'ignore', 'pipe', 'pipe', 'pipe'] });
    this.stderr = '';
    this.proc.stderr.on('data', (d) => { this.stderr += d.toString(); });
    this.proc.stdio[4].on('data', (chunk) => this.onData(chunk));
    this.exited = new Promise((resolve) => this.proc.on('exit', resolve));
  }
  onData(chunk) {
    this.buffer += chunk.toString();
    let end;
    while ((end = this.buffer.indexOf('\0')) >= 0) {
      const message = JSON.parse(this.buffer.slice(0, end));
      this.buffer = this.buffer.slice(end + 1);
      if (message.id !== undefined && this.pending.has(message.id)) {
        const { resolve, reject } = this.pending.get(message.id);
        this.pending.delete(message.id);
        if (message.error) reject(new Error(JSON.stringify(message.error)));
        else resolve(message.result);
      } else if (message.method) {
        for (const listener of this.listeners) listener(message);
      }
    }
  }
  send(method, params = {}, sessionId = undefined) {
    const id = this.next++;
    const message = { id, method, params };
    if (sessionId) message.sessionId = sessionId;
    this.proc.stdio[3].write(JSON.stringify(message) + '\0');
    return new Promise((resolve, reject) => this.pending.set(id, { resolve, reject }));
  }
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function main() {
  const args = parseArgs(process.argv);
  fs.mkdirSync(args.out, { recursive: true });
  const deadline = Date.now() + Number(args.timeout_s) * 1000;
  const browser = new Browser(args.chromium, path.join(args.out, 'profile'));
  const result = { state: 'not loaded', requests: [], console: [], exceptions: [] };
  const finish = async (code) => {
    fs.writeFileSync(path.join(args.out, 'result.json'), JSON.stringify(result, null, 1));
    try { await Promise.race([browser.send('Browser.close'), sleep(3000)]); } catch (e) { /* gone already */ }
    browser.proc.kill('SIGKILL');
    process.exit(code);
  };
  const watchdog = setTimeout(() => {
    result.state = 'timed out (' + result.state + ')';
    result.chromium_stderr = browser.stderr.slice(-4000);
    finish(3);
  }, Number(args.timeout_s) * 1000);

  const { targetId } = await browser.send('Target.createTarget', { url: 'about:blank' });
  const { sessionId } = await browser.send('Target.attachToTarget', { targetId, flatten: true });
  const page = (method, params) => browser.send(method, params, sessionId);
  let loaded = false;
  browser.listeners.push((m) => {
    if (m.sessionId !== sessionId) return;
    if (m.method === 'Network.requestWillBeSent') {
      result.requests.push(m.params.request.url.slice(0, 200));
    } else if (m.method === 'Runtime.consoleAPICalled') {
      const text = m.params.args.map((a) => (a.value !== undefined ? String(a.value) : a.description || a.type)).join(' ');
      result.console.push({ type: m.params.type, text: text.slice(0, 500) });
    } else if (m.method === 'Runtime.exceptionThrown') {
      const d = m.params.exceptionDetails;
      result.exceptions.push(((d.exception && d.exception.description) || d.text).slice(0, 500));
    } else if (m.method === 'Log.entryAdded') {
      result.console.push({ type: 'log.' + m.params.entry.level, text: m.params.entry.text.slice(0, 500) });
    } else if (m.method === 'Page.loadEventFired') {
      loaded = true;
    }
  });
  for (const domain of ['Page', 'Runtime', 'Log', 'Network']) await page(domain + '.enable');
  await page('Emulation.setDeviceMetricsOverride', { width: 1280, height: 1000, deviceScaleFactor: 1, mobile: false });
  await page('Page.navigate', { url: 'file://' + path.resolve(args.page) });
  while (!loaded && Date.now() < deadline) await sleep(100);
  result.state = 'loaded';

  const evaluate = async (expression) => {
    const r = await page('Runtime.evaluate', { expression, returnByValue: true, awaitPromise: true });
    if (r.exceptionDetails) throw new Error('evaluate failed: ' + r.exceptionDetails.text);
    return r.result.value;
  };
  // The viewer sets body[data-viewer] to "ready" after its first frame, "no-webgl" or "error: ..." otherwise.
  let state = '';
  while (Date.now() < deadline) {
    state = (await evaluate('document.body.dataset.viewer || ""')) || '';
    if (state && state !== 'loading') break;
    await sleep(200);
  }
  result.state = state || 'viewer never started';
  if (state !== 'ready') return finish(0);

  const rect = await evaluate(`(() => { const c = document.querySelector('#viewer canvas');
      c.scrollIntoView({block: 'center'}); const r = c.getBoundingClientRect();
      return {x: r.left, y: r.top, width: r.width, height: r.height,
              page_x: r.left + window.scrollX, page_y: r.top + window.scrollY}; })()`);
  result.canvas = rect;
  const frames = () => evaluate('Number(document.body.dataset.viewerFrames || 0)');
  // Waits until the viewer has drawn a frame after `since` frames, plus one animation frame for compositing.
  const settle = async (since) => {
    while ((await frames()) <= since && Date.now() < deadline) await sleep(100);
    await evaluate('new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))');
  };
  const shot = async (name) => {
    const { data } = await page('Page.captureScreenshot', {
      format: 'png', clip: { x: rect.page_x, y: rect.page_y, width: rect.width, height: rect.height, scale: 1 } });
    fs.writeFileSync(path.join(args.out, name), Buffer.from(data, 'base64'));
  };
  await settle(0);
  await shot('before.png');

  // A scripted orbit: a left-button drag of 40% of the canvas width to the right and 15% of its height down.
  const f0 = await frames();
  const cx = rect.x + rect.width / 2, cy = rect.y + rect.height / 2;
  const mouse = (type, x, y, buttons) => page('Input.dispatchMouseEvent',
    { type, x, y, button: 'left', buttons, clickCount: type === 'mouseMoved' ? 0 : 1 });
  await mouse('mousePressed', cx, cy, 1);
  for (let k = 1; k <= 10; ++k) {
    await mouse('mouseMoved', cx + 0.04 * k * rect.width, cy + 0.015 * k * rect.height, 1);
    await sleep(30);
  }
  await mouse('mouseReleased', cx + 0.4 * rect.width, cy + 0.15 * rect.height, 0);
  await settle(f0);
  await sleep(300);  // orbit damping, if any, comes to rest
  await settle(await frames() - 1);
  await shot('after.png');
  result.frames = await frames();

  // Click the first camera whose frustum is on screen (where the viewer says it is) and read what the side
  // panel shows.
  const target = await evaluate(`(() => { const v = window.mvs2Viewer; if (!v) return null;
      for (let i = 0; i < 10000; ++i) { const p = v.cameraOnScreen(i); if (p) return p; if (p === undefined) break; }
      return null; })()`);
  if (target) {
    await mouse('mousePressed', rect.x + target.x, rect.y + target.y, 1);
    await mouse('mouseReleased', rect.x + target.x, rect.y + target.y, 0);
    await sleep(300);
    result.camera_click = await evaluate(`(() => { const p = document.getElementById('viewer-camera');
        const imgs = Array.from(p.querySelectorAll('img'));
        return {name: p.dataset.name || '', images: imgs.length,
                decoded: imgs.filter((i) => i.complete && i.naturalWidth > 0).length}; })()`);
  }
  // With a mesh: switch it on and the points off, and draw again.
  const f1 = await frames();
  const hasMesh = await evaluate(`(() => { const m = document.getElementById('viewer-show-mesh'); if (!m) return false;
      m.click(); document.getElementById('viewer-show-points').click(); return true; })()`);
  if (hasMesh) {
    await settle(f1);
    await shot('mesh.png');
  }
  result.mesh_shown = hasMesh;
  result.state = 'ready';
  clearTimeout(watchdog);
  return finish(0);
}

main().catch((e) => {
  process.stderr.write(String(e.stack || e) + '\n');
  process.exit(2);
});
