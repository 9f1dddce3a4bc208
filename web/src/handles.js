// Handles on screen: the point and target markers (on the ARAP result beside too), the gizmo on
// the active target, the selection (Shift+click adds to it), and the handle list with its target
// fields.
import * as THREE from 'three';
import * as sel from './selection.js';
import { $, S } from './state.js';
import { handleGroup, arapGroup, gizmoTarget, transform, requestRender } from './scene.js';
import { status } from './status.js';
import { history } from './history.js';
import { wire } from './wire.js';

const markerGeo = new THREE.SphereGeometry(1, 16, 12);
const pointMat = new THREE.MeshBasicMaterial({ color: 0xff3344, depthTest: false });
const targetMat = new THREE.MeshBasicMaterial({ color: 0x33ee77, depthTest: false });
const targetSelMat = new THREE.MeshBasicMaterial({ color: 0xffdd33, depthTest: false });
const targetPickedMat = new THREE.MeshBasicMaterial({ color: 0xff9a33, depthTest: false });
const lineMat = new THREE.LineBasicMaterial({ color: 0xffffff, depthTest: false });
let handleVisuals = []; // {point, target, line}
let arapVisuals = [];   // the same on the ARAP result (children of its group, so they stand beside)

/** The handles' markers (targets and points), for picking. */
export function handleObjects() {
  return handleVisuals.flatMap((v) => [v.target, v.point]);
}

/** How many markers the ARAP result shows (its handles' points and targets). */
export function arapMarkerCount() {
  return arapVisuals.filter((v) => v.point.visible).length;
}

function markers(group, r, i) {
  const point = new THREE.Mesh(markerGeo, pointMat);
  const target = new THREE.Mesh(markerGeo, targetMat);
  point.scale.setScalar(r * 0.8);
  target.scale.setScalar(r);
  point.renderOrder = target.renderOrder = 10;
  point.userData.handle = target.userData.handle = i;
  const lg = new THREE.BufferGeometry();
  lg.setAttribute('position', new THREE.BufferAttribute(new Float32Array(6), 3));
  const line = new THREE.Line(lg, lineMat);
  line.renderOrder = 9;
  group.add(point, target, line);
  return { point, target, line };
}

export function rebuildHandles() {
  for (const v of handleVisuals) { handleGroup.remove(v.point, v.target, v.line); v.line.geometry.dispose(); }
  for (const v of arapVisuals) { arapGroup.remove(v.point, v.target, v.line); v.line.geometry.dispose(); }
  handleVisuals = [];
  arapVisuals = [];
  if (!S.data) return;
  const r = S.data.diagonal * 0.006;
  S.handles.forEach((h, i) => {
    handleVisuals.push(markers(handleGroup, r, i));
    arapVisuals.push(markers(arapGroup, r, i));
  });
  paintMarkers();
  updateHandleVisuals();
  attachGizmo();
  renderHandleList();
  requestRender();
}

function paintMarkers() {
  handleVisuals.forEach((v, k) => {
    v.target.material = k === S.selected ? targetSelMat : S.picked.has(k) ? targetPickedMat : targetMat;
  });
}

function place(v, p, t) {
  v.point.position.fromArray(p);
  v.target.position.fromArray(t);
  const a = v.line.geometry.attributes.position;
  a.array.set(p, 0);
  a.array.set(t, 3);
  a.needsUpdate = true;
}

export function updateHandleVisuals() {
  S.handles.forEach((h, i) => {
    const v = handleVisuals[i];
    if (v) place(v, S.view.pointOn(h.face, h.bary), h.target);
  });
  updateArapMarkers();
}

/** The ARAP side's markers: each handle's point on the ARAP result and the target it was given
 *  (the ARAP job's handles, hidden when the handles changed since). */
export function updateArapMarkers() {
  const j = S.arap;
  const show = !!(S.arapView && j && j.handles && j.handles.length === S.handles.length &&
    j.handles.every((h, i) => h.face === S.handles[i].face));
  arapVisuals.forEach((v, i) => {
    v.point.visible = v.target.visible = v.line.visible = show;
    if (show) place(v, S.arapView.pointOn(S.handles[i].face, S.handles[i].bary), j.handles[i].target);
  });
}

export function attachGizmo() {
  if (S.selected >= 0 && S.selected < S.handles.length && !S.modal) {
    gizmoTarget.position.fromArray(S.handles[S.selected].target);
    gizmoTarget.updateMatrixWorld();
    if (transform.object !== gizmoTarget) transform.attach(gizmoTarget);
  } else {
    transform.detach();
  }
}

/** Makes handle `i` the active one; `toggle` (Shift+click): adds it to the selection, or takes
 *  it out when it is already the active one. */
export function selectHandle(i, { toggle = false } = {}) {
  if (toggle && S.picked.has(i) && S.selected === i) {
    S.picked.delete(i);
    S.selected = S.picked.size ? [...S.picked].pop() : -1;
  } else {
    if (!toggle) S.picked.clear();
    if (i >= 0) S.picked.add(i);
    S.selected = i;
  }
  showSelection();
}

/** Selects every handle (A) or none (Alt+A). */
export function selectAllHandles(all) {
  S.picked = new Set(all ? S.handles.map((_, i) => i) : []);
  S.selected = all && S.handles.length ? (S.selected >= 0 ? S.selected : 0) : -1;
  showSelection();
}

/** The selection on the markers, the gizmo and the list's rows. The rows are marked, not
 *  rebuilt: a field being clicked into keeps its focus and what is typed in it (issue 37, 1). */
function showSelection() {
  paintMarkers();
  attachGizmo();
  $('handle-list').querySelectorAll('.h').forEach((row, i) => {
    row.className = 'h' + (i === S.selected ? ' sel' : S.picked.has(i) ? ' picked' : '');
  });
  requestRender();
}

/** The selected handles, the active one last (sorted otherwise). */
export function pickedHandles() {
  const out = [...S.picked].filter((i) => i >= 0 && i < S.handles.length && i !== S.selected).sort((a, b) => a - b);
  if (S.selected >= 0 && S.selected < S.handles.length) out.push(S.selected);
  return out;
}

function renderHandleList() {
  const list = $('handle-list');
  list.textContent = '';
  list.classList.toggle('muted', S.handles.length === 0);
  if (!S.handles.length) { list.textContent = 'Click the surface to add one.'; return; }
  S.handles.forEach((h, i) => {
    const row = document.createElement('div');
    row.className = 'h' + (i === S.selected ? ' sel' : S.picked.has(i) ? ' picked' : '');
    const name = document.createElement('span');
    name.className = 'name';
    name.textContent = `#${i}`;
    name.title = `face ${h.face}, barycentric ${h.bary.map((x) => x.toFixed(3)).join(' ')} (Shift+click: add to the selection)`;
    name.onclick = (ev) => selectHandle(i, { toggle: ev.shiftKey });
    row.append(name);
    for (let k = 0; k < 3; k++) {
      const input = document.createElement('input');
      input.type = 'number'; input.step = 'any';
      input.value = Number(h.target[k].toPrecision(6));
      input.title = `target ${'xyz'[k]}`;
      input.onfocus = () => { if (S.selected !== i) selectHandle(i); };
      input.onchange = () => {
        const x = Number(input.value);
        if (input.value.trim() === '' || !Number.isFinite(x)) {
          input.value = Number(S.handles[i].target[k].toPrecision(6));
          status(`handle #${i}: target ${'xyz'[k]} must be a number`, true);
          return;
        }
        history.push();
        S.handles[i].target[k] = x;
        wire.stateChanged({ targetsOnly: true });
      };
      row.append(input);
    }
    const del = document.createElement('button');
    del.textContent = '✕'; del.title = 'Remove (X, Delete)';
    del.onclick = () => removeHandles([i]);
    row.append(del);
    list.append(row);
  });
}

export function refreshHandleInputs() {
  const rows = $('handle-list').querySelectorAll('.h');
  rows.forEach((row, i) => {
    const h = S.handles[i];
    if (!h) return;
    row.querySelectorAll('input').forEach((input, k) => {
      if (document.activeElement !== input) input.value = Number(h.target[k].toPrecision(6));
    });
  });
}

export function addHandle(face, point) {
  const bary = S.view.barycentric(face, point);
  history.push();
  // The target starts on the handle's point in the shown pose (the user sees it there).
  const p = S.view.pointOn(face, bary);
  S.handles.push({ face, bary, target: p });
  S.selected = S.handles.length - 1;
  S.picked = new Set([S.selected]);
  // The first handle on an unpainted mesh gets a region: a sphere round it (the sphere tool's
  // radius), so the rest of the mesh holds it in place; "all" would only translate the mesh.
  let region = '';
  if (S.handles.length === 1 && !sel.count(S.region) && !sel.count(S.rigid)) {
    const n = regionAround(S.handles[0]);
    if (n) region = `; region: the ${n} faces within ${Number(sphereRadius().toPrecision(3))} of it (paint it, or Alt+X to clear)`;
  }
  wire.stateChanged();
  if (sel.outsideRegion(S.handles, S.region).includes(S.selected)) {
    status(`handle #${S.selected} on face ${face} is outside the region: Run would refuse it. ` +
      '"Grow the region to it" (under the status) paints a sphere round it as a region of its own', true);
  } else {
    status(`handle #${S.selected} on face ${face}: drag the gizmo, press G, or type its target${region}`);
  }
}

function sphereRadius() {
  return Number($('sphere-radius').value) || 0.1 * S.data.diagonal;
}

/** Adds the faces within the sphere tool's radius of handle `h` (in the rest pose) and its own
 *  face to the region; returns how many, 0 (and nothing added) when that would be none or the
 *  whole mesh. */
function regionAround(h) {
  const c = S.view.pointOn(h.face, h.bary, S.data.rest);
  const faces = sel.sphereFaces(S.data.rest, S.data.faces, c, sphereRadius());
  if (!faces.length || faces.length >= S.data.F) return 0;
  for (const f of faces) S.region[f] = 1;
  S.region[h.face] = 1;
  return faces.length;
}

/** Grows the region to every handle outside it (sel.outsideRegion): a sphere round each (a
 *  region of several painted areas edits each with its handles, docs/edit.md). */
export function growRegionToHandles() {
  const out = sel.outsideRegion(S.handles, S.region);
  if (!out.length) return;
  history.push();
  const n = out.map((i) => regionAround(S.handles[i])).reduce((a, b) => a + b, 0);
  wire.stateChanged();
  status(`region grown to handle${out.length > 1 ? 's' : ''} ${out.map((i) => `#${i}`).join(', ')}: ${n} faces added (${sel.count(S.region)} in all)`);
}

/** Removes the handles `indices` (X / Delete: the selected ones). */
export function removeHandles(indices) {
  const drop = new Set(indices.filter((i) => i >= 0 && i < S.handles.length));
  if (!drop.size) return;
  history.push();
  const keep = [];
  const map = new Map();
  S.handles.forEach((h, i) => { if (!drop.has(i)) { map.set(i, keep.length); keep.push(h); } });
  S.handles = keep;
  S.picked = new Set([...S.picked].filter((i) => map.has(i)).map((i) => map.get(i)));
  S.selected = map.has(S.selected) ? map.get(S.selected) : (S.handles.length ? Math.min(S.handles.length - 1, Math.max(0, Math.min(...drop))) : -1);
  if (S.selected >= 0) S.picked.add(S.selected);
  wire.stateChanged();
  status(`removed ${drop.size === 1 ? `handle #${[...drop][0]}` : `${drop.size} handles`}; ` +
    (S.handles.length ? `${S.handles.length} left (renumbered #0–#${S.handles.length - 1})` : 'none left: click the surface to add one'));
}
