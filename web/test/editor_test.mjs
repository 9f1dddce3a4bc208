#!/usr/bin/env node
// The editor end to end (issue 15, "Done when", first bullet), in Debian's chromium driven by
// playwright-core:
//
//   node web/test/editor_test.mjs --binary build/app/dragd3d --root data/cgal/meshes --out OUT
//        [--mesh elephant.off]... [--no-chair] [--web-dir web] [--timeout 800]
//
// For each --mesh (default elephant.off; a name under --root or a path), and the chair case
// when ../shared/cases/chair exists beside the checkout (unless --no-chair): copies it (with an
// OBJ's materials and textures) into OUT/root, starts `dragd3d serve --root OUT/root` on a free
// loopback port, opens the page, clicks the surface to place a handle, drags its target with
// the gizmo (real mouse events), paints a region round it with the brush, runs a geometry-only
// edit, drags the target again while it runs and checks that the same job follows (same id,
// iterations growing, the new targets in GET /api/jobs/ID), stops, checks through the API that
// the handle reached its target within 1 % of the diagonal and that no vertex outside the
// painted faces moved (bit-equal doubles), saves, replays the saved spec with `dragd3d edit`
// and compares the vertex lines byte for byte, and screenshots the page (OUT/editor.png for
// the first mesh, OUT/editor-NAME.png for the others) with a pixel test against the rest pose.
//
// Exit: 0 pass, 1 fail (one line: the reason), 77 skipped (no /usr/bin/chromium or no
// web/node_modules/playwright-core).
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import {
  CHROMIUM, CHROMIUM_ARGS, fail, check, stageMesh, vertexLines, restPositions, startServer, api,
  decodePng, countNonBackground, SKIP, loadChromium, testExitCode,
} from './support.mjs';
import { parseArgs as parseBrowserArgs } from './page.mjs';

const ITERATIONS = 500000; // ends by the Stop button, not by itself

// ---------------------------------------------------------------------------------------------
// Arguments

function parseArgs(argv) {
  const a = parseBrowserArgs(argv, { meshes: [], timeout: 800, chair: true }, (k, v, o) => {
    if (k === '--mesh') o.meshes.push(v());
    else if (k === '--no-chair') o.chair = false;
    else if (k === '--help' || k === '-h') {
      console.log('usage: editor_test.mjs --binary DRAGD3D --root DIR --out DIR [--mesh NAME]... [--no-chair] [--web-dir DIR] [--timeout S]');
      process.exit(0);
    } else return false;
    return true;
  });
  if (!a.meshes.length) a.meshes.push('elephant.off');
  // The chair case, when the checkout has ../shared beside it.
  const chair = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../../shared/cases/chair/mesh.obj');
  if (a.chair && fs.existsSync(chair)) a.meshes.push(chair);
  return a;
}

const cleanups = [];
const T0 = Date.now();
function log(msg) {
  console.log(`editor_test: [${((Date.now() - T0) / 1000).toFixed(0)} s] ${msg}`);
}

function countDifferent(a, b, tol = 24) {
  check(a.w === b.w && a.h === b.h, 'screenshots differ in size');
  let n = 0;
  for (let i = 0; i < a.w * a.h; i++) {
    const oa = i * a.bpp, ob = i * b.bpp;
    if (Math.abs(a.px[oa] - b.px[ob]) + Math.abs(a.px[oa + 1] - b.px[ob + 1]) + Math.abs(a.px[oa + 2] - b.px[ob + 2]) > tol) n++;
  }
  return n;
}

// ---------------------------------------------------------------------------------------------
// One mesh, end to end

async function editOne(args, browser, meshName, index) {
  // A case's mesh (cases/chair/mesh.obj) is named after its folder.
  let stem = path.basename(meshName).replace(/\.[^.]+$/, '');
  if (stem === 'mesh') stem = path.basename(path.dirname(path.resolve(args.root, meshName)));
  const root = path.join(args.out, index ? `root-${stem}` : 'root');
  fs.rmSync(root, { recursive: true, force: true });
  const mesh = stageMesh(args.root, meshName, root);
  const server = await startServer(args, root, cleanups);
  const base = server.url;
  log(`${mesh}: server at ${base}`);

  const page = await browser.newPage({ viewport: { width: 1280, height: 800 }, deviceScaleFactor: 1 });
  const pageErrors = [];
  page.on('pageerror', (e) => pageErrors.push(String(e.message || e).split('\n')[0]));
  const ed = (expr) => page.evaluate(`window.dragd3dEditor.${expr}`);
  const until = async (what, fn, arg, timeout = 30000) => {
    try {
      await page.waitForFunction(fn, arg, { timeout, polling: 50 });
    } catch (e) {
      const err = await page.evaluate(() => window.dragd3dEditor && window.dragd3dEditor.lastError).catch(() => null);
      fail(`${mesh}: timed out waiting for ${what}` + (err ? ` (page: ${err})` : '') +
        (pageErrors.length ? ` (page error: ${pageErrors[0]})` : ''));
    }
  };
  const idle = () => until('the page to render', () => window.dragd3dEditor.renderIdle, null, 10000);

  await page.goto(base);
  await until('the editor', () => !!window.dragd3dEditor, null, 20000);
  await until('the mesh list', (m) => [...document.querySelectorAll('#mesh-select option')].some((o) => o.value === m), mesh);
  await page.selectOption('#mesh-select', mesh);
  await until('the mesh to load', (m) => window.dragd3dEditor.ready && window.dragd3dEditor.meshPath === m, mesh, 60000);
  const info = await page.evaluate(() => ({ V: window.dragd3dEditor.vertexCount, F: window.dragd3dEditor.faceCount, diag: window.dragd3dEditor.diagonal }));
  const meshInfo = await (await api(`${base}api/mesh?path=${encodeURIComponent(mesh)}`)).json();
  const [bmin, bmax] = [meshInfo.bbox_min, meshInfo.bbox_max];
  const centre = [0, 1, 2].map((k) => (bmin[k] + bmax[k]) / 2);

  // 1. Click the surface: the bounding box centre's pixel, else points spiralling out from it.
  const c = await ed(`project(${JSON.stringify(centre)})`);
  let placed = false;
  for (let i = 0; i < 40 && !placed; i++) {
    const r = 12 * i, a = 2.4 * i;
    await page.mouse.click(c.x + r * Math.cos(a), c.y + r * Math.sin(a));
    placed = await ed('handles.length') === 1;
  }
  check(placed, `${mesh}: no click on the surface placed a handle`);
  const h0 = (await ed('handles'))[0];
  log(`${mesh}: handle on face ${h0.face}, barycentric ${h0.barycentric.map((x) => x.toFixed(3)).join(' ')}`);
  await idle();

  // 2. Drag its target with the gizmo: press on the gizmo's centre (the target), move, release.
  const drag = async (dx, dy) => {
    const before = (await ed('handles'))[0].target;
    const p = await ed(`project(${JSON.stringify(before)})`);
    await page.mouse.move(p.x, p.y);
    await page.mouse.down();
    for (let i = 1; i <= 12; i++) await page.mouse.move(p.x + dx * i / 12, p.y + dy * i / 12);
    await page.mouse.up();
    const after = (await ed('handles'))[0].target;
    const moved = Math.hypot(after[0] - before[0], after[1] - before[1], after[2] - before[2]);
    check(await ed('handles.length') === 1, `${mesh}: the gizmo drag added a handle instead of moving the target`);
    check(moved > 0.01 * info.diag, `${mesh}: the gizmo drag moved the target by ${moved} (< 1 % of the diagonal ${info.diag})`);
    return after;
  };
  let target = await drag(0, -40);
  const point = (await ed(`project(${JSON.stringify(h0.target)})`));

  // 3. Paint a region round the handle: the brush, radius 40·1.25⁴ ≈ 98 px, one stroke.
  await page.click('#tools label:has(input[value=brush])');
  for (let i = 0; i < 4; i++) await page.keyboard.press(']');
  await page.mouse.move(point.x - 80, point.y + 10);
  await page.mouse.down();
  for (let i = 1; i <= 16; i++) await page.mouse.move(point.x - 80 + 160 * i / 16, point.y + 10 - 40 * i / 16);
  await page.mouse.up();
  // The brush paints the faces it sees; grow the region by two rings (Ctrl++) so it also holds
  // the faces just behind them (a thin part such as a chair's seat moves as a whole).
  const painted = (await ed('regionFaces')).length;
  for (let i = 0; i < 2; i++) await page.keyboard.press('Control+NumpadAdd');
  await until('the region to grow', (n) => window.dragd3dEditor.regionFaces.length > n, painted);
  const region = await ed('regionFaces');
  check(region.length > 0, `${mesh}: the brush stroke painted nothing`);
  check(region.length < info.F, `${mesh}: the brush painted every face`);
  check(region.includes(h0.face), `${mesh}: the handle's face ${h0.face} is not in the painted region`);
  log(`${mesh}: painted ${painted} faces, ${region.length} of ${info.F} after growing by two rings`);
  await page.click('#tools label:has(input[value=handle])');

  // 4. Run a geometry-only edit.
  await page.selectOption('#prior', 'none');
  // Enough iterations that it still runs at the second drag (it is stopped once converged),
  // and a constant learning rate: the default decay (10× every 5000 iterations) freezes a long
  // run, so a target dragged after a few seconds at ~1000 iterations/s is never reached.
  await page.fill('#iterations', String(ITERATIONS));
  await page.click('summary:has-text("Optimiser")');
  await page.fill('#lr-decay', '0');
  await page.click('#run-btn');
  await until('the job to stream frames', () => window.dragd3dEditor.jobId && window.dragd3dEditor.framesReceived > 0 &&
    window.dragd3dEditor.iteration > 0, null, 60000);
  const jobId = await ed('jobId');
  const it1 = await ed('iteration');
  log(`${mesh}: job ${jobId} running, iteration ${it1}`);

  // 5. While it runs, drag the target again: the same job follows.
  const frames1 = await ed('framesReceived');
  target = await drag(30, 0);
  check(await ed('jobStatus') === 'running', `${mesh}: job ${jobId} was ${await ed('jobStatus')} before the second drag ended`);
  await until('the target update to be posted', () => !window.dragd3dEditor.targetsPending && window.dragd3dEditor.targetPosts > 0);
  const it2 = await ed('iteration');
  await until('iterations after the target change', (n) => window.dragd3dEditor.iteration > n + 20 ||
    ['done', 'stopped'].includes(window.dragd3dEditor.jobStatus), it2, 30000);
  check(await ed('jobId') === jobId, `${mesh}: the job changed from ${jobId} to ${await ed('jobId')} on a target drag`);
  check(await ed('jobsStarted') === 1, `${mesh}: a target drag started a new job`);
  check(await ed('framesReceived') > frames1, `${mesh}: no frame arrived after the target change`);
  const st = await (await api(`${base}api/jobs/${jobId}`)).json();
  check(Array.isArray(st.targets) && st.targets.length === 1, `${mesh}: GET /api/jobs/${jobId} has no targets`);
  const tdiff = Math.hypot(...st.targets[0].map((x, k) => x - target[k]));
  check(tdiff <= 1e-9 * info.diag, `${mesh}: the job's target ${JSON.stringify(st.targets[0])} is not the dragged ${JSON.stringify(target)}`);
  check(st.iteration > it1, `${mesh}: the iteration count did not grow (${it1} -> ${st.iteration})`);
  log(`${mesh}: the same job follows the new target (iteration ${it1} -> ${st.iteration})`);

  // Let it converge to the new target, then stop.
  // (The error settles where the user term balances the regulariser: a few tenths of a percent.)
  try {
    await page.waitForFunction(() => {
      const p = window.dragd3dEditor.lastProgress;
      return (p && p.max_handle_error_pct < 0.9) || ['done', 'stopped', 'failed'].includes(window.dragd3dEditor.jobStatus);
    }, null, { timeout: 120000, polling: 100 });
    const it = await ed('iteration');
    await page.waitForFunction((n) => window.dragd3dEditor.iteration > n + 1000 ||
      ['done', 'stopped', 'failed'].includes(window.dragd3dEditor.jobStatus), it, { timeout: 60000, polling: 100 });
  } catch {
    const p = await ed('lastProgress');
    fail(`${mesh}: the handle error is still ${p && p.max_handle_error_pct} % of the diagonal after 120 s (iteration ${p && p.iteration}, lr ${p && p.lr}, loss ${p && p.loss})`);
  }
  if (!['done', 'stopped', 'failed'].includes(await ed('jobStatus'))) await page.click('#stop-btn');
  await until('the job to stop', () => ['done', 'stopped', 'failed'].includes(window.dragd3dEditor.jobStatus), null, 30000);
  const fin = await (await api(`${base}api/jobs/${jobId}`)).json();
  check(['stopped', 'done'].includes(fin.status), `${mesh}: job ${jobId} ended ${fin.status}: ${fin.error}`);

  // 6. Through the API: the handle reached its target, nothing outside the region moved.
  const line = fin.summary || fin.last;
  check(line && Number.isFinite(line.max_handle_error_pct), `${mesh}: job ${jobId} has no max_handle_error_pct`);
  check(line.max_handle_error_pct < 1, `${mesh}: handle error ${line.max_handle_error_pct} % of the diagonal (>= 1 %)`);
  const V = new Float64Array(await (await api(`${base}api/jobs/${jobId}/vertices?format=f64`)).arrayBuffer());
  const rest = restPositions(path.join(root, mesh));
  check(V.length === rest.length && V.length === 3 * info.V, `${mesh}: vertices: ${V.length / 3} from the job, ${rest.length / 3} in the file, ${info.V} on the page`);
  const faces = new Uint32Array(Buffer.from(meshInfo.faces, 'base64').buffer.slice(0));
  const inRegion = new Uint8Array(info.V);
  for (const f of region) for (let k = 0; k < 3; k++) inRegion[faces[3 * f + k]] = 1;
  const Vb = new BigUint64Array(V.buffer), Rb = new BigUint64Array(rest.buffer);
  let movedOutside = 0, movedInside = 0, firstBad = -1;
  for (let v = 0; v < info.V; v++) {
    const same = Vb[3 * v] === Rb[3 * v] && Vb[3 * v + 1] === Rb[3 * v + 1] && Vb[3 * v + 2] === Rb[3 * v + 2];
    if (!inRegion[v] && !same) { movedOutside++; if (firstBad < 0) firstBad = v; }
    if (inRegion[v] && !same) movedInside++;
  }
  check(movedOutside === 0, `${mesh}: ${movedOutside} vertices outside the painted region moved (first: ${firstBad})`);
  check(movedInside > 0, `${mesh}: no vertex of the painted region moved`);
  const hp = [0, 1, 2].map((c) => h0.barycentric.reduce((s, w, k) => s + w * V[3 * faces[3 * h0.face + k] + c], 0));
  const herr = Math.hypot(...hp.map((x, k) => x - target[k])) / info.diag * 100;
  check(herr < 1, `${mesh}: the handle's point is ${herr} % of the diagonal from its target`);
  log(`${mesh}: handle error ${line.max_handle_error_pct.toFixed(4)} % (log), ${herr.toFixed(4)} % (vertices); ${movedInside} region vertices moved, none outside`);

  // 7. Save, and replay the saved spec with `dragd3d edit`.
  await page.click('#save-btn');
  await until('the save', () => !!window.dragd3dEditor.lastSaved, null, 30000);
  const saved = await ed('lastSaved');
  check(fs.existsSync(path.join(root, saved.mesh)) && fs.existsSync(path.join(root, saved.spec)), `${mesh}: saved files missing: ${saved.mesh}, ${saved.spec}`);
  const replay = path.join(args.out, `replay-${stem}`);
  fs.rmSync(replay, { recursive: true, force: true });
  const r = spawnSync(args.binary, ['edit', path.join(root, saved.spec), '--prior', 'none', '--out', replay, '--no-renders', '--quiet'],
    { encoding: 'utf8', timeout: 300000 });
  check(r.status === 0, `${mesh}: dragd3d edit ${saved.spec} exited ${r.status ?? r.signal}: ${(r.stderr || '').trim().split('\n').pop()}`);
  const ext = path.extname(mesh).toLowerCase();
  const outMesh = fs.readdirSync(replay).find((f) => path.extname(f).toLowerCase() === ext);
  check(outMesh, `${mesh}: dragd3d edit wrote no ${ext} into ${replay}`);
  const a = vertexLines(path.join(root, saved.mesh)), b = vertexLines(path.join(replay, outMesh));
  check(a.length === b.length, `${mesh}: the replay has ${b.length} vertex lines, the saved mesh ${a.length}`);
  const diff = a.findIndex((l, i) => l !== b[i]);
  check(diff < 0, `${mesh}: vertex ${diff} differs: saved "${a[diff]}", replayed "${b[diff]}"`);
  log(`${mesh}: saved ${saved.mesh} and ${saved.spec}; dragd3d edit reproduces its ${a.length} vertex lines byte for byte`);

  // The ARAP result beside (not part of the test's verdict: a note when it does not come).
  await page.click('#arap-btn');
  try {
    await page.waitForFunction(() => window.dragd3dEditor.arapShown || ['failed'].includes(window.dragd3dEditor.arapStatus),
      null, { timeout: 60000, polling: 100 });
    if (await ed('arapShown')) log(`${mesh}: ARAP result shown beside`);
    else log(`${mesh}: note: the ARAP job failed (${await ed('lastError')})`);
  } catch {
    log(`${mesh}: note: no ARAP result within 60 s`);
  }

  // 8. Screenshot, and the pixel test against the rest pose (same camera, same overlays). The
  // keys go to the view once the mouse is over it (the ARAP button had the focus).
  const box = await page.locator('#gl').boundingBox();
  await page.mouse.move(box.x + 20, box.y + 20);
  await page.keyboard.press('f');
  await idle();
  const shot = path.join(args.out, index ? `editor-${stem}.png` : 'editor.png');
  await page.screenshot({ path: shot });
  const bg = await ed('background');
  const after = decodePng(await page.locator('#gl').screenshot());
  await page.keyboard.press('v');
  await until('the rest pose', () => window.dragd3dEditor.showingRest, null, 5000);
  await idle();
  const before = decodePng(await page.locator('#gl').screenshot());
  await page.keyboard.press('v');
  const total = after.w * after.h;
  const visible = countNonBackground(after, bg);
  const changed = countDifferent(after, before);
  check(visible > 0.02 * total, `${mesh}: the screenshot shows almost nothing (${visible} of ${total} pixels off the background)`);
  check(changed > 0.0005 * total, `${mesh}: the deformed mesh looks like the rest pose (${changed} of ${total} pixels differ)`);
  log(`${mesh}: ${shot}: ${(100 * visible / total).toFixed(1)} % of the view is mesh, ${changed} pixels differ from the rest pose`);

  check(pageErrors.length === 0, `${mesh}: page error: ${pageErrors[0]}`);
  await page.close();
}

// ---------------------------------------------------------------------------------------------

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const chromium = await loadChromium('editor_test');
  if (!chromium) return SKIP;
  check(fs.existsSync(args.binary), `no binary ${args.binary}`);
  fs.mkdirSync(args.out, { recursive: true });
  const timer = setTimeout(() => {
    console.log(`editor_test: FAIL: took longer than ${args.timeout} s`);
    Promise.all(cleanups.map((f) => f().catch(() => {}))).finally(() => process.exit(1));
  }, args.timeout * 1000);
  const browser = await chromium.launch({ executablePath: CHROMIUM, args: CHROMIUM_ARGS });
  cleanups.unshift(() => browser.close());
  for (let i = 0; i < args.meshes.length; i++) await editOne(args, browser, args.meshes[i], i);
  clearTimeout(timer);
  log(`pass (${args.meshes.join(', ')})`);
  return 0;
}

const code = await testExitCode('editor_test', main);
for (const f of cleanups) await f().catch(() => {});
process.exit(code);
