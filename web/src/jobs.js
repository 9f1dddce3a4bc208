// Jobs and their event stream: Run, Stop, the live target posts, the resumed job when the
// handles change, Save, and the ARAP baseline beside.
import { getJSON, postJSON, getBinary, b64Uint32, dirname } from './api.js';
import { MeshView } from './meshview.js';
import { $, S, logPush, isRunning } from './state.js';
import {
  arapGroup, requestRender, requestLiveRender, markMeshDirty, markArapDirty, frameCamera,
} from './scene.js';
import { status, hud, fmt, plot } from './status.js';
import { textures, loadFiles } from './files.js';
import { currentSpec } from './specio.js';
import { setShowArap } from './input.js';

const TARGET_POST_MS = 33; // ~30 target updates a second while dragging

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
  if (S.job && isRunning(S.job)) { status('a job is running: Stop it first', true); return; }
  if (S.arap && isRunning(S.arap)) { status('the ARAP job is still running', true); return; }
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
    return null;
  }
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
    resumedFrom: resumeId, done: false,
  };
  S.job = job;
  S.jobsStarted++;
  S.selectionStale = false;
  S.lastProgress = null;
  if (resumeId) plot.nextJob();
  $('stop-btn').disabled = false;
  $('save-btn').disabled = true;
  $('run-btn').disabled = true;
  status(resumeId ? `job ${job.id} resumes from ${resumeId}` : `job ${job.id} started`);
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
      plot.add(d);
      requestLiveRender();
    },
    start: (d) => {
      job.status = 'running';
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
      try {
        const buf = await getBinary(`/api/jobs/${job.id}/vertices?format=f32`);
        const P = new Float32Array(buf);
        if (P.length === S.view.current.length) { S.view.current.set(P); markMeshDirty(); }
      } catch (e) {
        status(`job ${job.id}: ${e.message}`, true);
      }
      $('stop-btn').disabled = true;
      $('run-btn').disabled = false;
      $('save-btn').disabled = !(d.status === 'done' || d.status === 'stopped');
      const s = d.summary;
      if (d.status === 'failed') status(`job ${job.id} failed: ${d.error}`, true);
      else status(`job ${job.id} ${d.status}` + (s ? `: ${s.iterations_done ?? ''} iterations, handle error ${fmt(s.max_handle_error_pct)} % of diagonal` : ''));
      requestRender();
      if ($('arap-auto').checked && d.status !== 'failed') runArap();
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
  for (const name of ['start', 'progress', 'frame', 'preview']) {
    es.addEventListener(name, (ev) => {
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
  es.onerror = async () => {
    // The stream broke without `done` (server gone, or the job unknown): ask for the status.
    if (job.done) return;
    try {
      const st = await getJSON(`/api/jobs/${job.id}`);
      if (!['loading', 'running'].includes(st.status)) {
        es.close();
        finish(job, { status: st.status, error: st.error, summary: st.summary }, on);
      }
    } catch (e) {
      es.close();
      finish(job, { status: 'failed', error: e.message, summary: null }, on);
    }
  };
}

function finish(job, d, on) {
  if (job.done) return;
  job.done = true;
  job.status = d.status || 'done';
  job.summary = d.summary;
  job.error = d.error;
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
    status(`saved ${r.mesh}\nand ${r.spec}`);
    loadFiles().catch(() => {});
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
  const job = { id: created.id, method: 'arap', status: 'loading', iteration: 0, done: false };
  S.arap = job;
  hud();
  listen(job, {
    start: () => { job.status = 'running'; },
    done: async (d) => {
      if (S.arap !== job) return;
      if (d.status === 'failed') { status(`ARAP job ${job.id} failed: ${d.error}`, true); return; }
      try {
        const P = new Float32Array(await getBinary(`/api/jobs/${job.id}/vertices?format=f32`));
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
        status(`ARAP job ${job.id} ${d.status}: shown beside (A toggles)`);
      } catch (e) {
        status(`ARAP: ${e.message}`, true);
      }
    },
  });
}
