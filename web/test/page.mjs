// The editor's browser-test harness: a server that can be stopped and started again on its port,
// a page with the editor's read-only state (window.dragd3dEditor), the user's gestures (a click on
// the surface, a gizmo drag, typing into a field) and the runner that gives each case a fresh
// server and page (editor_ux_test.mjs, editor_findings_test.mjs).
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import {
  CHROMIUM, CHROMIUM_ARGS, Failure, fail, check, stageMesh, freePort, api, SKIP, loadChromium, testExitCode,
} from './support.mjs';

export const MESH = 'elephant.off';

/** The browser tests' arguments: --binary, --root, --out, --web-dir, --only, --timeout, with
 *  `defaults` over the usual ones; `more(k, v, a)` takes a test's own (true when it did). */
export function parseArgs(argv, defaults = {}, more = () => false) {
  const a = { binary: null, root: null, out: null, webDir: null, only: null, timeout: 900, ...defaults };
  for (let i = 0; i < argv.length; i++) {
    const k = argv[i], v = () => {
      if (i + 1 >= argv.length) fail(`${k} needs a value`);
      return argv[++i];
    };
    if (k === '--binary') a.binary = path.resolve(v());
    else if (k === '--root') a.root = path.resolve(v());
    else if (k === '--out') a.out = path.resolve(v());
    else if (k === '--web-dir') a.webDir = path.resolve(v());
    else if (k === '--only') a.only = v().split(',');
    else if (k === '--timeout') a.timeout = Number(v());
    else if (!more(k, v, a)) fail(`unknown argument ${k}`);
  }
  if (!a.binary || !a.root || !a.out) fail('--binary, --root and --out are required');
  return a;
}

const T0 = Date.now();
let testName = 'editor test';
export function log(msg) {
  console.log(`${testName}: [${((Date.now() - T0) / 1000).toFixed(0)} s] ${msg}`);
}

// ---------------------------------------------------------------------------------------------
// A server we can stop and start again on the same port (p06).

export class Server {
  constructor(args, root) { this.args = args; this.root = root; this.child = null; }

  async start(port) {
    this.port = port || this.port || await freePort();
    const argv = ['serve', '--root', this.root, '--host', '127.0.0.1', '--port', String(this.port)];
    if (this.args.webDir) argv.push('--web-dir', this.args.webDir);
    const child = spawn(this.args.binary, argv, { stdio: ['ignore', 'pipe', 'pipe'] });
    this.child = child;
    let out = '';
    this.exited = new Promise((resolve) => child.on('exit', resolve));
    await new Promise((resolve, reject) => {
      const timer = setTimeout(() => reject(new Failure(`serve printed no URL in 30 s: ${out.trim().split('\n').pop()}`)), 30000);
      const on = (d) => {
        out += d;
        if (/http:\/\/127\.0\.0\.1:\d+/.test(out)) { clearTimeout(timer); resolve(); }
      };
      child.stdout.on('data', on);
      child.stderr.on('data', on);
      child.on('exit', (code) => { clearTimeout(timer); reject(new Failure(`serve exited (${code}): ${out.trim().split('\n').pop()}`)); });
    });
    this.url = `http://127.0.0.1:${this.port}/`;
    return this.url;
  }

  async kill() {
    if (this.child && this.child.exitCode == null && this.child.signalCode == null) {
      this.child.kill('SIGKILL');
      await this.exited;
    }
    this.child = null;
  }
}

// ---------------------------------------------------------------------------------------------
// The page

export async function openPage(ctx, browser, { width = 1280, height = 800, context = null } = {}) {
  const page = context ? await context.newPage() : await browser.newPage({ viewport: { width, height }, deviceScaleFactor: 1 });
  if (context) await page.setViewportSize({ width, height });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e.message || e).split('\n')[0]));
  const ed = (expr) => page.evaluate(`window.dragd3dEditor.${expr}`);
  const until = async (what, fn, arg, timeout = 30000) => {
    try {
      await page.waitForFunction(fn, arg, { timeout, polling: 50 });
    } catch {
      const err = await page.evaluate(() => window.dragd3dEditor && window.dragd3dEditor.lastError).catch(() => null);
      fail(`timed out waiting for ${what}` + (err ? ` (page: ${err})` : '') + (errors.length ? ` (page error: ${errors[0]})` : ''));
    }
  };
  const P = { page, ed, until, errors };
  ctx.pages.push(page);
  return P;
}

export async function load(P, url, mesh = MESH) {
  await P.page.goto(`${url}?mesh=${encodeURIComponent(mesh)}`);
  await P.until('the editor', () => !!window.dragd3dEditor, null, 20000);
  await P.until('the mesh to load', (m) => window.dragd3dEditor.ready && window.dragd3dEditor.meshPath === m, mesh, 60000);
  await P.until('the page to render', () => window.dragd3dEditor.renderIdle, null, 10000);
}

/** The canvas's centre on the page. */
export async function viewCentre(P) {
  const r = await P.page.locator('#gl').boundingBox();
  return { x: r.x + r.width / 2, y: r.y + r.height / 2, r };
}

/** Clicks the surface near page point (x, y) (spiralling out) until a handle is added. */
export async function placeHandle(P, near) {
  const n0 = await P.ed('handles.length');
  const c = near || await P.ed(`project(${JSON.stringify(await meshCentre(P))})`);
  for (let i = 0; i < 60; i++) {
    const r = 10 * i, a = 2.4 * i;
    await P.page.mouse.click(c.x + r * Math.cos(a), c.y + r * Math.sin(a));
    if (await P.ed('handles.length') > n0) return (await P.ed('handles'))[n0];
  }
  fail('no click on the surface placed a handle');
}

/** The mesh as the server sends it: positions (float32 #V×3), faces (uint32 #F×3), bbox. */
export async function meshInfo(url, mesh = MESH) {
  const m = await (await api(`${url}api/mesh?path=${encodeURIComponent(mesh)}`)).json();
  const f32 = (s) => { const b = Buffer.from(s, 'base64'); return new Float32Array(b.buffer, b.byteOffset, b.byteLength / 4); };
  const u32 = (s) => { const b = Buffer.from(s, 'base64'); return new Uint32Array(b.buffer.slice(b.byteOffset, b.byteOffset + b.byteLength)); };
  return { V: f32(m.positions), F: u32(m.faces), min: m.bbox_min, max: m.bbox_max, diag: m.diagonal };
}

let meshCache = null;
export async function meshCentre(P) {
  const url = new URL(P.page.url());
  meshCache ||= await meshInfo(`${url.origin}/`);
  return [0, 1, 2].map((k) => (meshCache.min[k] + meshCache.max[k]) / 2);
}

/** Drags handle i's target by (dx, dy) px with the gizmo's centre. */
export async function dragTarget(P, i, dx, dy) {
  const t = (await P.ed('handles'))[i].target;
  const p = await P.ed(`project(${JSON.stringify(t)})`);
  await P.page.mouse.move(p.x, p.y);
  await P.page.mouse.down();
  for (let k = 1; k <= 10; k++) await P.page.mouse.move(p.x + dx * k / 10, p.y + dy * k / 10);
  await P.page.mouse.up();
  return (await P.ed('handles'))[i].target;
}

/** Types into a field the way a user does: click, select all, type. */
export async function typeInto(P, selector, text) {
  await P.page.click(selector, { clickCount: 3 });
  await P.page.keyboard.press('Control+A');
  await P.page.keyboard.type(text);
  await P.page.keyboard.press('Enter');
}

export async function setIterations(P, n, lrDecay = null) {
  await typeInto(P, '#iterations', String(n));
  if (lrDecay != null) {
    if (!(await P.page.locator('#lr-decay').isVisible())) await P.page.click('summary:has-text("Optimiser")');
    await typeInto(P, '#lr-decay', String(lrDecay));
  }
}

export async function clickRun(P) {
  const n = await P.ed('jobsStarted');
  await P.page.click('#run-btn');
  await P.until('the job to start', (k) => window.dragd3dEditor.jobsStarted > k && window.dragd3dEditor.jobId, n, 30000);
  return P.ed('jobId');
}

export const ENDED = ['done', 'stopped', 'failed', 'lost'];
export async function waitEnded(P, timeout = 60000) {
  await P.until('the job to end', (e) => e.includes(window.dragd3dEditor.jobStatus), ENDED, timeout);
}

/** Sets the iterations (and the learning-rate decay), moves the mouse off the view and clicks
 *  Run; `wait`: until the job ends. Returns the job's id. */
export async function runEdit(P, iterations, { lrDecay = null, wait = true, timeout = 60000 } = {}) {
  await setIterations(P, iterations, lrDecay);
  await P.page.mouse.move(0, 0);
  const id = await clickRun(P);
  if (wait) await waitEnded(P, timeout);
  return id;
}

/** The page's 4-significant-digit rendering of a figure (status.js fmt). */
export function fmt(x) {
  if (x == null || !Number.isFinite(x)) return '–';
  return Math.abs(x) >= 1e-3 && Math.abs(x) < 1e4 ? x.toPrecision(4) : x.toExponential(2);
}

/** An element is in the viewport, not scrolled away, and on top at its centre. */
export async function inSight(P, selector) {
  return P.page.evaluate((s) => {
    const el = document.querySelector(s);
    if (!el) return `${s}: no such element`;
    const r = el.getBoundingClientRect();
    if (r.width === 0 || r.height === 0) return `${s}: not displayed`;
    if (r.top < 0 || r.left < 0 || r.bottom > innerHeight + 0.5 || r.right > innerWidth + 0.5) {
      return `${s}: at y ${r.top.toFixed(0)}–${r.bottom.toFixed(0)}, outside the ${innerWidth}×${innerHeight} viewport`;
    }
    const top = document.elementFromPoint(r.left + Math.min(8, r.width / 2), r.top + Math.min(6, r.height / 2));
    if (!top || !(el === top || el.contains(top))) return `${s}: covered by ${top ? top.id || top.tagName : 'nothing'}`;
    return null;
  }, selector);
}

/** Runs `cases` ({name: async (ctx) => note}), each on a fresh server over a fresh root that
 *  `stage(args, root)` fills (default: the elephant), and exits with the verdict. */
export async function runCases(name, cases, stage = (args, root) => stageMesh(args.root, MESH, root)) {
  testName = name;
  process.exit(await testExitCode(name, () => main(cases, stage)));
}

async function main(CASES, stage) {
  const args = parseArgs(process.argv.slice(2));
  const chromium = await loadChromium(testName);
  if (!chromium) return SKIP;
  check(fs.existsSync(args.binary), `no binary ${args.binary}`);
  fs.mkdirSync(args.out, { recursive: true });
  const browser = await chromium.launch({ executablePath: CHROMIUM, args: CHROMIUM_ARGS });
  const timer = setTimeout(() => { console.log(`${testName}: FAIL: took longer than ${args.timeout} s`); process.exit(1); }, args.timeout * 1000);
  const failed = [];
  try {
    for (const [name, fn] of Object.entries(CASES)) {
      if (args.only && !args.only.some((o) => name.startsWith(o))) continue;
      const caseOut = path.join(args.out, name);
      const root = path.join(caseOut, 'root');
      fs.rmSync(caseOut, { recursive: true, force: true });
      stage(args, root);
      const server = new Server(args, root);
      const ctx = { browser, server, root, caseOut, pages: [], contexts: [] };
      try {
        ctx.url = await server.start();
        const note = await fn(ctx);
        log(`PASS ${name}: ${note}`);
      } catch (e) {
        const msg = e instanceof Failure ? e.message : String(e && e.stack || e).split('\n').slice(0, 2).join(' ');
        log(`FAIL ${name}: ${msg.split('\n')[0]}`);
        if (ctx.pages.length) await ctx.pages[ctx.pages.length - 1].screenshot({ path: path.join(caseOut, 'fail.png') }).catch(() => {});
        failed.push(name);
      } finally {
        for (const p of ctx.pages) await p.close().catch(() => {});
        for (const c of ctx.contexts) await c.close().catch(() => {});
        await server.kill();
      }
    }
  } finally {
    clearTimeout(timer);
    await browser.close();
  }
  check(!failed.length, `${failed.length} case(s) failed: ${failed.join(', ')}`);
  log('pass');
  return 0;
}
