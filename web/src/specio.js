// Specs: open one from the server, import a local file, export the page's; the form that holds
// the spec's other fields.
import { getJSON, postJSON, q, dirname, basename } from './api.js';
import { decodeMesh } from './meshview.js';
import * as sel from './selection.js';
import { specStem } from './spec.js';
import { markMeshDirty, requestRender } from './scene.js';
import { $, S, isRunning } from './state.js';
import { status } from './status.js';
import { applyForm, currentSpec } from './form.js';
import { openMesh } from './files.js';
import { history } from './history.js';
import { afterStateChange } from './changes.js';

export async function openSpec(path) {
  if (S.job && isRunning(S.job)) {
    status('stop the running job before opening a spec', true);
    return;
  }
  try {
    const r = await getJSON(`/api/spec?path=${q(path)}`);
    if (!S.data || S.data.path !== r.mesh) {
      if (!(await openMesh(r.mesh, { restore: false }))) return;
    }
    applyResolved(r.spec, r.resolved || {}, dirname(r.path), r.path);
    $('spec-select').value = path;
    const shown = await showSavedResult(r.spec, r.path);
    status(`opened ${path}: ${S.handles.length} handle(s), region ${sel.count(S.region) || 'all'}, mask ${sel.count(S.rigid)} faces` +
      (r.spec.target_schedule ? '; the targets are the last ones dragged (target_schedule)' : '') +
      (shown ? `; showing the saved result ${shown} (V: the rest pose)` : ''));
  } catch (e) {
    status(`${path}: ${e.message}`, true);
  }
}

/** The page's state from a spec the server resolved: handles at their final targets (the last
 *  target_schedule entry's, what produced a saved mesh), region, mask, form; the rest pose. */
function applyResolved(spec, res, specDir, specPath) {
  history.push();
  const finals = res.final_targets || [];
  S.handles = (res.handles || []).map((h, i) => ({
    face: h.face, bary: h.barycentric.slice(), target: (finals[i] || h.target).slice(),
  }));
  S.region = res.region_faces === 'all' || !res.region_faces ? new Uint8Array(S.data.F) : sel.fromList(res.region_faces, S.data.F);
  S.rigid = sel.fromList(res.rigid_faces || [], S.data.F);
  applyForm(spec, specDir, dirname(S.data.path));
  if (res.iterations != null) $('iterations').value = res.iterations;
  S.specPath = specPath;
  S.selected = S.handles.length ? 0 : -1;
  S.picked = new Set(S.selected >= 0 ? [0] : []);
  // A new spec is drawn on the rest pose, not on the previous job's result.
  if (S.job && S.job.done) S.job = null;
  S.metrics = null;
  S.view.current.set(S.data.rest);
  markMeshDirty();
  afterStateChange();
}

/** A spec that `dragd3d serve` saved sits beside its mesh (<stem>.spec.json, <stem>.<ext>):
 *  shows that mesh as the current pose. Returns its path, or null. */
async function showSavedResult(spec, specPath) {
  if (!specPath || !/^saved by dragd3d serve/.test(String(spec.description || ''))) return null;
  const stem = specPath.replace(/\.spec\.json$/i, '');
  const ext = S.data.path.slice(S.data.path.lastIndexOf('.'));
  const saved = `${stem}${ext}`;
  if (!S.files || !S.files.meshes.includes(saved)) return null;
  try {
    const m = decodeMesh(await getJSON(`/api/mesh?path=${q(saved)}`));
    if (m.rest.length !== S.view.current.length) return null;
    S.view.current.set(m.rest);
    markMeshDirty();
    requestRender();
    return saved;
  } catch {
    return null;
  }
}

export async function importSpecFile(file) {
  let spec;
  try {
    spec = JSON.parse(await file.text());
  } catch (e) {
    status(`${file.name}: not JSON (${String(e.message).split('\n')[0]})`, true);
    return;
  }
  if (!spec || typeof spec !== 'object' || Array.isArray(spec)) {
    status(`${file.name}: expected the edit specification (a JSON object)`, true);
    return;
  }
  if (S.job && isRunning(S.job)) { status('stop the running job before importing', true); return; }
  // The file's folder is unknown here: find its mesh among the root's meshes by path, then by
  // name (the current mesh first).
  const meshes = S.files ? S.files.meshes : [];
  const ref = typeof spec.mesh === 'string' ? spec.mesh : '';
  let mesh = meshes.find((m) => m === ref.replace(/^\.\//, ''));
  if (!mesh && S.data && ref && basename(S.data.path) === basename(ref)) mesh = S.data.path;
  if (!mesh && ref) mesh = meshes.find((m) => basename(m) === basename(ref));
  if (ref && !mesh) { status(`${file.name}: mesh = "${ref}": not under the served folder`, true); return; }
  // The server's own parser checks it (POST /api/spec/resolve), before anything changes here.
  const checked = { ...spec };
  const base = mesh ? dirname(mesh) : (S.data ? dirname(S.data.path) : '');
  if (mesh) checked.mesh = basename(mesh);
  let r;
  try {
    r = await postJSON('/api/spec/resolve', { spec: checked, base, name: file.name });
  } catch (e) {
    // The parser's message names the file already.
    status(e.message.startsWith(`${file.name}:`) ? e.message : `${file.name}: ${e.message}`, true);
    return;
  }
  if (!S.data || S.data.path !== r.mesh) { if (!(await openMesh(r.mesh, { restore: false }))) return; }
  applyResolved(spec, r.resolved, dirname(r.mesh), null);
  status(`imported ${file.name}: ${S.handles.length} handle(s), region ${sel.count(S.region) || 'all'}, mask ${sel.count(S.rigid)} faces`);
}

export function exportSpec() {
  if (!S.data) return;
  const spec = currentSpec();
  const text = JSON.stringify(spec, null, 2) + '\n';
  const a = document.createElement('a');
  a.href = URL.createObjectURL(new Blob([text], { type: 'application/json' }));
  a.download = `${specStem(S.data.path)}-editor.spec.json`;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  S.dirty = false;
  status(`exported ${a.download}: save it next to ${basename(S.data.path)} and run\n` +
    `dragd3d edit ${a.download}`);
}
