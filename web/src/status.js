// Feedback: the status line, the job line, the warnings and the metrics (pinned under the panel,
// so they are in sight at any scroll), the HUD over the view and the loss plot. The job's
// figures come from one place (jobFigures), so the HUD, the job line and the final message agree.
import { $, S, isRunning } from './state.js';
import { Plot } from './plot.js';
import * as sel from './selection.js';

export const plot = new Plot($('plot'));

let statusIsError = false;

export function status(msg, isError = false) {
  const el = $('status');
  el.textContent = msg;
  el.classList.toggle('err', isError);
  statusIsError = isError;
  if (isError) S.lastError = msg;
}

/** Clears the status line when it still shows `prefix…` (a message about something now gone). */
export function clearStatusAbout(prefix) {
  const el = $('status');
  if (el.textContent.startsWith(prefix)) status('');
}

export function statusShowsError() {
  return statusIsError;
}

/** The job's iteration and handle error: its final summary once it ended, else its latest
 *  progress line (the page's one source of these figures). */
export function jobFigures(j) {
  if (!j) return null;
  const s = j.done && j.summary ? j.summary : null;
  const p = s || (j === S.job ? S.lastProgress : null);
  return {
    iteration: s && s.iterations_done != null ? s.iterations_done : j.iteration,
    error: p ? p.max_handle_error_pct : null,
    loss: p ? p.loss : null,
    final: !!s,
  };
}

export function hud() {
  const lines = [];
  if (S.data) lines.push(`${S.data.path}  ${S.data.V} vertices, ${S.data.F} faces`);
  const j = S.job;
  if (j) {
    const f = jobFigures(j);
    lines.push(`job ${j.id} ${j.method}: ${shownStatus(j)}  iteration ${f.iteration}/${j.iterations ?? '?'}`);
    if (f.error != null) lines.push(`loss ${fmt(f.loss)}  handle error ${fmt(f.error)} % of diagonal${f.final ? ' (final)' : ''}`);
  }
  if (S.arap) {
    const s = S.arap.summary;
    lines.push(`ARAP job ${S.arap.id}: ${S.arap.status}` +
      (s && s.max_handle_error_pct != null ? `  handle error ${fmt(s.max_handle_error_pct)} % of diagonal` : ''));
  }
  if (S.view && S.view.showRest) lines.push('showing the rest pose (V)');
  if (S.modal) lines.push(S.modal.describe());
  $('hud').textContent = lines.join('\n');
  jobLine();
  renderWarnings();
  renderMetrics();
}

/** A job's status as far as the page knows it: a running job's is unknown while the server
 *  does not answer (issue 37, 5). */
function shownStatus(j) {
  return S.offline && isRunning(j) ? 'unknown (the server does not answer; retrying)' : j.status;
}

function jobLine() {
  const el = $('job-line');
  const j = S.job;
  if (S.offline) {
    el.textContent = j ? `job ${j.id} ${j.method}: ${shownStatus(j)}` : 'server unreachable: retrying…';
    el.className = 'err';
    return;
  }
  if (!j) {
    el.textContent = !S.data ? 'open a mesh' : S.handles.length ? 'no job yet: Run (Enter)' : 'no job yet: click the surface to add a handle, then Run (Enter)';
    el.className = 'muted';
    return;
  }
  const f = jobFigures(j);
  el.textContent = `job ${j.id} ${j.method}: ${j.status} · iteration ${f.iteration}/${j.iterations ?? '?'}` +
    (f.error != null ? ` · handle error ${fmt(f.error)} %` : '');
  el.className = j.status === 'failed' || j.status === 'lost' ? 'err' : '';
}

/** What the user should know before or after a run, each one line: the job's own warnings
 *  (as the server logged them), a region that no longer matches the running job, a mesh that
 *  nothing holds in place. */
export function currentWarnings() {
  const out = [];
  const j = S.job;
  if (j && j.warnings) for (const w of j.warnings) out.push(`job ${j.id}: ${w}`);
  if (S.arap && S.arap.warnings) for (const w of S.arap.warnings) out.push(`ARAP job ${S.arap.id}: ${w}`);
  if (S.selectionStale && j && isRunning(j)) out.push('region or mask changed since this job started: Run again to apply it');
  const a = anchorWarning();
  if (a) out.push(a);
  const u = unequalWarning();
  if (u) out.push(u);
  const o = outsideWarning();
  if (o) out.push(o);
  // Before any Run, as the job would say it (the job's own warning replaces it once it runs).
  if (S.unheldAreas && S.handles.length && !(j && j.warnings && j.warnings.some((w) => /component/.test(w)))) {
    out.push(`region: ${S.unheldAreas} painted area(s) without a handle: they stay put (each area with a handle is edited)`);
  }
  return out;
}

/** The ARAP result beside and the edit ran on different regions or masks (one was painted
 *  again between them): not a like-for-like comparison (issue 37, 8). */
function unequalWarning() {
  const j = S.job, r = S.arap;
  if (!j || !r || !j.region || !r.region) return null;
  if (sel.sameSet(j.region, r.region) && sel.sameSet(j.rigid, r.rigid)) return null;
  return `ARAP job ${r.id} and edit job ${j.id} ran on different regions or masks (painted again between them): ` +
    'not a like-for-like comparison; Run the edit again, then ARAP';
}

/** Handles outside a painted region: the server refuses them; said as soon as they are placed
 *  (the Grow button under the warnings offers to paint the region round them). */
function outsideWarning() {
  const out = S.data ? sel.outsideRegion(S.handles, S.region) : [];
  if (!out.length) return null;
  return `handle${out.length > 1 ? 's' : ''} ${out.map((i) => `#${i}`).join(', ')} outside the region: Run would refuse ` +
    `${out.length > 1 ? 'them' : 'it'}; "Grow the region to it" adds a sphere round each (or paint it, P)`;
}

/** Nothing anchors the mesh: the region has no boundary (all of it), no face is rigid and one
 *  handle pulls it, so the edit only translates it (DESIGN §1.1, whole-mesh edits). */
export function anchorWarning() {
  if (!S.data || S.handles.length !== 1) return null;
  const regionAll = !S.region.some((x) => x) || S.region.every((x) => x);
  const rigid = S.rigid.some((x) => x);
  if (!regionAll || rigid) return null;
  return 'nothing holds the mesh in place: with the whole mesh as the region, no rigid faces and one handle, ' +
    'Run only moves it; paint a region (P, O) or rigid faces (M), or add handles';
}

function renderWarnings() {
  const ul = $('warnings');
  const items = currentWarnings();
  $('grow-to-handles').hidden = !outsideWarning();
  const text = items.join('\n');
  if (ul.dataset.text === text) return;
  ul.dataset.text = text;
  ul.textContent = '';
  for (const w of items) {
    const li = document.createElement('li');
    li.textContent = w;
    ul.append(li);
  }
}

/** The result's quality beside its handle error: flipped faces and self-intersections (the
 *  metrics module's, docs/metrics.md), for the edit and the ARAP result. */
function renderMetrics() {
  const lines = [];
  const one = (name, m) => {
    if (!m) return;
    const he = m.handle_error || {}, si = m.self_intersections || {};
    const flips = m.flipped_faces ? m.flipped_faces.count : null;
    lines.push(`${name}: handle error ${fmt(he.max_pct)} % · flipped faces ${flips ?? '–'}` +
      (flips && name.startsWith('job') ? ' (magenta on the mesh)' : '') +
      ` · self-intersections ${si.after == null ? `– (${si.skipped || 'not measured'})` : si.after}` +
      (si.created ? ` (${si.created} new)` : ''));
  };
  if (S.job && S.metrics && S.metrics.id === S.job.id) one(`job ${S.job.id}`, S.metrics);
  if (S.arap && S.arapMetrics && S.arapMetrics.id === S.arap.id) one(`ARAP job ${S.arap.id}`, S.arapMetrics);
  const el = $('metrics');
  const text = lines.join('\n');
  if (el.textContent !== text) el.textContent = text;
}

export function fmt(x) {
  if (x == null || !Number.isFinite(x)) return '–';
  return Math.abs(x) >= 1e-3 && Math.abs(x) < 1e4 ? x.toPrecision(4) : x.toExponential(2);
}
