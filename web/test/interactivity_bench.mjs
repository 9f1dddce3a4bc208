#!/usr/bin/env node
// The editor's interactivity figures (issue 15, "Interactivity target"), measured in the page
// as a user meets them, with the CLI's geometry-only iteration rate on the same mesh beside:
//
//   node web/test/interactivity_bench.mjs --binary build/app/dragd3d --root data/cgal/meshes \
//        --out OUT [--mesh ChineseDragon-10kv.off] [--drags 8] [--cli-iterations 300] [--web-dir web]
//
// 1. Run → the first progress line under 1 % of the diagonal (target: < 3 s);
// 2. a target change (the page's POST /targets) → the first streamed frame of an iteration that
//    has it (target: < 100 ms), over every post of a few gizmo drags at ~60 mouse events/s;
// 3. frames per second received while dragging (target: >= 20).
// The CLI's rate: `dragd3d edit` on the exported spec (same mesh, handle, region), its log's ms.
// Writes OUT/interactivity.json and prints one line per figure. Exit 0 (figures printed), 1 on
// an error, 77 when chromium or playwright-core is missing.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { CHROMIUM, CHROMIUM_ARGS, Failure, fail, check, stageMesh, startServer, api } from './support.mjs';

const cleanups = [];
const T0 = Date.now();
const log = (m) => console.log(`interactivity: ${m}`);
const phase = (m) => { if (process.env.BENCH_VERBOSE) log(`[${((Date.now() - T0) / 1000).toFixed(1)} s] ${m}`); };

function parseArgs(argv) {
  const a = { binary: null, root: null, out: null, mesh: 'ChineseDragon-10kv.off', webDir: null, drags: 8, cliIterations: 300 };
  for (let i = 0; i < argv.length; i++) {
    const k = argv[i], v = () => argv[++i];
    if (k === '--binary') a.binary = path.resolve(v());
    else if (k === '--root') a.root = path.resolve(v());
    else if (k === '--out') a.out = path.resolve(v());
    else if (k === '--mesh') a.mesh = v();
    else if (k === '--web-dir') a.webDir = path.resolve(v());
    else if (k === '--drags') a.drags = Number(v());
    else if (k === '--cli-iterations') a.cliIterations = Number(v());
    else fail(`unknown argument ${k}`);
  }
  if (!a.binary || !a.root || !a.out) fail('--binary, --root and --out are required');
  return a;
}

/** Reads a job's event stream in Node, recording when each frame arrives (epoch ms). */
async function readFrames(url, sink, signal) {
  try {
    const res = await fetch(url, { signal });
    const reader = res.body.getReader();
    const dec = new TextDecoder();
    let buf = '';
    for (;;) {
      const { value, done } = await reader.read();
      if (done) return;
      buf += dec.decode(value, { stream: true });
      let i;
      while ((i = buf.indexOf('\n\n')) >= 0) {
        const block = buf.slice(0, i);
        buf = buf.slice(i + 2);
        if (!/^event: ?frame\s*$/m.test(block)) continue;
        const m = /"iteration"\s*:\s*(\d+)/.exec(block.slice(0, 200));
        sink.push({ t: Date.now(), iteration: m ? Number(m[1]) : -1 });
      }
    }
  } catch { /* aborted */ }
}

const latencies = (posts, frames, origin) => {
  const out = [];
  for (const p of posts) {
    const t = p.t + origin;
    const f = frames.find((fr) => fr.t >= t && fr.iteration > p.iteration);
    if (f) out.push(f.t - t);
  }
  return out;
};

const stats = (xs) => ({ median: quantile(xs, 0.5), p90: quantile(xs, 0.9), max: xs.length ? Math.max(...xs) : null, n: xs.length });

const quantile = (xs, q) => {
  if (!xs.length) return null;
  const s = xs.slice().sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.floor(q * (s.length - 1) + 0.5))];
};

async function main() {
  const args = parseArgs(process.argv.slice(2));
  if (!fs.existsSync(CHROMIUM)) { log(`skipped: no ${CHROMIUM}`); return 77; }
  let chromium;
  try { ({ chromium } = await import('playwright-core')); } catch { log('skipped: no playwright-core'); return 77; }
  fs.mkdirSync(args.out, { recursive: true });
  const root = path.join(args.out, 'bench-root');
  fs.rmSync(root, { recursive: true, force: true });
  const mesh = stageMesh(args.root, args.mesh, root);
  const server = await startServer(args, root, cleanups);
  const browser = await chromium.launch({ executablePath: CHROMIUM, args: CHROMIUM_ARGS });
  cleanups.unshift(() => browser.close());
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 }, deviceScaleFactor: 1, acceptDownloads: true });
  page.on('crash', () => log('the page crashed'));
  page.on('pageerror', (e) => log(`page error: ${String(e.message).split('\n')[0]}`));
  const ed = (e) => page.evaluate(`window.dragd3dEditor.${e}`);
  const until = (what, fn, arg, timeout = 30000) => page.waitForFunction(fn, arg, { timeout, polling: 20 })
    .catch(() => fail(`timed out waiting for ${what}`));

  await page.goto(server.url);
  await until('the mesh list', (m) => window.dragd3dEditor && [...document.querySelectorAll('#mesh-select option')].some((o) => o.value === m), mesh);
  await page.selectOption('#mesh-select', mesh);
  await until('the mesh', () => window.dragd3dEditor.ready, null, 60000);
  const F = await ed('faceCount');
  const diag = await ed('diagonal');
  const meshInfo = await (await api(`${server.url}api/mesh?path=${encodeURIComponent(mesh)}`)).json();
  const centre = [0, 1, 2].map((k) => (meshInfo.bbox_min[k] + meshInfo.bbox_max[k]) / 2);
  const c = await ed(`project(${JSON.stringify(centre)})`);
  for (let i = 0; i < 40 && (await ed('handles.length')) === 0; i++) {
    await page.mouse.click(c.x + 12 * i * Math.cos(2.4 * i), c.y + 12 * i * Math.sin(2.4 * i));
  }
  check((await ed('handles.length')) === 1, 'no click placed a handle');
  const h = (await ed('handles'))[0];
  const hp = await ed(`project(${JSON.stringify(h.target)})`);

  phase('handle placed');
  // Region: a sphere of 0.2 × diagonal round the handle.
  await page.keyboard.press('o');
  await page.fill('#sphere-radius', String(0.2 * diag));
  await page.mouse.click(hp.x, hp.y);
  await page.keyboard.press('h');
  const roiFaces = (await ed('regionFaces')).length;
  check(roiFaces > 0 && roiFaces < F, `the sphere selected ${roiFaces} of ${F} faces`);

  const drag = async (dx, dy, steps = 10, ms = 16) => {
    const t = (await ed('handles'))[0].target;
    const p = await ed(`project(${JSON.stringify(t)})`);
    await page.mouse.move(p.x, p.y);
    await page.mouse.down();
    for (let i = 1; i <= steps; i++) {
      await page.mouse.move(p.x + dx * i / steps, p.y + dy * i / steps);
      await page.waitForTimeout(ms);
    }
    await page.mouse.up();
  };
  await drag(0, -50, 5, 0);
  const moved = (await ed('handles'))[0].target;
  const offsetPct = 100 * Math.hypot(...moved.map((x, k) => x - h.target[k])) / diag;

  phase('region and first drag done');
  // Export the spec now (same mesh, handle, region) for the CLI's rate.
  const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#export-btn')]);
  const exported = path.join(root, dl.suggestedFilename());
  await dl.saveAs(exported);

  phase('exported');
  // 1. Run → under 1 % of the diagonal.
  await page.selectOption('#prior', 'none');
  await page.fill('#iterations', '100000');
  await page.click('#run-btn');
  await until('convergence under 1 %', () => window.dragd3dEditor.progressLog.some((p) => p.max_handle_error_pct < 1), null, 60000);
  const run = (await ed('runLog'))[0];
  const conv = (await ed('progressLog')).find((p) => p.max_handle_error_pct < 1);
  const firstFrame = (await ed('frameLog'))[0];
  const runToConverged = conv.t - run.t;
  // The same job's stream, read in Node too: the server's own rate, whatever the page's renders cost.
  const streamFrames = [];
  const abort = new AbortController();
  const streaming = readFrames(`${server.url}api/jobs/${run.id}/events`, streamFrames, abort.signal);
  await page.waitForTimeout(500);

  phase('converged');
  // 2, 3. Gizmo drags while it runs.
  const t0 = await ed('now');
  const postsBefore = (await ed('targetLog')).length;
  for (let i = 0; i < args.drags; i++) {
    await drag(i % 2 ? -30 : 30, i % 2 ? 10 : -10, 20, 16);
    phase(`drag ${i}`);
  }
  await until('the last target post', () => !window.dragd3dEditor.targetsPending);
  await page.waitForTimeout(300);
  const t1 = await ed('now');
  const frames = await ed('frameLog');
  const posts = (await ed('targetLog')).slice(postsBefore);
  const origin = await ed('timeOrigin');
  const pageLat = latencies(posts, frames, 0);
  const streamLat = latencies(posts, streamFrames, origin);
  const fps = frames.filter((f) => f.t >= t0 && f.t <= t1).length / ((t1 - t0) / 1000);
  const streamFps = streamFrames.filter((f) => f.t >= t0 + origin && f.t <= t1 + origin).length / ((t1 - t0) / 1000);
  abort.abort();
  await streaming;
  const prog = (await ed('progressLog')).filter((p) => p.id === run.id);
  const serverRate = (prog[prog.length - 1].iteration - prog[0].iteration) / ((prog[prog.length - 1].t - prog[0].t) / 1000);
  await page.click('#stop-btn');
  await until('the stop', () => ['stopped', 'done', 'failed'].includes(window.dragd3dEditor.jobStatus));

  phase('drags done');
  // The CLI on the same mesh, handle and region.
  const cliOut = path.join(args.out, 'bench-cli');
  fs.rmSync(cliOut, { recursive: true, force: true });
  let cli = { error: null, ms: null, iterations: 0, wall: null };
  try {
    const cliStart = Date.now();
    const r = spawnSync(args.binary, ['edit', exported, '--prior', 'none', '--iterations', String(args.cliIterations),
      '--out', cliOut, '--no-renders', '--quiet'], { encoding: 'utf8', timeout: 600000 });
    cli.wall = (Date.now() - cliStart) / 1000;
    check(r.status === 0, `dragd3d edit exited ${r.status}: ${(r.stderr || '').trim().split('\n').pop()}`);
    const lines = fs.readFileSync(path.join(cliOut, 'log.jsonl'), 'utf8').trim().split('\n').map((l) => JSON.parse(l)).filter((l) => !l.final);
    cli.ms = lines.reduce((sum, l) => sum + l.ms, 0) / lines.length;
    cli.iterations = lines.length;
  } catch (e) {
    cli.error = String(e.message).split('\n')[0];
  }
  const result = {
    mesh, faces: F, region_faces: roiFaces, target_offset_pct: offsetPct,
    run_to_under_1pct_ms: runToConverged, run_to_first_frame_ms: firstFrame ? firstFrame.t - run.t : null,
    target_posts: posts.length,
    page_latency_ms: stats(pageLat), stream_latency_ms: stats(streamLat),
    page_frames_per_s_while_dragging: fps, stream_frames_per_s_while_dragging: streamFps,
    server_iterations_per_s: serverRate,
    cli_iterations_per_s: cli.ms ? 1000 / cli.ms : null, cli_ms_per_iteration: cli.ms, cli_wall_s: cli.wall, cli_iterations: cli.iterations, cli_error: cli.error,
  };
  fs.writeFileSync(path.join(args.out, 'interactivity.json'), JSON.stringify(result, null, 2) + '\n');
  const ok = (b) => (b ? 'meets the target' : 'MISSES the target');
  log(`${mesh}: ${F} faces, region ${roiFaces} faces, target moved ${offsetPct.toFixed(2)} % of the diagonal`);
  log(`Run -> handle error < 1 %: ${runToConverged.toFixed(0)} ms (target < 3000 ms: ${ok(runToConverged < 3000)})`);
  const lat = (name, st) => log(`target change -> first ${name} frame with it: median ${st.median?.toFixed(1)} ms, p90 ${st.p90?.toFixed(1)} ms, max ${st.max?.toFixed(1)} ms over ${st.n} posts (target < 100 ms: ${ok(st.max != null && st.max < 100)})`);
  lat('streamed (read in Node)', result.stream_latency_ms);
  lat('page', result.page_latency_ms);
  log(`frames while dragging: stream ${streamFps.toFixed(1)} /s, page ${fps.toFixed(1)} /s (target >= 20: ${ok(streamFps >= 20)})`);
  log(`iterations/s: server job ${serverRate.toFixed(1)}, CLI ` + (cli.ms ? `${(1000 / cli.ms).toFixed(1)} (${cli.iterations} iterations, ${cli.ms.toFixed(2)} ms each)` : `failed: ${cli.error}`));
  return cli.error ? 1 : 0;
}

let code;
try {
  code = await main();
} catch (e) {
  console.log(`interactivity: FAIL: ${(e instanceof Failure ? e.message : String(e && e.stack || e)).split('\n')[0]}`);
  code = 1;
}
for (const f of cleanups) await f().catch(() => {});
process.exit(code);
