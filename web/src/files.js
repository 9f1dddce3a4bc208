// Files: the root's meshes and specs in the menus, and opening a mesh (with the state the last
// session left on it, from local storage).
import { getJSON, q, basename } from './api.js';
import { MeshView, decodeMesh, textures } from './meshview.js';
import * as sel from './selection.js';
import { $, S, isRunning } from './state.js';
import { meshGroup, arapGroup, transform, frameCamera } from './scene.js';
import { status, hud, plot } from './status.js';
import { history } from './history.js';
import { countUnheldAreas } from './changes.js';
import { applySelectionDisplay } from './paint.js';
import { rebuildHandles } from './handles.js';
import { loadSession, setFormValues, saveSession, sessionHooks } from './session.js';
import { reconnect } from './jobs.js';
import { setTool, setPaintTarget, setBrush, setErase, setXray } from './tools.js';
import { updateWeightPlaceholders } from './form.js';

export async function loadFiles() {
  S.files = await getJSON('/api/files');
  fillSelect($('mesh-select'), S.files.meshes, '— choose a mesh —');
  fillSelect($('spec-select'), S.files.specs, '— open a spec —');
  return S.files;
}

function fillSelect(select, items, placeholder) {
  const keep = select.value;
  select.textContent = '';
  const o = document.createElement('option');
  o.value = ''; o.textContent = placeholder;
  select.append(o);
  for (const it of items) {
    const e = document.createElement('option');
    e.value = it; e.textContent = it;
    select.append(e);
  }
  if (items.includes(keep)) select.value = keep;
}

function restoreSession(st) {
  const F = S.data.F;
  S.handles = st.handles.filter((h) => Number.isInteger(h.face) && h.face >= 0 && h.face < F)
    .map((h) => ({ face: h.face, bary: h.bary.slice(0, 3), target: h.target.slice(0, 3) }));
  S.selected = Math.min(st.selected ?? -1, S.handles.length - 1);
  S.picked = new Set((st.picked || []).filter((i) => i < S.handles.length));
  if (S.selected >= 0) S.picked.add(S.selected);
  S.region = sel.fromRuns(st.region || [], F);
  S.rigid = sel.fromRuns(st.rigid || [], F);
  S.extra = st.extra || {};
  S.specPath = st.specPath || null;
  S.dirty = !!st.dirty;
  setFormValues(st.form);
  updateWeightPlaceholders();
  if (st.tool) setTool(st.tool);
  if (st.paintTarget) setPaintTarget(st.paintTarget);
  if (st.brushPx) setBrush(st.brushPx);
  setErase(!!st.erase);
  setXray($('xray').checked);
  S.view.setFlat($('flat').checked);
  if (st.camera) sessionHooks.setCamera(st.camera);
}

/** Opens mesh `path`; `restore` false: without the state kept from the last session (a spec
 *  is about to set it). */
export async function openMesh(path, { restore = true } = {}) {
  if (S.job && isRunning(S.job)) {
    status('stop the running job before opening another mesh', true);
    $('mesh-select').value = S.data ? S.data.path : '';
    return false;
  }
  S.ready = false;
  S.loading = true;
  status(`loading ${path}…`);
  try {
    const payload = await getJSON(`/api/mesh?path=${q(path)}`);
    const data = decodeMesh(payload);
    if (S.view) { meshGroup.remove(S.view.mesh); S.view.dispose(); }
    if (S.arapView) { arapGroup.remove(S.arapView.mesh); S.arapView.dispose(); S.arapView = null; }
    transform.detach();
    S.data = data;
    S.view = new MeshView(data, textures);
    S.view.setFlat($('flat').checked);
    meshGroup.add(S.view.mesh);
    S.vf = sel.vertexFaces(data.faces, data.V);
    S.handles = [];
    S.selected = -1;
    S.picked = new Set();
    S.metrics = null;
    S.arapMetrics = null;
    S.dirty = false;
    S.region = new Uint8Array(data.F);
    S.rigid = new Uint8Array(data.F);
    S.extra = {};
    S.specPath = null;
    S.job = null;
    S.arap = null;
    $('show-arap').checked = false;
    $('show-rest').checked = false;
    $('save-btn').disabled = true;
    history.clear();
    plot.clear();
    $('sphere-radius').value = (0.1 * data.diagonal).toPrecision(3);
    $('mesh-select').value = path;
    $('prompt').placeholder = `e.g. "a ${basename(path).replace(/\.[^.]+$/, '').replace(/[_\-.]+/g, ' ')}" (what the prior sees)`;
    frameCamera();
    const kept = restore ? loadSession(path, data.F) : null;
    if (kept) restoreSession(kept);
    countUnheldAreas();
    applySelectionDisplay();
    rebuildHandles();
    const bad = nonFiniteVertices(data.rest);
    status(`${path}: ${data.V} vertices, ${data.F} faces` + (kept ? `; restored the last session's ${S.handles.length} handle(s), region, mask, form and view` : '') +
      (bad ? `\n${bad} vertex${bad > 1 ? 'es have' : ' has'} a NaN or infinite coordinate (first: vertex ${firstNonFinite(data.rest)}): ` +
        'an edit of this mesh fails; `dragd3d info` lists them' : ''), bad > 0);
    S.ready = true;
    if (kept && kept.job && kept.job.id) await reconnect(kept.job.id, kept.job.handles);
    saveSession();
    return true;
  } catch (e) {
    status(`${path}: ${e.message}`, true);
    $('mesh-select').value = S.data ? S.data.path : '';  // the menu names the mesh still shown
    return false;
  } finally {
    S.loading = false;
    hud();
  }
}

function firstNonFinite(P) {
  for (let i = 0; i < P.length; i++) if (!Number.isFinite(P[i])) return Math.floor(i / 3);
  return -1;
}

/** How many vertices of positions `P` (#V×3 flat) have a coordinate that is NaN or infinite. */
function nonFiniteVertices(P) {
  let n = 0;
  for (let v = 0; v < P.length; v += 3) if (!(Number.isFinite(P[v]) && Number.isFinite(P[v + 1]) && Number.isFinite(P[v + 2]))) n++;
  return n;
}
