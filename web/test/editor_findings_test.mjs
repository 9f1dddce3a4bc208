#!/usr/bin/env node
// The browser editor's findings of issue 37, one case per row, in Debian's chromium driven by
// playwright-core with real mouse and key events, on CGAL's elephant (a textured mesh the test
// writes itself for the texture row):
//
//   node web/test/editor_findings_test.mjs --binary build/app/dragd3d --root data/cgal/meshes --out OUT
//        [--only r01,r05] [--web-dir web] [--timeout 900]
//
// Exit: 0 pass, 1 fail, 77 skipped (no /usr/bin/chromium or no web/node_modules/playwright-core).
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';
import { fail, check, decodePng, stageMesh } from './support.mjs';
import {
  MESH, openPage, load, viewCentre, placeHandle, meshInfo, dragTarget, setIterations, clickRun, waitEnded, runEdit,
  runCases,
} from './page.mjs';

const CASES = {};

const text = (P, sel) => P.page.textContent(sel).then((t) => t || '');

/** A handle placed on the surface beside handle `i`'s point (inside its starting region). */
async function placeBeside(P, i) {
  const h = (await P.ed('handles'))[i];
  const p = await P.ed(`project(${JSON.stringify(h.target)})`);
  return placeHandle(P, { x: p.x + 18, y: p.y + 6 });
}

/** A handle placed on the surface near the rest vertex farthest from handle 0's point. */
async function placeFar(P, url) {
  const M = await meshInfo(url);
  const h = (await P.ed('handles'))[0];
  let best = 0, bd = -1;
  for (let v = 0; v < M.V.length / 3; v++) {
    const d = Math.hypot(M.V[3 * v] - h.target[0], M.V[3 * v + 1] - h.target[1], M.V[3 * v + 2] - h.target[2]);
    if (d > bd) { bd = d; best = v; }
  }
  const p = await P.ed(`project(${JSON.stringify([M.V[3 * best], M.V[3 * best + 1], M.V[3 * best + 2]])})`);
  return placeHandle(P, p);
}

/** A long job, running: the edit keeps going until it is stopped. */
async function runLong(P) {
  const id = await runEdit(P, 500000, { lrDecay: 0, wait: false });
  await P.until('the job to run', () => window.dragd3dEditor.jobStatus === 'running' && window.dragd3dEditor.iteration > 0, null, 60000);
  return id;
}

CASES.r01_typed_target_kept = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  await placeBeside(P, 0);
  check(await P.ed('selectedHandle') === 1, 'the second handle is not the selected one');
  // Click into handle #0's x field (it becomes the selected handle), type 0.3, Enter.
  const field = '#handle-list .h:nth-child(1) input >> nth=0';
  await P.page.click(field);
  await P.page.keyboard.press('Control+A');
  await P.page.keyboard.type('0.3');
  await P.page.keyboard.press('Enter');
  await P.page.waitForTimeout(1500);
  const t = (await P.ed('handles'))[0].target;
  check(t[0] === 0.3, `handle #0's target x is ${t[0]} after typing 0.3 and Enter`);
  check(await P.ed('jobsStarted') === 0, `Enter in the field started ${await P.ed('jobsStarted')} job(s)`);
  check(await P.ed('selectedHandle') === 0, 'the clicked field did not select its handle');
  return `target x = ${t[0]}, no job started`;
};

CASES.r02_replaced_job_state = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  // The ended job's result arrives late (a slow link): the job that replaced it is current by then.
  await P.page.route('**/api/jobs/*/vertices*', async (route) => {
    await new Promise((r) => setTimeout(r, 2500));
    await route.continue().catch(() => {});
  });
  await load(P, ctx.url);
  await placeHandle(P);
  const old = await runLong(P);
  await placeBeside(P, 0);  // the handles changed: the job resumes as a new one
  await P.until('the resumed job', (o) => window.dragd3dEditor.jobId !== o && window.dragd3dEditor.jobStatus === 'running', old, 60000);
  const id = await P.ed('jobId');
  await P.page.waitForTimeout(4000);  // the old job's late result has come in
  const st = await text(P, '#status');
  const btn = await P.page.evaluate(() => ['run-btn', 'stop-btn', 'save-btn'].map((b) => document.getElementById(b).disabled));
  const hud = await text(P, '#hud');
  await P.page.click('#stop-btn').catch(() => {});
  check(!new RegExp(`job ${old} (stopped|done)`).test(st), `the status speaks of the replaced job: ${JSON.stringify(st)}`);
  check(btn[0] && !btn[1] && btn[2], `Run/Stop/Save disabled = ${btn} while job ${id} runs (want true,false,true)`);
  check(new RegExp(`job ${id} edit: running`).test(hud), `HUD: ${JSON.stringify(hud)}`);
  return `job ${old} → ${id}: status ${JSON.stringify(st.split('\n')[0])}, buttons ${btn}`;
};

CASES.r03_handles_in_two_regions = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  const region0 = (await P.ed('regionFaces')).length;
  const h1 = await placeFar(P, ctx.url);
  check(!(await P.ed('regionFaces')).includes(h1.face), 'the far handle landed in the first region: the case needs it outside');
  // Said at once, before any Run, with the offer to grow the region.
  await P.until('the outside warning', () => /outside the region/.test(document.getElementById('warnings').textContent), null, 5000);
  check(/outside the region/.test(await text(P, '#status')), `the status at placement: ${JSON.stringify(await text(P, '#status'))}`);
  check(await P.page.isVisible('#grow-to-handles'), 'no button offers to grow the region');
  check(await P.ed('jobsStarted') === 0, 'a job ran');
  await P.page.click('#grow-to-handles');
  await P.until('the region grown', (f) => window.dragd3dEditor.regionFaces.includes(f), h1.face, 5000);
  check(!(await P.page.isVisible('#grow-to-handles')), 'the grow button stays after growing');
  const region = (await P.ed('regionFaces')).length;
  // Both targets moved, one Run: one edit over the two painted areas.
  await dragTarget(P, 1, 0, -30);
  await P.page.click('#handle-list .h:nth-child(1) .name');
  await dragTarget(P, 0, 25, -10);
  await runEdit(P, 300, { timeout: 180000 });
  const st = await P.ed('jobStatus');
  check(st === 'done', `the two-region edit ended ${st}: ${await text(P, '#status')}`);
  const s = await P.ed('jobSummary');
  check(s && s.max_handle_error_pct < 5, `handle error ${s && s.max_handle_error_pct} % of the diagonal`);
  return `regions ${region0} → ${region} faces; edit done, handle error ${s.max_handle_error_pct.toFixed(3)} %`;
};

CASES.r04_unanchored_asks = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  await P.page.mouse.move((await viewCentre(P)).x, 100);
  await P.page.keyboard.press('Alt+X');
  await P.until('the region to clear', () => window.dragd3dEditor.regionFaces.length === 0, null, 5000);
  await dragTarget(P, 0, 20, -20);
  await setIterations(P, 100);
  await P.page.click('#run-btn');
  await P.page.waitForTimeout(1500);
  check(await P.ed('jobsStarted') === 0, 'Run went ahead with nothing holding the mesh');
  const st = await text(P, '#status');
  check(/nothing holds the mesh/.test(st) && /Run again/.test(st), `Run did not ask: ${JSON.stringify(st)}`);
  await clickRun(P);
  await waitEnded(P);
  return `asked (${JSON.stringify(st.split('\n').pop())}); the second Run ran job ${await P.ed('jobId')}`;
};

CASES.r05_server_frozen_or_gone = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  await runLong(P);
  const c = await viewCentre(P);
  // Frozen: the stream stays open and silent.
  ctx.server.child.kill('SIGSTOP');
  let frozenSeen;
  try {
    await P.until('the page to see the frozen server', () => window.dragd3dEditor.offline, null, 20000);
    frozenSeen = await text(P, '#status');
    const hud = await text(P, '#hud');
    check(!/: running/.test(hud), `the HUD says running while the server does not answer: ${JSON.stringify(hud)}`);
    await P.page.mouse.move(c.x, c.y);
    await P.page.keyboard.press('Enter');
    await P.page.waitForTimeout(300);
    const st = await text(P, '#status');
    check(!/a job is running/.test(st) && /unreachable|does not answer/.test(st), `Enter while it is down: ${JSON.stringify(st)}`);
  } finally {
    ctx.server.child.kill('SIGCONT');
  }
  await P.until('the page to see the server back', () => !window.dragd3dEditor.offline, null, 30000);
  await P.page.waitForTimeout(500);
  const back = await text(P, '#status');
  check(!/unreachable|does not answer/.test(back), `after the server is back the status says ${JSON.stringify(back)}`);
  // Gone: the same, and the HUD never says running.
  await ctx.server.kill();
  await P.until('the page to see the server gone', () => window.dragd3dEditor.offline, null, 20000);
  const hud = await text(P, '#hud');
  check(!/: running/.test(hud), `the HUD says running with the server gone: ${JSON.stringify(hud)}`);
  return `frozen: ${JSON.stringify(frozenSeen.split('\n')[0])}; back: ${JSON.stringify(back.split('\n')[0])}`;
};

CASES.r06_nan_mesh_and_failed_open = async (ctx) => {
  fs.writeFileSync(path.join(ctx.root, 'nanmesh.obj'), 'v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n');
  fs.writeFileSync(path.join(ctx.root, 'broken.off'), 'OFF\n3 1 0\n0 0 0\n1 0 0\n');
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url, 'nanmesh.obj');
  const st = await text(P, '#status');
  check(/NaN or infinite/.test(st), `the NaN vertex is not said at open: ${JSON.stringify(st)}`);
  await load(P, ctx.url);
  await P.page.selectOption('#mesh-select', 'broken.off');
  await P.until('the failed open', () => /broken\.off:/.test(document.getElementById('status').textContent), null, 20000);
  const menu = await P.page.inputValue('#mesh-select');
  check(menu === MESH, `after the failed open the Mesh menu shows ${JSON.stringify(menu)}, the view ${MESH}`);
  return `${JSON.stringify(st.split('\n').pop())}; menu back on ${menu}`;
};

CASES.r08_arap_on_another_region = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  await dragTarget(P, 0, 0, -25);
  await runEdit(P, 100);
  check(!(await P.ed('warnings')).some((w) => /like-for-like/.test(w)), 'a like-for-like warning before any repaint');
  await P.page.click('#grow-btn');
  await P.page.click('#arap-btn');
  await P.until('the ARAP result', () => window.dragd3dEditor.arapStatus === 'done', null, 60000);
  const w = (await P.ed('warnings')).find((x) => /like-for-like/.test(x));
  check(w, `no word that ARAP and the edit ran on different regions: ${JSON.stringify(await P.ed('warnings'))}`);
  return JSON.stringify(w);
};

CASES.r09_keys = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  const c = await viewCentre(P);
  const dist = async () => {
    const cam = await P.ed('camera');
    return Math.hypot(...cam.position.map((x, k) => x - cam.target[k]));
  };
  await P.page.mouse.move(c.x, c.y);
  const d0 = await dist();
  await P.page.keyboard.press('NumpadAdd');
  const d1 = await dist();
  await P.page.keyboard.press('NumpadSubtract');
  await P.page.keyboard.press('NumpadSubtract');
  const d2 = await dist();
  check(d1 < 0.95 * d0 && d2 > 1.05 * d1 && d2 > d0, `Numpad + / −: distance ${d0} → ${d1} → ${d2}`);
  // Ctrl+middle drag up: closer.
  await P.page.mouse.move(c.x, c.y);
  await P.page.keyboard.down('Control');
  await P.page.mouse.down({ button: 'middle' });
  for (let k = 1; k <= 8; k++) await P.page.mouse.move(c.x, c.y - 10 * k);
  await P.page.mouse.up({ button: 'middle' });
  await P.page.keyboard.up('Control');
  const d3 = await dist();
  check(d3 < 0.9 * d2, `Ctrl+middle drag up 80 px: distance ${d2} → ${d3}`);
  // A drag on a target that is not the selected one moves it, and the view stays.
  await placeHandle(P);
  await placeBeside(P, 0);
  check(await P.ed('selectedHandle') === 1, 'the second handle is not the selected one');
  const cam0 = await P.ed('camera');
  const t0 = (await P.ed('handles'))[0].target;
  const t1 = await dragTarget(P, 0, 30, -30);
  const cam1 = await P.ed('camera');
  check(t1.some((x, k) => Math.abs(x - t0[k]) > 1e-6), "dragging handle #0's target did not move it");
  check(cam1.position.every((x, k) => Math.abs(x - cam0.position[k]) < 1e-9), 'dragging an unselected target moved the view');
  check(await P.ed('selectedHandle') === 0, 'the dragged target is not the selected one');
  return `zoom ${d0.toFixed(3)} → ${d1.toFixed(3)} → ${d2.toFixed(3)} → ${d3.toFixed(3)}; target #0 dragged, view kept`;
};

CASES.r10_flipped_faces_shown = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  // The fold guard leaves a short edit with no flipped face: the metrics the server answers are
  // given three (the page must show on the mesh what the metrics list, and count as they count).
  let listed = null;
  await P.page.route('**/api/jobs/*/metrics*', async (route) => {
    const res = await route.fetch();
    const m = await res.json();
    m.flipped_faces = { count: 3, faces: listed };
    await route.fulfill({ response: res, json: m });
  });
  await load(P, ctx.url);
  const h = await placeHandle(P);
  listed = [...new Set([h.face, ...(await P.ed('regionFaces')).slice(0, 2)])];
  while (listed.length < 3) listed.push(listed.length);
  await dragTarget(P, 0, 0, -25);
  await runEdit(P, 100);
  await P.until('the metrics line', () => /flipped faces/.test(document.getElementById('metrics').textContent), null, 20000);
  await P.until('the flipped faces painted', () => window.dragd3dEditor.flippedShown > 0, null, 10000);
  const n = await P.ed('flippedShown');
  const line = await text(P, '#metrics');
  check(n === 3, `${n} faces painted as flipped, the metrics list 3`);
  check(/flipped faces 3 \(magenta/.test(line), `metrics line: ${JSON.stringify(line)}`);
  await P.until('the render', () => window.dragd3dEditor.renderIdle, null, 10000);
  const img = decodePng(await P.page.locator('#gl').screenshot());
  let magenta = 0;
  for (let i = 0; i < img.w * img.h; i++) {
    const o = i * img.bpp, r = img.px[o], g = img.px[o + 1], b = img.px[o + 2];
    if (r > 120 && b > 100 && g < 0.45 * Math.min(r, b)) magenta++;
  }
  check(magenta > 0, 'no magenta pixel on the mesh');

  return `${n} faces painted (${magenta} magenta px), line ${JSON.stringify(line.split('\n')[0])}`;
};

CASES.r10_loss_plot_from_the_first_iteration = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  // The event stream opens 1.5 s late, as on a busy machine or a slow link: the job is hundreds
  // of iterations in by then, and the plot must still start at its beginning.
  await P.page.route('**/api/jobs/*/events*', async (route) => {
    await new Promise((r) => setTimeout(r, 1500));
    await route.continue();
  });
  await load(P, ctx.url);
  await placeHandle(P);
  await dragTarget(P, 0, 0, -25);
  await runEdit(P, 1500);
  await P.until('the plot', () => window.dragd3dEditor.plotPoints.length > 0, null, 20000);
  const pts = await P.ed('plotPoints');
  const xs = pts.map((p) => p[0]);
  check(xs[0] <= 1, `the loss plot starts at iteration ${xs[0]}`);
  check(xs.every((x, i) => i === 0 || x > xs[i - 1]), `the plot's iterations are not increasing: ${xs.slice(0, 20)}`);
  check(xs[xs.length - 1] >= 1400, `the plot ends at iteration ${xs[xs.length - 1]} of 1500`);
  return `${pts.length} points, iterations ${xs[0]}…${xs[xs.length - 1]}`;
};

CASES.r10_geometry_only_spec_has_no_model = async (ctx) => {
  fs.writeFileSync(path.join(ctx.root, 'geo.spec.json'), JSON.stringify({
    mesh: MESH, prior: 'none', model: 'stabilityai/stable-diffusion-2-1-base',
    handles: [{ face: 10, barycentric: [1, 0, 0], offset: [0, 0.05, 0] }],
  }));
  const P = await openPage(ctx, ctx.browser);
  await P.page.goto(`${ctx.url}?mesh=geo.spec.json`);
  await P.until('the spec', () => /opened geo\.spec\.json/.test(document.getElementById('status')?.textContent || ''), null, 60000);
  const model = await P.page.inputValue('#model');
  check(model === '', `a reopened geometry-only spec fills in the model ${JSON.stringify(model)}`);
  return 'model field empty';
};

CASES.r10_region_warning_before_run = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  // A second painted area, far from the handle, with the Sphere tool: said before any Run.
  const h1 = await placeFar(P, ctx.url);
  await P.page.keyboard.press('x');  // remove that far handle again: its spot is the second area
  await P.until('one handle', () => window.dragd3dEditor.handles.length === 1, null, 5000);
  await P.page.keyboard.press('o');
  const p = await P.ed(`project(${JSON.stringify(h1.target)})`);
  await P.page.mouse.click(p.x, p.y);
  await P.until('the second area', (f) => window.dragd3dEditor.regionFaces.includes(f), h1.face, 5000);
  await P.until('the warning', () => /painted area\(s\) without a handle/.test(document.getElementById('warnings').textContent), null, 5000);
  check(await P.ed('jobsStarted') === 0, 'a job ran');
  return (await P.ed('warnings')).find((w) => /painted area/.test(w));
};

CASES.r11_frames_drawn_without_input = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  await dragTarget(P, 0, 0, -40);
  await runEdit(P, 500000, { lrDecay: 0, wait: false });
  // No input from here: every frame the page takes in is drawn by itself.
  await P.until('frames', () => window.dragd3dEditor.frameLog.length >= 6, null, 60000);
  await P.page.waitForTimeout(1500);
  const frames = (await P.ed('frameLog')).map((f) => f.t);
  const renders = await P.ed('renderLog');
  await P.page.click('#stop-btn').catch(() => {});
  const lag = frames.slice(0, -1).map((t) => { const r = renders.find((x) => x >= t); return r == null ? Infinity : r - t; });
  const worst = Math.max(...lag);
  check(worst < 1500, `a frame taken in waited ${worst} ms for its render (no input meanwhile)`);
  return `${frames.length} frames, each drawn within ${worst.toFixed(0)} ms`;
};

// ---------------------------------------------------------------------------------------------
// The textured mesh: a quad of two triangles, its MTL and a red PNG, written by the test.

function crc32(buf) { return zlib.crc32(buf) >>> 0; }

function png(w, h, rgb) {
  const raw = Buffer.alloc((w * 3 + 1) * h);
  for (let y = 0; y < h; y++) for (let x = 0; x < w; x++) rgb.copy(raw, y * (w * 3 + 1) + 1 + 3 * x);
  const chunk = (type, data) => {
    const len = Buffer.alloc(4); len.writeUInt32BE(data.length);
    const td = Buffer.concat([Buffer.from(type, 'ascii'), data]);
    const crc = Buffer.alloc(4); crc.writeUInt32BE(crc32(td));
    return Buffer.concat([len, td, crc]);
  };
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(w, 0); ihdr.writeUInt32BE(h, 4); ihdr[8] = 8; ihdr[9] = 2;
  return Buffer.concat([Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]), chunk('IHDR', ihdr),
    chunk('IDAT', zlib.deflateSync(raw)), chunk('IEND', Buffer.alloc(0))]);
}

function stageTextured(root) {
  fs.mkdirSync(root, { recursive: true });
  fs.writeFileSync(path.join(root, 'tex.png'), png(64, 64, Buffer.from([230, 30, 20])));
  fs.writeFileSync(path.join(root, 'quad.mtl'), 'newmtl red\nKd 1 1 1\nmap_Kd tex.png\n');
  fs.writeFileSync(path.join(root, 'quad.obj'), 'mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n' +
    'vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl red\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n');
}

CASES.r07_texture_drawn = async (ctx) => {
  stageTextured(ctx.root);
  const P = await openPage(ctx, ctx.browser);
  // The texture comes after the mesh is drawn (as a big one over a slow link does).
  await P.page.route('**/tex.png*', async (route) => {
    await new Promise((r) => setTimeout(r, 1500));
    await route.continue().catch(() => {});
  });
  await load(P, ctx.url, 'quad.obj');
  await P.page.waitForTimeout(4000);  // no input at all meanwhile
  const img = decodePng(await P.page.locator('#gl').screenshot());
  const o = ((img.h >> 1) * img.w + (img.w >> 1)) * img.bpp;
  const [r, g, b] = [img.px[o], img.px[o + 1], img.px[o + 2]];
  check(r > 90 && r > 2 * g && r > 2 * b, `the view's centre is rgb(${r}, ${g}, ${b}) 4 s after the texture came: not drawn`);
  const ph = await P.page.getAttribute('#prompt', 'placeholder');
  check(/quad/.test(ph) && !/elephant/.test(ph), `the prompt's placeholder on quad.obj: ${JSON.stringify(ph)}`);
  return `centre rgb(${r}, ${g}, ${b})`;
};

// ---------------------------------------------------------------------------------------------

await runCases('editor_findings_test', CASES, (args, root) => {
  stageMesh(args.root, MESH, root);
});
