// The editable state kept per mesh in the browser's local storage, so a reload (or a closed
// tab) loses nothing (issue 29, point 7): handles and the selection, the region and the
// rigidity mask, the form, the tools, the camera, and the job that was running (the page
// reconnects to it). Keyed by the server's root and the mesh's path; docs/serve.md says what is
// kept.
import * as sel from './selection.js';
import { $, S } from './state.js';

const PREFIX = 'dragd3d.session.v1:';
// The form's fields, by element id (the weights by their data-w name).
const FIELDS = ['mode', 'prior', 'prompt', 'negative', 'model', 'views', 'resolution', 'iterations',
  'learning-rate', 'lr-decay', 'seed', 'sphere-radius'];
const CHECKS = ['arap-auto', 'flat', 'xray'];

// Set by the scene (camera state) and the jobs module, so this module needs neither.
export const sessionHooks = { camera: () => null, setCamera: () => {} };

function rootKey() {
  return S.files ? S.files.root : '';
}

export function sessionKey(path) {
  return `${PREFIX}${rootKey()}:${path}`;
}

/** The form as it stands (raw strings, as typed). */
export function formValues() {
  const out = {};
  for (const id of FIELDS) out[id] = $(id).value;
  for (const id of CHECKS) out[id] = $(id).checked;
  for (const input of document.querySelectorAll('#weights input')) out[`w:${input.dataset.w}`] = input.value;
  return out;
}

export function setFormValues(v) {
  if (!v) return;
  for (const id of FIELDS) if (typeof v[id] === 'string') $(id).value = v[id];
  for (const id of CHECKS) if (typeof v[id] === 'boolean') $(id).checked = v[id];
  for (const input of document.querySelectorAll('#weights input')) {
    const k = `w:${input.dataset.w}`;
    if (typeof v[k] === 'string') input.value = v[k];
  }
}

let suspended = 0;
/** While `fn` runs (a restore, an open), changes are not written back. */
export async function withoutSaving(fn) {
  suspended++;
  try { return await fn(); } finally { suspended--; }
}

export function saveSession() {
  if (!S.data || suspended || !S.ready) return;
  const j = S.job && S.job.method === 'edit' ? S.job : null;
  const st = {
    mesh: S.data.path,
    saved: Date.now(),
    handles: S.handles.map((h) => ({ face: h.face, bary: h.bary, target: h.target })),
    selected: S.selected,
    picked: [...S.picked],
    region: sel.toRuns(S.region),
    rigid: sel.toRuns(S.rigid),
    faces: S.data.F,
    form: formValues(),
    tool: S.tool, paintTarget: S.paintTarget, brushPx: S.brushPx, erase: S.erase,
    camera: sessionHooks.camera(),
    extra: S.extra,
    specPath: S.specPath,
    dirty: S.dirty,
    job: j ? { id: j.id, handles: j.handles } : null,
  };
  try {
    localStorage.setItem(sessionKey(S.data.path), JSON.stringify(st));
    localStorage.setItem(`${PREFIX}${rootKey()}:last`, S.data.path);
  } catch { /* storage full or off: the page works without it */ }
}

let timer = null;
/** saveSession within a quarter of a second (many changes, one write). */
export function saveSessionSoon() {
  if (timer || suspended) return;
  timer = setTimeout(() => { timer = null; saveSession(); }, 250);
}

/** The kept state of mesh `path` (with `faceCount` faces), or null. */
export function loadSession(path, faceCount) {
  try {
    const st = JSON.parse(localStorage.getItem(sessionKey(path)));
    if (!st || st.mesh !== path || st.faces !== faceCount || !Array.isArray(st.handles)) return null;
    return st;
  } catch {
    return null;
  }
}

/** The mesh the page had open last under this root, or null. */
export function lastMesh() {
  try { return localStorage.getItem(`${PREFIX}${rootKey()}:last`); } catch { return null; }
}
