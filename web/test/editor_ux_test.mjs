#!/usr/bin/env node
// The editor as a new user meets it (issue 29), in Debian's chromium driven by playwright-core
// with real mouse and key events, on CGAL's elephant (data/cgal):
//
//   node web/test/editor_ux_test.mjs --binary build/app/dragd3d --root data/cgal/meshes --out OUT
//        [--only p01,p07] [--web-dir web] [--timeout 900]
//
// One case per numbered point of the issue (p01 … p14), each on a fresh server and page; every
// case runs, and the verdict lists the ones that failed. Exit: 0 pass, 1 fail, 77 skipped (no
// /usr/bin/chromium or no web/node_modules/playwright-core).
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { fail, check, api } from './support.mjs';
import {
  MESH, openPage, load, viewCentre, placeHandle, meshInfo, dragTarget, typeInto, setIterations, clickRun, waitEnded,
  fmt, inSight, runEdit, runCases,
} from './page.mjs';

const HERE = path.dirname(fileURLToPath(import.meta.url));

// ---------------------------------------------------------------------------------------------
// The cases, one per point of issue 29

const CASES = {};

CASES.p01_feedback_in_sight = async (ctx) => {
  for (const [w, h] of [[1280, 800], [1024, 700]]) {
    const P = await openPage(ctx, ctx.browser, { width: w, height: h });
    await load(P, ctx.url);
    // A failed Run (no handle): its message is where the user looks, without scrolling.
    await P.page.click('#run-btn');
    await P.until('the Run error', () => /add a handle/.test(document.getElementById('status').textContent), null, 5000);
    const bad = await inSight(P, '#status');
    check(!bad, `${w}×${h}: the error after Run: ${bad}`);
    // A job's state is in sight too, while it runs and after.
    await placeHandle(P);
    await runEdit(P, 400);
    const line = await P.page.textContent('#job-line').catch(() => null);
    check(line && /job \d+ edit: (done|stopped)/.test(line), `${w}×${h}: no job line with the job's state (got ${JSON.stringify(line)})`);
    for (const s of ['#job-line', '#status']) {
      const b = await inSight(P, s);
      check(!b, `${w}×${h}: after the job: ${b}`);
    }
    check(await P.page.evaluate(() => scrollY === 0 && document.getElementById('panel').scrollTop === 0),
      `${w}×${h}: the page or the panel scrolled`);
    await P.page.close();
  }
  return 'status, job line in sight at 1280×800 and 1024×700';
};

CASES.p02_warnings_and_metrics = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  // Two sphere regions far apart, a handle in one: the other is left unchanged, and the job says so.
  const diag = await P.ed('diagonal');
  await P.page.keyboard.press('o');
  await typeInto(P, '#sphere-radius', String(0.08 * diag));
  const M = await meshInfo(ctx.url);
  let iTop = 0, iBot = 0;
  for (let v = 0; v < M.V.length / 3; v++) {
    if (M.V[3 * v + 1] > M.V[3 * iTop + 1]) iTop = v;
    if (M.V[3 * v + 1] < M.V[3 * iBot + 1]) iBot = v;
  }
  const top = [...M.V.slice(3 * iTop, 3 * iTop + 3)], bottom = [...M.V.slice(3 * iBot, 3 * iBot + 3)];
  const pTop = await P.ed(`project(${JSON.stringify(top)})`), pBot = await P.ed(`project(${JSON.stringify(bottom)})`);
  const clickUntil = async (p, toward) => {
    const n0 = (await P.ed('regionFaces')).length;
    for (let i = 0; i < 20; i++) {
      await P.page.mouse.click(p.x + (toward.x - p.x) * 0.02 * i, p.y + (toward.y - p.y) * 0.02 * i);
      if ((await P.ed('regionFaces')).length > n0) return { x: p.x + (toward.x - p.x) * 0.02 * i, y: p.y + (toward.y - p.y) * 0.02 * i };
    }
    fail('no sphere click reached the surface');
  };
  const a = await clickUntil(pTop, pBot);
  await clickUntil(pBot, pTop);
  await P.page.keyboard.press('h');
  await placeHandle(P, a);
  await dragTarget(P, 0, 0, -30);
  await setIterations(P, 300);
  const id = await clickRun(P);
  await waitEnded(P);
  const st = await (await api(`${ctx.url}api/jobs/${id}`)).json();
  await P.until('the warnings on the page', () => /connected component/.test(document.getElementById('warnings')?.textContent || ''), null, 30000);
  const warnings = await P.page.textContent('#warnings');
  check(/left unchanged/.test(warnings), `the page's warnings miss the region warning: ${warnings}`);
  check(!(await inSight(P, '#warnings')), `warnings: ${await inSight(P, '#warnings')}`);
  const m = await (await api(`${ctx.url}api/jobs/${id}/metrics`)).json();
  await P.until('the metrics on the page', () => /self-intersections/.test(document.getElementById('metrics')?.textContent || ''), null, 20000);
  const text = await P.page.textContent('#metrics');
  check(text.includes(`flipped faces ${st.summary.flipped_faces}`), `metrics line "${text}" lacks the summary's ${st.summary.flipped_faces} flipped faces`);
  check(m.flipped_faces.count === st.summary.flipped_faces, `metrics: ${m.flipped_faces.count} flipped faces, the job's summary ${st.summary.flipped_faces}`);
  check(text.includes(`self-intersections ${m.self_intersections.after}`), `metrics line "${text}" lacks the ${m.self_intersections.after} self-intersections`);
  check(text.includes(`handle error ${fmt(m.handle_error.max_pct)} %`), `metrics line "${text}" lacks the handle error ${fmt(m.handle_error.max_pct)}`);
  return `warning "${warnings.trim().slice(0, 60)}…"; ${text.trim()}`;
};

CASES.p03_anchor = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  const F = await P.ed('faceCount');
  const h = await placeHandle(P);
  const region = await P.ed('regionFaces');
  check(region.length > 0 && region.length < F && region.includes(h.face),
    `the first handle's starting region has ${region.length} of ${F} faces${region.includes(h.face) ? '' : ' (not its face)'}: expected a region round it`);
  check(!(await P.ed('warnings')).some((w) => /nothing holds/.test(w)), 'an anchor warning with a region');
  // Clear it (the whole mesh becomes the region): nothing anchors it, and the page says so before Run.
  await P.page.mouse.move((await viewCentre(P)).x, 100);
  await P.page.keyboard.press('Alt+X');
  await P.until('the region to clear', () => window.dragd3dEditor.regionFaces.length === 0, null, 5000);
  await P.until('the anchor warning', () => /nothing holds the mesh/.test(document.getElementById('warnings')?.textContent || ''), null, 5000);
  check(!(await inSight(P, '#warnings')), `anchor warning: ${await inSight(P, '#warnings')}`);
  return `starting region ${region.length} faces round face ${h.face}; cleared: warning shown`;
};

CASES.p04_xray = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  // The same stroke across the body without and with X-ray; count the painted faces that face
  // away from the camera (hidden behind the front).
  const M = await meshInfo(ctx.url);
  const backFacing = async (faces) => {
    const eye = (await P.ed('camera')).position;
    let n = 0;
    for (const f of faces || await P.ed('regionFaces')) {
      const [a, b, c] = [0, 1, 2].map((k) => [...M.V.slice(3 * M.F[3 * f + k], 3 * M.F[3 * f + k] + 3)]);
      const u = b.map((x, i) => x - a[i]), w = c.map((x, i) => x - a[i]);
      const nrm = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
      const toEye = eye.map((x, i) => x - (a[i] + b[i] + c[i]) / 3);
      if (nrm[0] * toEye[0] + nrm[1] * toEye[1] + nrm[2] * toEye[2] < 0) n++;
    }
    return n;
  };
  const stroke = async () => {
    const c = await viewCentre(P);
    await P.page.mouse.move(c.x - 60, c.y);
    await P.page.mouse.down();
    for (let i = 1; i <= 12; i++) await P.page.mouse.move(c.x - 60 + 120 * i / 12, c.y);
    await P.page.mouse.up();
  };
  await P.page.keyboard.press('p');
  await stroke();
  const seen = (await P.ed('regionFaces')).length;
  const seenFaces = await P.ed('regionFaces');
  await P.page.keyboard.press('Alt+X');
  await P.page.keyboard.press('Alt+Z');
  check(await P.page.isChecked('#xray').catch(() => false), 'Alt+Z did not turn X-ray on');
  const hiddenSeen = await backFacing(seenFaces);
  await stroke();
  const all = (await P.ed('regionFaces')).length, hidden = await backFacing();
  check(hidden > 0.3 * all && all > seen, `X-ray stroke: ${all} faces, ${hidden} facing away (without X-ray: ${seen}, ${hiddenSeen})`);
  return `brush: ${seen} faces (${hiddenSeen} facing away); X-ray: ${all} (${hidden} facing away)`;
};

CASES.p05_one_figure_and_drag_after_end = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  await dragTarget(P, 0, 0, -40);
  await setIterations(P, 300);
  const id = await clickRun(P);
  await waitEnded(P);
  const st = await (await api(`${ctx.url}api/jobs/${id}`)).json();
  const want = fmt(st.summary.max_handle_error_pct);
  await P.until('the HUD to settle', () => window.dragd3dEditor.renderIdle, null, 10000);
  const hudText = await P.page.textContent('#hud'), statusText = await P.page.textContent('#status');
  const hudErr = (hudText.match(/handle error ([^ ]+) %/) || [])[1], stErr = (statusText.match(/handle error ([^ ]+) %/) || [])[1];
  check(hudErr === want && stErr === want, `handle error: HUD ${hudErr}, status ${stErr}, the job's summary ${want}`);
  // A drag after the end goes on from the job's pose: a job resumed from it.
  await dragTarget(P, 0, 25, 0);
  await P.until('a job resumed from the ended one', (old) => window.dragd3dEditor.jobId && window.dragd3dEditor.jobId !== old, id, 30000);
  const id2 = await P.ed('jobId');
  const st2 = await (await api(`${ctx.url}api/jobs/${id2}`)).json();
  check(st2.resumed_from === id, `job ${id2} resumed from ${st2.resumed_from}, not ${id}`);
  await waitEnded(P);
  const hud2 = await P.page.textContent('#hud');
  check(hud2.includes(`job ${id2} `), `the HUD still shows "${hud2.split('\n')[1]}"`);
  return `HUD = status = summary (${want} %); drag after the end: job ${id2} resumed from ${id}`;
};

CASES.p06_server_unreachable = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  await setIterations(P, 500000, 0);
  const id = await clickRun(P);
  await P.until('the job to run', () => window.dragd3dEditor.jobStatus === 'running' && window.dragd3dEditor.iteration > 0, null, 30000);
  await ctx.server.kill();
  await P.until('the page to say the server is unreachable',
    () => /unreachable/.test(document.getElementById('status').textContent + (document.getElementById('job-line')?.textContent || '')), null, 10000);
  await P.page.waitForTimeout(2500);
  const s = await P.ed('jobStatus');
  check(s !== 'failed', `with the server gone the page says job ${id} ${s}`);
  check(!/Failed to fetch/.test(await P.page.textContent('#status')), 'the status shows the browser\'s "Failed to fetch"');
  await ctx.server.start(ctx.server.port);
  await P.until('the page to see the server back', () => /server is back/.test(document.getElementById('status').textContent), null, 30000);
  const msg = await P.page.textContent('#status');
  check(await P.ed('offline') === false, 'still offline after the server came back');
  // It works again: a Run starts a job.
  await setIterations(P, 200);
  await clickRun(P);
  await waitEnded(P);
  check(await P.ed('jobStatus') === 'done', `the Run after the restart ended ${await P.ed('jobStatus')}`);
  return `"${msg.trim()}"`;
};

CASES.p07_session_kept = async (ctx) => {
  const context = await ctx.browser.newContext({ viewport: { width: 1280, height: 800 }, deviceScaleFactor: 1 });
  ctx.contexts.push(context);
  const P = await openPage(ctx, ctx.browser, { context });
  await load(P, ctx.url);
  await placeHandle(P);
  await dragTarget(P, 0, 20, -30);
  // A rigid sphere too (M: the mask), and an orbit with the middle button.
  await P.page.keyboard.press('o');
  await P.page.keyboard.press('m');
  const c = await viewCentre(P);
  for (let i = 0; i < 30 && !(await P.ed('rigidFaces')).length; i++) await P.page.mouse.click(c.x + 90 - 3 * i, c.y + 60);
  check((await P.ed('rigidFaces')).length > 0, 'no rigid faces painted');
  await P.page.keyboard.press('h');
  await P.page.mouse.move(c.x + 200, c.y - 150);
  await P.page.mouse.down({ button: 'middle' });
  for (let i = 1; i <= 8; i++) await P.page.mouse.move(c.x + 200 + 10 * i, c.y - 150 + 4 * i);
  await P.page.mouse.up({ button: 'middle' });
  await setIterations(P, 500000, 0);
  await typeInto(P, '#seed', '7');
  const id = await clickRun(P);
  await P.until('the job to run', () => window.dragd3dEditor.jobStatus === 'running' && window.dragd3dEditor.framesReceived > 0, null, 30000);
  const before = await P.page.evaluate(() => {
    const e = window.dragd3dEditor;
    return { handles: e.handles, region: e.regionFaces, rigid: e.rigidFaces, camera: e.camera,
      iterations: document.getElementById('iterations').value, seed: document.getElementById('seed').value };
  });
  let asked = null;
  P.page.on('dialog', (d) => { asked = d.type(); d.accept().catch(() => {}); });
  await P.page.reload();
  check(asked === 'beforeunload', `leaving with a running job and unsaved handles asked ${asked ? `a ${asked}` : 'nothing'}`);
  await P.until('the editor', () => !!window.dragd3dEditor && window.dragd3dEditor.ready, null, 60000);
  const after = await P.page.evaluate(() => {
    const e = window.dragd3dEditor;
    return { handles: e.handles, region: e.regionFaces, rigid: e.rigidFaces, camera: e.camera,
      iterations: document.getElementById('iterations').value, seed: document.getElementById('seed').value };
  });
  check(JSON.stringify(after.handles) === JSON.stringify(before.handles), `handles after the reload: ${JSON.stringify(after.handles)} (before: ${JSON.stringify(before.handles)})`);
  check(JSON.stringify(after.region) === JSON.stringify(before.region), `region after the reload: ${after.region.length} faces (before ${before.region.length})`);
  check(JSON.stringify(after.rigid) === JSON.stringify(before.rigid), `mask after the reload: ${after.rigid.length} faces (before ${before.rigid.length})`);
  check(after.iterations === before.iterations && after.seed === before.seed, `form after the reload: iterations ${after.iterations}, seed ${after.seed}`);
  const cam = (x) => x && x.position.concat(x.target);
  check(after.camera && cam(after.camera).every((v, k) => Math.abs(v - cam(before.camera)[k]) < 1e-9), `camera after the reload: ${JSON.stringify(after.camera)} (before ${JSON.stringify(before.camera)})`);
  await P.until('the page to follow the running job again', (j) => window.dragd3dEditor.jobId === j && window.dragd3dEditor.jobStatus === 'running', id, 30000);
  const f0 = await P.ed('framesReceived');
  await P.until('frames from the job after the reload', (n) => window.dragd3dEditor.framesReceived > n, f0, 30000);
  await P.page.mouse.move(c.x, c.y);
  await P.page.keyboard.press('Escape');
  await waitEnded(P);
  return `handles, region (${after.region.length}), mask (${after.rigid.length}), form, camera restored; job ${id} followed again; beforeunload asked`;
};

CASES.p08_saved_spec = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  await setIterations(P, 500000, 0);
  const id = await clickRun(P);
  await P.until('the job to run', () => window.dragd3dEditor.jobStatus === 'running' && window.dragd3dEditor.iteration > 0, null, 30000);
  await dragTarget(P, 0, 0, -40);
  await P.until('the target post', () => !window.dragd3dEditor.targetsPending && window.dragd3dEditor.targetPosts > 0, null, 10000);
  await P.page.waitForTimeout(1500);
  await dragTarget(P, 0, 30, 0);
  await P.until('the target post', () => !window.dragd3dEditor.targetsPending, null, 10000);
  await P.page.waitForTimeout(1500);
  await P.page.click('#stop-btn');
  await waitEnded(P);
  await P.page.click('#save-btn');
  await P.until('the save', () => !!window.dragd3dEditor.lastSaved, null, 30000);
  const saved = await P.ed('lastSaved');
  const spec = JSON.parse(fs.readFileSync(path.join(ctx.root, saved.spec), 'utf8'));
  check(Array.isArray(spec.target_schedule) && spec.target_schedule.length >= 2, `the saved spec has no target schedule of the two drags: ${JSON.stringify(spec.target_schedule)}`);
  const last = spec.target_schedule[spec.target_schedule.length - 1].targets[0];
  // A fresh page opens the saved spec from the menu.
  const Q = await openPage(ctx, ctx.browser);
  await load(Q, ctx.url);
  await Q.until('the spec in the menu', (s) => [...document.querySelectorAll('#spec-select option')].some((o) => o.value === s), saved.spec, 10000);
  await Q.page.selectOption('#spec-select', saved.spec);
  await Q.until('the spec to open', () => /opened/.test(document.getElementById('status').textContent), null, 20000);
  const t = (await Q.ed('handles'))[0].target;
  check(t.every((x, k) => Math.abs(x - last[k]) < 1e-12), `the opened spec's target ${JSON.stringify(t)} is not the last one dragged ${JSON.stringify(last)}`);
  const shown = await Q.ed('shownPositions');
  const savedV = fs.readFileSync(path.join(ctx.root, saved.mesh), 'utf8').split('\n').slice(2, 2 + shown.length / 3)
    .map((l) => l.trim().split(/\s+/).map(Number));
  let worst = 0;
  savedV.forEach((v, i) => { for (let k = 0; k < 3; k++) worst = Math.max(worst, Math.abs(v[k] - shown[3 * i + k])); });
  check(worst < 1e-5, `the page does not show the saved mesh (max difference ${worst})`);
  return `opened ${saved.spec}: target = last of ${spec.target_schedule.length} schedule entries; the saved mesh shown`;
};

CASES.p09_keys_not_while_focused = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  // Enter on a focused button is the button's: Frame frames, nothing runs.
  await P.page.click('#frame-btn');
  await P.page.keyboard.press('Enter');
  await P.page.keyboard.press('x');
  await P.page.waitForTimeout(800);
  check(await P.ed('jobsStarted') === 0, 'Enter on the focused Frame button started a Run');
  check(await P.ed('handles.length') === 1, 'X with a button focused removed the handle');
  // A field: Enter and letters are the field's.
  await P.page.click('#prompt');
  await P.page.keyboard.type('a grey elephant');
  await P.page.keyboard.press('Enter');
  await P.page.waitForTimeout(500);
  check(await P.ed('jobsStarted') === 0, 'Enter in the prompt field started a Run');
  check(await P.page.inputValue('#prompt') === 'a grey elephant', 'letters typed in the prompt did not reach it');
  check(await P.ed('modal') == null && await P.ed('handles.length') === 1, 'g or x typed in a field acted on the view');
  // The help overlay (a dialog): Enter does not run.
  const c = await viewCentre(P);
  await P.page.mouse.move(c.x, c.r.y + 30);
  await P.page.keyboard.press('?');
  check(await P.page.isVisible('#help'), '? did not open the help');
  await P.page.keyboard.press('Enter');
  await P.page.keyboard.press('Delete');
  await P.page.waitForTimeout(500);
  check(await P.ed('jobsStarted') === 0 && await P.ed('handles.length') === 1, 'keys acted behind the open help');
  await P.page.keyboard.press('Escape');
  check(!(await P.page.isVisible('#help')), 'Esc did not close the help');
  // Over the view, the shortcut works.
  await P.page.mouse.move(c.x + 5, c.r.y + 35);
  await setIterations(P, 100);
  await P.page.mouse.move(c.x, c.r.y + 30);
  const focus = await P.page.evaluate(() => `${document.activeElement?.tagName}#${document.activeElement?.id}`);
  await P.page.keyboard.press('Enter');
  try {
    await P.page.waitForFunction(() => window.dragd3dEditor.jobsStarted === 1, null, { timeout: 30000, polling: 50 });
  } catch {
    fail(`Enter over the view did not run (focus before it: ${focus}; status: ${await P.page.textContent('#status')})`);
  }
  await waitEnded(P);
  return 'Enter / X on a button, in a field and behind the help: nothing; over the view: Run';
};

CASES.p10_import_checked = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  const dir = path.join(ctx.caseOut, 'specs');
  fs.mkdirSync(dir, { recursive: true });
  const h = { face: 10, barycentric: [0.2, 0.3, 0.5], offset: [0, 0.05, 0] };
  const bad = {
    'face-out-of-range.json': { mesh: MESH, handles: [{ ...h, face: 999999 }] },
    'bad-barycentric.json': { mesh: MESH, handles: [{ ...h, barycentric: [0.5, 0.7, 0.1] }] },
    'banana-mode.json': { mesh: MESH, handles: [h], mode: 'banana' },
    'negative-iterations.json': { mesh: MESH, handles: [h], iterations: -5 },
    'handles-oops.json': { mesh: MESH, handles: 'oops' },
  };
  const importFile = async (file) => {
    const before = await P.page.textContent('#status');
    const [chooser] = await Promise.all([P.page.waitForEvent('filechooser'), P.page.click('#import-btn')]);
    await chooser.setFiles(file);
    await P.until('the import message', (b) => document.getElementById('status').textContent !== b, before, 30000);
    return P.page.textContent('#status');
  };
  const lines = [];
  for (const [name, spec] of Object.entries(bad)) {
    const file = path.join(dir, name);
    fs.writeFileSync(file, JSON.stringify(spec));
    const msg = await importFile(file);
    check(!/^imported/.test(msg), `${name} was imported: "${msg}"`);
    check(!/TypeError|is not a function|undefined/.test(msg), `${name}: a JavaScript error text: "${msg}"`);
    check(await P.page.evaluate(() => document.getElementById('status').classList.contains('err')), `${name}: "${msg}" is not shown as an error`);
    check(!msg.includes('\n'), `${name}: the message is not one line: "${msg}"`);
    // The server's own parser says the same (POST /api/spec/resolve).
    const res = await fetch(`${ctx.url}api/spec/resolve`, { method: 'POST', headers: { 'Content-Type': 'application/json', 'X-DragD3D': '1' }, body: JSON.stringify({ spec, name }) });
    const body = await res.json().catch(() => ({}));
    check(res.status === 400 && body.error, `POST /api/spec/resolve of ${name}: ${res.status} ${JSON.stringify(body)}`);
    const want = body.error.startsWith(`${name}:`) ? body.error : `${name}: ${body.error}`;
    check(msg === want, `${name}: the page says "${msg}", the parser "${body.error}"`);
    check(await P.ed('handles.length') === 1, `${name}: the page's handles changed`);
    lines.push(msg);
  }
  const good = path.join(dir, 'good.json');
  fs.writeFileSync(good, JSON.stringify({ mesh: MESH, handles: [h], rigid: { faces: [1, 2, 3] }, iterations: 50 }));
  const ok = await importFile(good);
  check(/^imported good\.json: 1 handle/.test(ok), `a valid spec: "${ok}"`);
  check(await P.page.inputValue('#iterations') === '50', 'the valid spec\'s iterations are not in the form');
  return lines.join(' | ');
};

CASES.p11_stale_and_defaults = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  const c = await viewCentre(P);
  await placeHandle(P);
  await placeHandle(P, { x: c.x + 60, y: c.y + 40 });
  await P.page.mouse.move(c.x, c.r.y + 20);
  // Delete the first: the message names what is left, not the removed handle.
  await P.page.keyboard.press('Tab');
  await P.page.keyboard.press('Delete');
  const m1 = await P.page.textContent('#status');
  check(!/handle #1 on face/.test(m1) && /1 left/.test(m1), `after Delete: "${m1}"`);
  for (let i = 0; i < 6; i++) await P.page.keyboard.press('Control+Z');
  const m2 = await P.page.textContent('#status');
  check(/nothing to undo/.test(m2), `Undo with nothing left says "${m2}"`);
  // The LR-decay placeholder is the default the server fills in.
  const ph = await P.page.getAttribute('#lr-decay', 'placeholder');
  check(ph === '0.0001', `LR decay placeholder "${ph}" for a geometry-only edit (the server uses 0.0001)`);
  await P.page.selectOption('#prior', 'dds');
  const ph2 = await P.page.getAttribute('#lr-decay', 'placeholder');
  check(ph2 === '0.0002', `LR decay placeholder "${ph2}" with the prior`);
  await P.page.selectOption('#prior', 'none');
  // An imported spec is drawn on the rest pose, not on the last job's result.
  await setIterations(P, 300);
  await P.page.mouse.move(c.x, c.r.y + 20);
  await P.page.keyboard.press('Delete');
  await placeHandle(P);
  await dragTarget(P, 0, 0, -50);
  await clickRun(P);
  await waitEnded(P);
  const spec = path.join(ctx.caseOut, 'rest.json');
  fs.writeFileSync(spec, JSON.stringify({ mesh: MESH, handles: [{ face: 10, barycentric: [1, 0, 0], offset: [0, 0.05, 0] }], rigid: { faces: [1, 2, 3] } }));
  const [chooser] = await Promise.all([P.page.waitForEvent('filechooser'), P.page.click('#import-btn')]);
  await chooser.setFiles(spec);
  await P.until('the import', () => /imported/.test(document.getElementById('status').textContent), null, 30000);
  const rest = await P.ed('restPositions'), shown = await P.ed('shownPositions');
  check(rest.every((x, i) => x === shown[i]), 'the imported spec is drawn on the previous job\'s pose');
  return `"${m1}"; "${m2}"; placeholders ${ph} / ${ph2}; import on the rest pose`;
};

CASES.p12_blender_keys = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  const c = await viewCentre(P);
  // The camera seen through the page's own projection of scene points (what the user sees).
  const M = await meshInfo(ctx.url);
  const C = [0, 1, 2].map((k) => (M.min[k] + M.max[k]) / 2), R = M.diag / 4;
  const at = (d) => C.map((x, k) => x + R * d[k]);
  const proj = async (pts) => P.page.evaluate((ps) => ps.map((p) => window.dragd3dEditor.project(p)), pts);
  const probe = () => proj([C, at([1, 0, 0]), at([0, 1, 0]), at([0, 0, 1])]);
  const moved = (a, b) => a.some((p, i) => Math.hypot(p.x - b[i].x, p.y - b[i].y) > 2);
  const spread = (q) => Math.hypot(q[1].x - q[0].x, q[1].y - q[0].y) + Math.hypot(q[2].x - q[0].x, q[2].y - q[0].y);
  // Middle drag orbits, Shift+middle pans, the wheel zooms; none adds a handle.
  const q0 = await probe();
  const mdrag = async (shift) => {
    if (shift) await P.page.keyboard.down('Shift');
    await P.page.mouse.move(c.x, c.y);
    await P.page.mouse.down({ button: 'middle' });
    for (let i = 1; i <= 8; i++) await P.page.mouse.move(c.x + 8 * i, c.y + 3 * i);
    await P.page.mouse.up({ button: 'middle' });
    if (shift) await P.page.keyboard.up('Shift');
  };
  await mdrag(false);
  const q1 = await probe();
  // An orbit turns the view about the centre: the axes' images change other than by a zoom.
  const off = (q) => q.slice(1).map((p) => [p.x - q[0].x, p.y - q[0].y]);
  const o0 = off(q0), o1 = off(q1);
  const s = o0.reduce((acc, v, i) => acc + v[0] * o1[i][0] + v[1] * o1[i][1], 0) / o0.reduce((acc, v) => acc + v[0] ** 2 + v[1] ** 2, 0);
  const residual = Math.max(...o0.map((v, i) => Math.hypot(o1[i][0] - s * v[0], o1[i][1] - s * v[1])));
  check(residual > 3 && Math.hypot(q1[0].x - q0[0].x, q1[0].y - q0[0].y) < 1.5,
    `middle drag did not orbit about the centre (the centre moved ${Math.hypot(q1[0].x - q0[0].x, q1[0].y - q0[0].y).toFixed(2)} px, the axes ${residual.toFixed(2)} px beyond a zoom)`);
  await mdrag(true);
  const q2 = await probe();
  check(Math.hypot(q2[0].x - q1[0].x, q2[0].y - q1[0].y) > 20, 'Shift+middle drag did not pan');
  await P.page.mouse.wheel(0, -300);
  await P.page.waitForTimeout(200);
  const q3 = await probe();
  check(spread(q3) > spread(q2) * 1.02, `the wheel did not zoom in (${spread(q2).toFixed(1)} -> ${spread(q3).toFixed(1)} px)`);
  check(await P.ed('handles.length') === 0, 'navigating added a handle');
  // Numpad views: looking along the axis, a point off the centre along it lands on the centre
  // (Home first: the view centred on the mesh again).
  await P.page.keyboard.press('Home');
  for (const [key, want] of [['Numpad1', [0, 0, 1]], ['Control+Numpad1', [0, 0, -1]], ['Numpad3', [1, 0, 0]], ['Control+Numpad3', [-1, 0, 0]], ['Numpad7', [0, 1, 0]]]) {
    await P.page.keyboard.press(key);
    const [p, q] = await proj([C, at(want)]);
    const [, side] = await proj([C, at(want[1] ? [1, 0, 0] : [0, 1, 0])]);
    check(Math.hypot(p.x - q.x, p.y - q.y) < 1.5 && Math.hypot(p.x - side.x, p.y - side.y) > 20,
      `${key}: the view does not look along ${want} (${Math.hypot(p.x - q.x, p.y - q.y).toFixed(1)} px off)`);
  }
  // Numpad 5: orthographic (equal offsets at two depths project alike), and back.
  await P.page.keyboard.press('Numpad1');
  const depthRatio = async () => {
    const [a, b, c2, d] = await proj([C, at([1, 0, 0]), at([0, 0, 1]), at([1, 0, 1])]);
    return Math.hypot(d.x - c2.x, d.y - c2.y) / Math.hypot(b.x - a.x, b.y - a.y);
  };
  const persp = await depthRatio();
  await P.page.keyboard.press('Numpad5');
  const ortho = await depthRatio();
  check(Math.abs(ortho - 1) < 1e-3 && Math.abs(persp - 1) > 0.01, `Numpad 5: depth ratio ${persp.toFixed(4)} -> ${ortho.toFixed(4)} (orthographic: 1)`);
  await P.page.keyboard.press('Numpad5');
  check(Math.abs(await depthRatio() - persp) < 1e-3, 'Numpad 5 did not switch back to perspective');
  await P.page.keyboard.press('Home');
  // G X 0.1 Enter: the target moves 0.1 along x, the region does not change.
  const h = await placeHandle(P);
  const region0 = await P.ed('regionFaces');
  await P.page.mouse.move(c.x + 100, c.y - 100);
  await P.page.keyboard.press('g');
  await P.page.keyboard.press('x');
  await P.page.keyboard.type('0.1');
  await P.page.keyboard.press('Enter');
  const t1 = (await P.ed('handles'))[0].target;
  const want1 = [h.target[0] + 0.1, h.target[1], h.target[2]];
  check(t1.every((x, k) => Math.abs(x - want1[k]) < 1e-12), `G X 0.1: target ${JSON.stringify(t1)}, expected ${JSON.stringify(want1)}`);
  check(JSON.stringify(await P.ed('regionFaces')) === JSON.stringify(region0), 'G changed the region');
  // S 2: the drag (target − point) doubles.
  const p0 = h.target; // the handle's point: its target started there
  await P.page.keyboard.press('s');
  await P.page.keyboard.type('2');
  await P.page.keyboard.press('Enter');
  const t2 = (await P.ed('handles'))[0].target;
  check(t2.every((x, k) => Math.abs((x - p0[k]) - 2 * (t1[k] - p0[k])) < 1e-9), `S 2: target ${JSON.stringify(t2)}`);
  // R Z 90: the drag turns a quarter about z.
  await P.page.keyboard.press('r');
  await P.page.keyboard.press('z');
  await P.page.keyboard.type('90');
  await P.page.keyboard.press('Enter');
  const t3 = (await P.ed('handles'))[0].target;
  const d2 = t2.map((x, k) => x - p0[k]);
  const want3 = [p0[0] - d2[1], p0[1] + d2[0], p0[2] + d2[2]];
  check(t3.every((x, k) => Math.abs(x - want3[k]) < 1e-9), `R Z 90: target ${JSON.stringify(t3)}, expected ${JSON.stringify(want3)}`);
  // Esc cancels a grab.
  await P.page.keyboard.press('g');
  await P.page.mouse.move(c.x + 160, c.y - 60);
  await P.page.keyboard.press('Escape');
  check(JSON.stringify((await P.ed('handles'))[0].target) === JSON.stringify(t3), 'Esc did not cancel the grab');
  // Shift+click selects a second handle too; G moves both by the same amount.
  await placeHandle(P, { x: c.x - 70, y: c.y + 50 });
  const first = await P.ed(`project(${JSON.stringify(t3)})`);
  await P.page.keyboard.down('Shift');
  await P.page.mouse.click(first.x, first.y);
  await P.page.keyboard.up('Shift');
  const picked = await P.ed('pickedHandles');
  check(JSON.stringify(picked) === '[0,1]', `Shift+click: selected ${JSON.stringify(picked)}, expected [0,1]`);
  const b = await P.ed('handles');
  await P.page.keyboard.press('g');
  await P.page.keyboard.press('y');
  await P.page.keyboard.type('0.05');
  await P.page.keyboard.press('Enter');
  const a = await P.ed('handles');
  for (let i = 0; i < 2; i++) {
    const d = a[i].target.map((x, k) => x - b[i].target[k]);
    check(Math.abs(d[1] - 0.05) < 1e-12 && Math.abs(d[0]) < 1e-12 && Math.abs(d[2]) < 1e-12, `G Y 0.05 moved handle ${i} by ${JSON.stringify(d)}`);
  }
  // Numpad . frames the selection; X removes it.
  await P.page.keyboard.press('NumpadDecimal');
  const cen = [0, 1, 2].map((k) => (a[0].target[k] + a[1].target[k]) / 2);
  const [pc] = await proj([cen]);
  const vc = await viewCentre(P);
  check(Math.hypot(pc.x - vc.x, pc.y - vc.y) < 0.1 * vc.r.height, `Numpad .: the selection is at (${pc.x.toFixed(0)}, ${pc.y.toFixed(0)}), not at the view's centre`);
  await P.page.keyboard.press('x');
  check(await P.ed('handles.length') === 0, 'X did not remove the selected handles');
  // The help lists the keymap, and docs/serve.md has it.
  const help = await P.page.textContent('#help');
  for (const k of ['Numpad 1', 'G / R / S', 'Shift+click', 'Alt+Z']) check(help.includes(k), `the help overlay does not list ${k}`);
  const doc = fs.readFileSync(path.join(HERE, '../../docs/serve.md'), 'utf8');
  check(/^## The page/m.test(doc) && /Numpad 1/.test(doc) && /G \/ R \/ S/.test(doc), 'docs/serve.md has no keymap section for the page');
  return 'middle orbit, Shift+middle pan, wheel zoom, numpad 1/3/7/5/., G/R/S with axes and typed values, Esc, Shift+click, X';
};

CASES.p13_arap_side = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  await placeHandle(P);
  await dragTarget(P, 0, 0, -40);
  await P.page.click('#arap-btn');
  await P.until('the ARAP result', () => window.dragd3dEditor.arapShown || window.dragd3dEditor.arapStatus === 'failed', null, 60000);
  const id = await P.ed('arapJobId');
  const st = await (await api(`${ctx.url}api/jobs/${id}`)).json();
  check(st.status === 'done', `ARAP job ${id}: ${st.status} ${st.error}`);
  await P.until('the ARAP markers', () => window.dragd3dEditor.arapMarkers > 0, null, 10000);
  const want = fmt(st.summary.max_handle_error_pct);
  await P.until('the ARAP figures', () => /ARAP job \d+: done .*handle error/.test(document.getElementById('hud').textContent), null, 10000);
  const hudText = await P.page.textContent('#hud');
  check(hudText.includes(`ARAP job ${id}: done  handle error ${want} %`), `HUD "${hudText}" lacks the ARAP handle error ${want}`);
  await P.until('the ARAP metrics', () => /ARAP job \d+: handle error/.test(document.getElementById('metrics')?.textContent || ''), null, 20000);
  const m = await P.page.textContent('#metrics');
  return `ARAP: ${await P.ed('arapMarkers')} marker(s), ${m.trim()}`;
};

CASES.p14_fields_and_framing = async (ctx) => {
  const P = await openPage(ctx, ctx.browser);
  await load(P, ctx.url);
  // The mesh is framed with room for the gizmo round it: the translate gizmo's Y arrows reach
  // 0.54 of its size (0.75) × 1.9·tan(fov/2) / 4 of the distance, 9.6 % of the view's height
  // above and below a handle, so a handle on the top or the bottom of the mesh keeps its arrows
  // in the view when 10 % of it is left there.
  const M = await meshInfo(ctx.url);
  const pts = [];
  for (let v = 0; v < M.V.length / 3; v++) pts.push([M.V[3 * v], M.V[3 * v + 1], M.V[3 * v + 2]]);
  const m = await P.page.evaluate((ps) => {
    const r = document.getElementById('gl').getBoundingClientRect();
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (const p of ps) {
      const q = window.dragd3dEditor.project(p);
      x0 = Math.min(x0, q.x); x1 = Math.max(x1, q.x); y0 = Math.min(y0, q.y); y1 = Math.max(y1, q.y);
    }
    return { top: (y0 - r.top) / r.height, bottom: (r.bottom - y1) / r.height, left: (x0 - r.left) / r.width, right: (r.right - x1) / r.width };
  }, pts);
  check(m.top >= 0.10 && m.bottom >= 0.10 && m.left >= 0.08 && m.right >= 0.08,
    `the first view leaves ${JSON.stringify(m)} (fractions of the view) round the mesh`);
  await placeHandle(P);
  await dragTarget(P, 0, 13, -37);
  const cut = await P.page.evaluate(() => [...document.querySelectorAll('#handle-list input')]
    .filter((i) => i.scrollWidth > i.clientWidth + 1 || i.value.length * 6.4 > i.clientWidth).map((i) => `${i.value} (${i.clientWidth} px)`));
  check(!cut.length, `handle fields too narrow for their values: ${cut.join(', ')}`);
  return `margins ${JSON.stringify(Object.fromEntries(Object.entries(m).map(([k, v]) => [k, +v.toFixed(3)])))}; fields fit`;
};

// ---------------------------------------------------------------------------------------------

// ---------------------------------------------------------------------------------------------

await runCases('editor_ux_test', CASES);
