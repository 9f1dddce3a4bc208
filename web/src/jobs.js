// Jobs and their event stream: Run, Stop, the live target posts, the resumed job when the
// handles change (or a target is dragged after the job ended), reconnecting to a job after a
// reload or while the server is unreachable, Save, and the ARAP baseline beside.
import { getJSON, postJSON, getBinary, b64Uint32, dirname } from './api.js';
import { MeshView, textures } from './meshview.js';
import { $, S, logPush, isRunning } from './state.js';
import {
  arapGroup, requestRender, requestLiveRender, markMeshDirty, markArapDirty, frameCamera,
} from './scene.js';
import { status, hud, fmt, plot, jobFigures, statusShowsError, anchorWarning } from './status.js';
import { wire } from './wire.js';
import { currentSpec } from './form.js';
import { setShowArap } from './tools.js';
import { saveSession } from './session.js';
import { applySelectionDisplay } from './paint.js';

const TARGET_POST_MS = 33; // ~30 target updates a second while dragging
// A running job whose stream has said nothing for this long is asked for its status, and an
// answer that takes longer than PROBE_MS means the server does not answer (frozen or gone).
const SILENT_MS = 3000;
const PROBE_MS = 2500;

export function jobBody(method, resume) {
  const body = { spec: currentSpec(), method };
  const base = dirname(S.data.path);
  if (base) body.base = base;
  if (resume) body.resume = resume;
  return body;
}

export async function run() {
  if (!S.data) { status('open a mesh first', true); return; }
  if (!S.handles.length) { status('add a handle first: click the surface', true); return; }
  if (S.offline) { status('the server is unreachable (retrying every 2 s): Run once it is back', true); return; }
  if (S.job && isRunning(S.job)) { status('a job is running: Stop it first', true); return; }
  if (S.arap && isRunning(S.arap)) { status('the ARAP job is still running', true); return; }
  // Nothing holds the mesh (region "all", no mask, one handle): ask once; Run again runs it
  // (a change of the handles, region or mask asks again: changes.js).
  const a = anchorWarning();
  if (a && !S.runAnyway) {
    S.runAnyway = true;
    status(`${a}.\nRun again (Enter) to run it anyway`, true);
    return;
  }
  S.runAnyway = false;
  plot.clear();
  const t = performance.now();
  const job = await startEdit(null);
  if (job) logPush(S.runLog, { t, id: job.id });
}

export async function startEdit(resumeId) {
  const body = jobBody('edit', resumeId);
  let created;
  try {
    try {
      created = await postJSON('/api/jobs', body);
    } catch (e) {
      // The old job may still hold the mesh: stop it, then start the resumed one.
      if (e.status !== 409 || !resumeId) throw e;
      await cancelAndWait(S.job);
      created = await postJSON('/api/jobs', body);
    }
  } catch (e) {
    status(`Run: ${e.message}`, true);
    if (e.status === 0) waitForServer();
    return null;
  }
  return attachEdit(created, resumeId);
}

/** The page follows edit job `created` ({id, iterations, roi_vertices}) from now on: its
 *  stream, its frames, its end. */
function attachEdit(created, resumeId, { reconnected = false } = {}) {
  const old = S.job;
  if (old && !old.done) {
    // The resumed job replaces it (the server may have stopped it already).
    if (old.es) old.es.close();
    old.done = true;
    old.status = 'replaced';
    postJSON(`/api/jobs/${old.id}/cancel`, {}).catch(() => {});
  }
  const job = {
    id: created.id, method: 'edit', status: 'loading', iteration: 0,
    iterations: created.iterations,
    roi: created.roi_vertices ? b64Uint32(created.roi_vertices) : null,
    handles: S.handles.map((h) => ({ face: h.face, bary: h.bary.slice() })),
    region: S.region.slice(), rigid: S.rigid.slice(),
    resumedFrom: resumeId, done: false, warnings: created.warnings || [],
  };
  S.job = job;
  applySelectionDisplay();  // the last result's flipped faces are not this job's
  if (!reconnected) S.jobsStarted++;
  S.selectionStale = false;
  S.lastProgress = null;
  S.resumeWanted = false;
  if (resumeId) plot.nextJob();
  $('stop-btn').disabled = false;
  $('save-btn').disabled = true;
  $('run-btn').disabled = true;
  status(reconnected ? `reconnected to job ${job.id} (still running on the server)`
    : resumeId ? `job ${job.id} resumes from ${resumeId}` : `job ${job.id} started`);
  saveSession();
  listen(job, {
    frame: (d) => {
      if (!job.roi) return;
      job.iteration = Math.max(job.iteration, d.iteration ?? 0);
      job.frameWanted = Math.max(job.frameWanted ?? -1, d.iteration ?? 0);
      pullFrame(job);
    },
    progress: (d) => {
      S.lastProgress = d;
      logPush(S.progressLog, { t: performance.now(), id: job.id, iteration: d.iteration, max_handle_error_pct: d.max_handle_error_pct });
      job.iteration = Math.max(job.iteration, d.iteration ?? 0);
      if ((d.iteration ?? 0) > (job.plotted ?? -1)) {
        plot.add(d);
        job.plotted = d.iteration ?? 0;
      }
      requestLiveRender();
    },
    start: (d) => {
      job.status = 'running';
      // The loss curve from the job's first iteration, however late this stream opened (a short
      // job may be hundreds of iterations in); a stream opened again adds only what is new.
      for (const [iteration, loss, err] of d.history || []) {
        if (iteration <= (job.plotted ?? -1)) continue;
        plot.add({ iteration, loss, max_handle_error_pct: err });
        job.plotted = iteration;
      }
      if (d.warnings) job.warnings = d.warnings;
      if (d.roi_vertices) job.roi = b64Uint32(d.roi_vertices);
      if (d.iterations) job.iterations = d.iterations;
      if (!job.roi) return;
      // Vertices outside this job's ROI do not move in it.
      const inRoi = new Uint8Array(S.data.V);
      for (const v of job.roi) inRoi[v] = 1;
      const cur = S.view.current, rest = S.data.rest;
      for (let v = 0; v < S.data.V; v++) {
        if (!inRoi[v]) { cur[3 * v] = rest[3 * v]; cur[3 * v + 1] = rest[3 * v + 1]; cur[3 * v + 2] = rest[3 * v + 2]; }
      }
      markMeshDirty();
      requestRender();
    },
    preview: (d) => {
      const img = $('preview');
      img.src = `data:image/png;base64,${d.png}`;
      img.hidden = false;
    },
    done: async (d) => {
      if (S.job !== job) return;
      if (d.status !== 'lost') try {
        const buf = await getBinary(`/api/jobs/${job.id}/vertices?format=f32`);
        const P = new Float32Array(buf);
        if (P.length === S.view.current.length) { S.view.current.set(P); markMeshDirty(); }
      } catch (e) {
        if (S.job === job) status(`job ${job.id}: ${e.message}`, true);
      }
      // A resumed job may have replaced this one while its result was fetched: the buttons,
      // the status and the metrics are the new job's then (issue 37, 2).
      if (S.job !== job) return;
      $('stop-btn').disabled = true;
      $('run-btn').disabled = false;
      $('save-btn').disabled = !(d.status === 'done' || d.status === 'stopped');
      const f = jobFigures(job);
      if (d.status === 'failed' || d.status === 'lost') status(`job ${job.id} ${d.status}: ${d.error}`, true);
      else {
        status(`job ${job.id} ${d.status}: ${f.iteration} iterations, handle error ${fmt(f.error)} % of diagonal` +
          (d.summary && d.summary.flipped_faces ? `, ${d.summary.flipped_faces} flipped faces` : '') +
          '\ndrag a target to go on from this pose');
        fetchMetrics(job, 'metrics');
      }
      saveSession();
      requestRender();
      if ($('arap-auto').checked && d.status !== 'failed' && d.status !== 'lost') runArap();
    },
  });
  return job;
}

/** Fetches the job's latest ROI positions while the stream announces newer frames than the page
 * shows: one request at a time, so a page that renders slowly skips frames instead of queueing
 * them (the stream itself carries only their iterations). */
async function pullFrame(job) {
  if (job.pulling) return;
  job.pulling = true;
  try {
    while (!job.done && job.frameWanted > (job.frameShown ?? -1)) {
      const wanted = job.frameWanted;
      const res = await fetch(`/api/jobs/${job.id}/frame`, { cache: 'no-store' });
      if (!res.ok || job.done) break;
      const iteration = Number(res.headers.get('X-Iteration'));
      const positions = new Float32Array(await res.arrayBuffer());
      if (job.done) break;
      job.frameShown = Math.max(iteration, wanted);  // the latest frame, at least the one announced
      if (positions.length !== job.roi.length * 3) break;
      S.view.setRoiPositions(job.roi, positions);
      S.framesReceived++;
      S.lastFrameTime = performance.now();
      logPush(S.frameLog, { t: S.lastFrameTime, iteration });
      markMeshDirty();
      requestLiveRender();
    }
  } catch { /* the job went away; its done event says how */ }
  job.pulling = false;
}

/** Opens the job's event stream; `on` maps event names to handlers of the parsed data. */
function listen(job, on) {
  const es = new EventSource(`/api/jobs/${job.id}/events?positions=0`);
  job.es = es;
  job.on = on;
  job.heard = performance.now();
  for (const name of ['start', 'progress', 'frame', 'preview']) {
    es.addEventListener(name, (ev) => {
      job.heard = performance.now();
      if (job.done) return;
      let d;
      try { d = JSON.parse(ev.data); } catch { return; }
      on[name] && on[name](d);
      hud();
    });
  }
  es.addEventListener('done', (ev) => {
    es.close();
    let d = {};
    try { d = JSON.parse(ev.data); } catch { /* keep {} */ }
    finish(job, d, on);
  });
  es.onerror = () => {
    // The stream broke without `done` (server gone, or the job unknown): ask for the status.
    if (job.done || job.es !== es) return;
    es.close();
    checkJob(job, on);
  };
}

/** After a broken stream: the job's status decides. Unreachable server: say so and retry
 *  every 2 s; back with the job running: listen again; the job gone (the server restarted):
 *  say so. */
async function checkJob(job, on, attempt = 0) {
  if (job.done) return;
  let st;
  try {
    st = await getJSON(`/api/jobs/${job.id}`, { timeoutMs: PROBE_MS });
  } catch (e) {
    if (e.status === 0) {
      if (!S.offline) {
        S.offline = true;
        status(`${e.message}: job ${job.id} may still run there; retrying every 2 s…`, true);
        hud();
      }
      setTimeout(() => checkJob(job, on, attempt + 1), 2000);
      return;
    }
    const wasOffline = S.offline;
    S.offline = false;
    if (e.status === 404) {
      finish(job, { status: 'lost', error: wasOffline
        ? `the server is back, but without job ${job.id} (it was restarted): Run again`
        : `job ${job.id} is no longer on the server: Run again`, summary: null }, on);
    } else {
      finish(job, { status: 'failed', error: e.message, summary: null }, on);
    }
    return;
  }
  if (S.offline) {
    S.offline = false;
    status(`the server is back: job ${job.id} is ${st.status}`);
    wire.filesChanged();
  }
  if (!['loading', 'running'].includes(st.status)) {
    finish(job, { status: st.status, error: st.error, summary: st.summary, warnings: st.warnings }, on);
  } else {
    // Still running: a new stream (after a pause, so a stream that keeps breaking cannot spin).
    setTimeout(() => { if (!job.done) listen(job, on); }, attempt ? 0 : 300);
  }
}

/** A stream that stays silent while its job runs: the server may be frozen (a stopped process
 *  keeps its connections open, so the stream never breaks). Ask for the job's status; no answer
 *  makes it a broken stream (checkJob: unreachable, retrying). */
async function probeSilent(job) {
  if (job.done || job.probing || S.offline || performance.now() - job.heard < SILENT_MS) return;
  job.probing = true;
  try {
    await getJSON(`/api/jobs/${job.id}`, { timeoutMs: PROBE_MS });
    job.heard = performance.now();
  } catch (e) {
    if (e.status === 0 && !job.done && job.es) {
      job.es.close();
      checkJob(job, job.on);
    }
  } finally {
    job.probing = false;
  }
}
setInterval(() => { for (const j of [S.job, S.arap]) if (j && isRunning(j) && j.on) probeSilent(j); }, 1000);

/** After a request that never reached the server with no job to follow: asks every 2 s, and
 *  says when it is back (the error about it is then out of date). */
let waiting = false;
async function waitForServer() {
  if (waiting) return;
  waiting = true;
  S.offline = true;
  hud();
  for (;;) {
    await new Promise((r) => setTimeout(r, 2000));
    try { await getJSON('/api/files', { timeoutMs: PROBE_MS }); break; } catch (e) { if (e.status !== 0) break; }
  }
  waiting = false;
  S.offline = false;
  if (statusShowsError()) status('the server is back: Run (Enter) again');
  wire.filesChanged();
  hud();
}

/** GET /api/jobs/ID/metrics into S[key] (the flipped faces and self-intersections shown beside
 *  the handle error). */
async function fetchMetrics(job, key) {
  try {
    const m = await getJSON(`/api/jobs/${job.id}/metrics`);
    S[key] = m;
    if (key === 'metrics') applySelectionDisplay();
  } catch (e) {
    S[key] = null;
    if (e.status === 0) status(`job ${job.id}: metrics: ${e.message}`, true);
  }
  hud();
}

/** After a reload: follows the job the last session ran on this mesh, if the server still has
 *  it — running: listen again; ended while away: show its result (Save keeps it). */
export async function reconnect(id, handles) {
  let st;
  try {
    st = await getJSON(`/api/jobs/${id}`);
  } catch {
    return false;
  }
  if (st.method !== 'edit' || !S.data || st.mesh !== S.data.path.split('/').pop()) return false;
  if (['loading', 'running'].includes(st.status)) {
    attachEdit({ id: st.id, iterations: st.iterations, roi_vertices: null, warnings: st.warnings }, st.resumed_from, { reconnected: true });
    if (handles) S.job.handles = handles.map((h) => ({ face: h.face, bary: h.bary.slice() }));
    return true;
  }
  if (!['done', 'stopped'].includes(st.status)) return false;
  const job = {
    id: st.id, method: 'edit', status: st.status, iteration: st.iteration, iterations: st.iterations,
    summary: st.summary, warnings: st.warnings || [], done: true, roi: null,
    handles: (handles || S.handles).map((h) => ({ face: h.face, bary: h.bary.slice() })),
    region: S.region.slice(), rigid: S.rigid.slice(),
  };
  S.job = job;
  try {
    const P = new Float32Array(await getBinary(`/api/jobs/${job.id}/vertices?format=f32`));
    if (P.length === S.view.current.length) { S.view.current.set(P); markMeshDirty(); }
  } catch { /* the status still says what it was */ }
  $('save-btn').disabled = false;
  const f = jobFigures(job);
  status(`job ${job.id} ended while the page was away (${job.status}): ${f.iteration} iterations, handle error ${fmt(f.error)} % of diagonal; Save keeps it`);
  fetchMetrics(job, 'metrics');
  requestRender();
  hud();
  return true;
}

/** A target moved after the edit ended: go on from the job's pose (a job resumed from its
 *  parameters), once the drag or the G / R / S is over. */
export function resumeAfterEnd() {
  const j = S.job;
  if (!j || !j.done || j.method !== 'edit' || !['done', 'stopped'].includes(j.status)) return;
  if (S.arap && isRunning(S.arap)) { status('the ARAP job is still running: Run again once it ends', true); return; }
  S.resumeWanted = false;
  startEdit(j.id);
}

function finish(job, d, on) {
  if (job.done) return;
  job.done = true;
  job.status = d.status || 'done';
  job.summary = d.summary;
  job.error = d.error;
  if (d.warnings) job.warnings = d.warnings;
  for (const w of job.waiters || []) w();
  job.waiters = [];
  on.done && on.done(d);
  hud();
}

function waitDone(job, ms = 15000) {
  if (!job || job.done) return Promise.resolve();
  return new Promise((resolve) => {
    (job.waiters ||= []).push(resolve);
    setTimeout(resolve, ms);
  });
}

async function cancelAndWait(job) {
  if (!job) return;
  try { await postJSON(`/api/jobs/${job.id}/cancel`, {}); } catch { /* already over */ }
  await waitDone(job);
}

export async function resumeJob() {
  const old = S.job;
  if (!old || old.restarting) return;
  old.restarting = true;
  const job = await startEdit(old.id);
  if (!job) old.restarting = false;
}

export async function stopJob() {
  const j = S.job;
  if (!j || !isRunning(j)) return;
  try {
    await postJSON(`/api/jobs/${j.id}/cancel`, {});
    status(`stopping job ${j.id}…`);
  } catch (e) {
    status(`Stop: ${e.message}`, true);
  }
}

// Target changes while a job runs: the latest targets, at most ~30 posts a second, one at a time.
const poster = { inflight: false, pending: false, last: 0, timer: null };

/** A target change not yet answered by the server. */
export function targetsPending() {
  return poster.pending || poster.inflight || !!poster.timer;
}

export function targetsChanged() {
  poster.pending = true;
  pumpTargets();
}

export function flushTargets() {
  if (poster.timer) { clearTimeout(poster.timer); poster.timer = null; poster.last = 0; }
  pumpTargets();
  if (S.resumeWanted) resumeAfterEnd();
}

async function pumpTargets() {
  const j = S.job;
  if (!j || !isRunning(j) || j.method !== 'edit') { poster.pending = false; return; }
  if (poster.inflight || !poster.pending) return;
  const wait = TARGET_POST_MS - (performance.now() - poster.last);
  if (wait > 0) {
    if (!poster.timer) poster.timer = setTimeout(() => { poster.timer = null; pumpTargets(); }, wait);
    return;
  }
  poster.pending = false;
  poster.inflight = true;
  poster.last = performance.now();
  try {
    const sent = performance.now();
    const r = await postJSON(`/api/jobs/${j.id}/targets`, { targets: S.handles.map((h) => h.target) });
    S.targetPosts++;
    logPush(S.targetLog, { t: sent, answered: performance.now(), iteration: r && r.iteration });
  } catch (e) {
    if (!j.done) status(`targets: ${e.message}`, true);
  } finally {
    poster.inflight = false;
    pumpTargets();
  }
}

export async function saveJob() {
  const j = S.job;
  if (!j || !j.done || !['done', 'stopped'].includes(j.status)) {
    status('nothing to save: run an edit and let it finish or stop it', true);
    return;
  }
  try {
    const r = await postJSON(`/api/jobs/${j.id}/save`, {});
    S.lastSaved = r;
    S.dirty = false;
    status(`saved ${r.mesh}\nand ${r.spec}`);
    wire.filesChanged();
  } catch (e) {
    status(`Save: ${e.message}`, true);
  }
}

export async function runArap() {
  if (!S.data || !S.handles.length) { status('ARAP: add a handle first', true); return; }
  if (S.job && isRunning(S.job)) { status('ARAP runs after the edit: Stop it first', true); return; }
  if (S.arap && isRunning(S.arap)) return;
  let created;
  try {
    created = await postJSON('/api/jobs', jobBody('arap', null));
  } catch (e) {
    status(`ARAP: ${e.message}`, true);
    return;
  }
  const job = {
    id: created.id, method: 'arap', status: 'loading', iteration: 0, done: false, warnings: created.warnings || [],
    handles: S.handles.map((h) => ({ face: h.face, bary: h.bary.slice(), target: h.target.slice() })),
    region: S.region.slice(), rigid: S.rigid.slice(),
  };
  S.arapMetrics = null;
  S.arap = job;
  hud();
  listen(job, {
    start: () => { job.status = 'running'; },
    done: async (d) => {
      if (S.arap !== job) return;
      if (d.status === 'failed' || d.status === 'lost') { status(`ARAP job ${job.id} ${d.status}: ${d.error}`, true); return; }
      fetchMetrics(job, 'arapMetrics');
      try {
        const P = new Float32Array(await getBinary(`/api/jobs/${job.id}/vertices?format=f32`));
        if (S.arap !== job) return;
        if (!S.arapView) {
          S.arapView = new MeshView(S.data, textures);
          S.arapView.setFlat($('flat').checked);
          arapGroup.add(S.arapView.mesh);
        }
        S.arapView.current.set(P);
        S.arapView.showRest = S.view.showRest;
        S.arapView.setTint(S.region, S.rigid);
        markArapDirty();
        const first = !$('show-arap').checked;
        setShowArap(true);
        if (first) frameCamera();
        status(`ARAP job ${job.id} ${d.status}: shown beside (Shift+V toggles)`);
      } catch (e) {
        status(`ARAP: ${e.message}`, true);
      }
    },
  });
}
