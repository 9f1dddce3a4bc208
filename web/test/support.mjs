// Shared by the editor's browser tests: the server started on a free loopback port, the mesh
// staged into a fresh root, the files' vertex lines, and the chromium that playwright-core drives.
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import path from 'node:path';
import zlib from 'node:zlib';

export const CHROMIUM = '/usr/bin/chromium';
export const CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--enable-unsafe-swiftshader'];

export class Failure extends Error {}

export function fail(msg) {
  throw new Failure(msg);
}

export function check(cond, msg) {
  if (!cond) fail(msg);
}

export const SKIP = 77;

/** playwright-core's chromium launcher, or null after printing why test `name` is skipped
 *  (Debian's chromium or web/node_modules/playwright-core missing). */
export async function loadChromium(name) {
  if (!fs.existsSync(CHROMIUM)) {
    console.log(`${name}: skipped: ${CHROMIUM} is missing (apt-get install chromium)`);
    return null;
  }
  try {
    return (await import('playwright-core')).chromium;
  } catch {
    console.log(`${name}: skipped: playwright-core is missing (npm ci in web/)`);
    return null;
  }
}

/** The exit code of main(): its own (0 pass, SKIP), or 1 with one FAIL line when it throws. */
export async function testExitCode(name, main) {
  try {
    return await main();
  } catch (e) {
    const msg = e instanceof Failure ? e.message : `${e && e.stack ? e.stack.split('\n').slice(0, 2).join(' ') : e}`;
    console.log(`${name}: FAIL: ${msg.split('\n')[0]}`);
    return 1;
  }
}

/** Copies the mesh (and an OBJ's .mtl files and their maps) into dir; returns its name there. */
export function stageMesh(srcRoot, name, dir) {
  const src = path.resolve(srcRoot, name);
  check(fs.existsSync(src), `mesh ${src} does not exist`);
  fs.mkdirSync(dir, { recursive: true });
  const base = path.basename(name);
  fs.copyFileSync(src, path.join(dir, base));
  if (/\.obj$/i.test(base)) {
    const srcDir = path.dirname(src);
    for (const line of fs.readFileSync(src, 'utf8').split('\n')) {
      const m = line.match(/^\s*mtllib\s+(.+?)\s*$/);
      if (!m) continue;
      const mtl = m[1];
      if (!fs.existsSync(path.join(srcDir, mtl))) continue;
      fs.mkdirSync(path.dirname(path.join(dir, mtl)), { recursive: true });
      fs.copyFileSync(path.join(srcDir, mtl), path.join(dir, mtl));
      for (const ml of fs.readFileSync(path.join(srcDir, mtl), 'utf8').split('\n')) {
        const mm = ml.match(/^\s*(map_\w+|bump|disp|norm)\s+(.+?)\s*$/i);
        if (!mm) continue;
        const tex = mm[2].split(/\s+/).pop();
        const from = path.join(srcDir, path.dirname(mtl), tex);
        if (!fs.existsSync(from)) continue;
        const to = path.join(dir, path.dirname(mtl), tex);
        fs.mkdirSync(path.dirname(to), { recursive: true });
        fs.copyFileSync(from, to);
      }
    }
  }
  return base;
}

/** The vertex lines of an OFF or OBJ file, as written. */
export function vertexLines(file) {
  const lines = fs.readFileSync(file, 'utf8').split(/\r?\n/);
  if (/\.obj$/i.test(file)) return lines.filter((l) => /^v\s/.test(l));
  if (/\.off$/i.test(file)) {
    const body = [];
    for (const l of lines) {
      const t = l.replace(/#.*/, '').trim();
      if (t) body.push(l);
    }
    let i = 0;
    let head = body[i++].trim();
    let counts;
    const tail = head.replace(/^[A-Z]*OFF/, '').trim();
    if (tail) counts = tail.split(/\s+/); else counts = body[i++].trim().split(/\s+/);
    const V = Number(counts[0]);
    return body.slice(i, i + V);
  }
  fail(`vertex lines: unsupported format ${file}`);
}

/** Rest positions as doubles, parsed as the C++ reader does (correctly rounded decimals). */
export function restPositions(file) {
  const lines = vertexLines(file);
  const out = new Float64Array(lines.length * 3);
  lines.forEach((l, v) => {
    const t = l.trim().split(/\s+/);
    const o = /\.obj$/i.test(file) ? 1 : 0;
    for (let k = 0; k < 3; k++) out[3 * v + k] = Number(t[o + k]);
  });
  return out;
}

export function freePort() {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.unref();
    s.on('error', reject);
    s.listen(0, '127.0.0.1', () => {
      const { port } = s.address();
      s.close(() => resolve(port));
    });
  });
}

export async function startServer(args, root, cleanups) {
  const port = await freePort();
  const argv = ['serve', '--root', root, '--host', '127.0.0.1', '--port', String(port)];
  if (args.webDir) argv.push('--web-dir', args.webDir);
  const child = spawn(args.binary, argv, { stdio: ['ignore', 'pipe', 'pipe'] });
  let output = '';
  const exited = new Promise((resolve) => child.on('exit', (code, sig) => resolve({ code, sig })));
  cleanups.push(async () => {
    if (child.exitCode == null && child.signalCode == null) {
      child.kill('SIGTERM');
      const t = setTimeout(() => child.kill('SIGKILL'), 5000);
      await exited;
      clearTimeout(t);
    }
  });
  const url = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Failure(`serve printed no URL in 30 s: ${output.trim().split('\n').pop() || '(nothing)'}`)), 30000);
    const onData = (d) => {
      output += d.toString();
      const m = output.match(/https?:\/\/(?:127\.0\.0\.1|localhost|\[::1\]):\d+\/?/);
      if (m) { clearTimeout(timer); resolve(m[0].endsWith('/') ? m[0] : `${m[0]}/`); }
    };
    child.stdout.on('data', onData);
    child.stderr.on('data', onData);
    exited.then(({ code, sig }) => {
      clearTimeout(timer);
      reject(new Failure(`serve exited (${code ?? sig}) before printing its URL: ${output.trim().split('\n').pop() || '(nothing)'}`));
    });
  });
  return { url, child, output: () => output };
}

export async function api(url, init) {
  const res = await fetch(url, init);
  if (!res.ok) {
    let msg = `${res.status}`;
    try { msg += ` ${(await res.json()).error}`; } catch { /* not JSON */ }
    fail(`${init && init.method || 'GET'} ${new URL(url).pathname}: ${msg}`);
  }
  return res;
}

// PNG (Playwright's screenshots: 8-bit RGB or RGBA, not interlaced)

export function decodePng(buf) {
  check(buf.readUInt32BE(0) === 0x89504e47, 'screenshot is not a PNG');
  let o = 8, w = 0, h = 0, ct = 0, depth = 0, interlace = 0;
  const idat = [];
  while (o < buf.length) {
    const len = buf.readUInt32BE(o), type = buf.toString('ascii', o + 4, o + 8);
    const data = buf.subarray(o + 8, o + 8 + len);
    if (type === 'IHDR') { w = data.readUInt32BE(0); h = data.readUInt32BE(4); depth = data[8]; ct = data[9]; interlace = data[12]; }
    else if (type === 'IDAT') idat.push(data);
    else if (type === 'IEND') break;
    o += 12 + len;
  }
  check(depth === 8 && (ct === 2 || ct === 6) && !interlace, `unsupported PNG (depth ${depth}, colour type ${ct})`);
  const bpp = ct === 6 ? 4 : 3, stride = w * bpp;
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const px = new Uint8Array(w * h * bpp);
  for (let y = 0; y < h; y++) {
    const f = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const cur = px.subarray(y * stride, (y + 1) * stride);
    const prev = y ? px.subarray((y - 1) * stride, y * stride) : null;
    for (let x = 0; x < stride; x++) {
      const a = x >= bpp ? cur[x - bpp] : 0, b = prev ? prev[x] : 0, c = prev && x >= bpp ? prev[x - bpp] : 0;
      let v = line[x];
      if (f === 1) v += a;
      else if (f === 2) v += b;
      else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) {
        const p = a + b - c, pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
        v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      cur[x] = v & 255;
    }
  }
  return { w, h, bpp, px };
}

export function countNonBackground(img, bg, tol = 12) {
  let n = 0;
  for (let i = 0; i < img.w * img.h; i++) {
    const o = i * img.bpp;
    if (Math.abs(img.px[o] - bg[0]) > tol || Math.abs(img.px[o + 1] - bg[1]) > tol || Math.abs(img.px[o + 2] - bg[2]) > tol) n++;
  }
  return n;
}
