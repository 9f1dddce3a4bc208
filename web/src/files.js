// Files: the root's meshes and specs in the menus, and opening a mesh.
import { getJSON, q } from './api.js';
import { MeshView, decodeMesh } from './meshview.js';
import * as sel from './selection.js';
import { $, S, isRunning } from './state.js';
import { meshGroup, arapGroup, transform, frameCamera } from './scene.js';
import { status, hud, plot } from './status.js';
import { history } from './history.js';
import { applySelectionDisplay } from './paint.js';
import { rebuildHandles } from './handles.js';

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

export const textures = new Map();

export async function openMesh(path) {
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
    frameCamera();
    applySelectionDisplay();
    rebuildHandles();
    status(`${path}: ${data.V} vertices, ${data.F} faces`);
    S.ready = true;
    return true;
  } catch (e) {
    status(`${path}: ${e.message}`, true);
    return false;
  } finally {
    S.loading = false;
    hud();
  }
}
