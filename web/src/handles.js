// Handles on screen: the point and target markers, the gizmo on the selected target, and the
// handle list with its target fields.
import * as THREE from 'three';
import { $, S } from './state.js';
import { handleGroup, gizmoTarget, transform, requestRender } from './scene.js';
import { status } from './status.js';
import { history, afterStateChange } from './history.js';

const markerGeo = new THREE.SphereGeometry(1, 16, 12);
const pointMat = new THREE.MeshBasicMaterial({ color: 0xff3344, depthTest: false });
const targetMat = new THREE.MeshBasicMaterial({ color: 0x33ee77, depthTest: false });
const targetSelMat = new THREE.MeshBasicMaterial({ color: 0xffdd33, depthTest: false });
const lineMat = new THREE.LineBasicMaterial({ color: 0xffffff, depthTest: false });
let handleVisuals = []; // {point, target, line}

/** The handles' markers (targets and points), for picking. */
export function handleObjects() {
  return handleVisuals.flatMap((v) => [v.target, v.point]);
}

export function rebuildHandles() {
  for (const v of handleVisuals) {
    handleGroup.remove(v.point, v.target, v.line);
    v.line.geometry.dispose();
  }
  handleVisuals = [];
  if (!S.data) return;
  const r = S.data.diagonal * 0.006;
  S.handles.forEach((h, i) => {
    const point = new THREE.Mesh(markerGeo, pointMat);
    const target = new THREE.Mesh(markerGeo, i === S.selected ? targetSelMat : targetMat);
    point.scale.setScalar(r * 0.8);
    target.scale.setScalar(r);
    point.renderOrder = target.renderOrder = 10;
    point.userData.handle = target.userData.handle = i;
    const lg = new THREE.BufferGeometry();
    lg.setAttribute('position', new THREE.BufferAttribute(new Float32Array(6), 3));
    const line = new THREE.Line(lg, lineMat);
    line.renderOrder = 9;
    handleGroup.add(point, target, line);
    handleVisuals.push({ point, target, line });
  });
  updateHandleVisuals();
  attachGizmo();
  renderHandleList();
  requestRender();
}

export function updateHandleVisuals() {
  S.handles.forEach((h, i) => {
    const v = handleVisuals[i];
    if (!v) return;
    const p = S.view.pointOn(h.face, h.bary);
    v.point.position.fromArray(p);
    v.target.position.fromArray(h.target);
    const a = v.line.geometry.attributes.position;
    a.array.set(p, 0);
    a.array.set(h.target, 3);
    a.needsUpdate = true;
  });
}

export function attachGizmo() {
  if (S.selected >= 0 && S.selected < S.handles.length) {
    gizmoTarget.position.fromArray(S.handles[S.selected].target);
    gizmoTarget.updateMatrixWorld();
    if (transform.object !== gizmoTarget) transform.attach(gizmoTarget);
  } else {
    transform.detach();
  }
}

export function selectHandle(i) {
  S.selected = i;
  handleVisuals.forEach((v, k) => { v.target.material = k === i ? targetSelMat : targetMat; });
  attachGizmo();
  renderHandleList();
  requestRender();
}

function renderHandleList() {
  const list = $('handle-list');
  list.textContent = '';
  list.classList.toggle('muted', S.handles.length === 0);
  if (!S.handles.length) { list.textContent = 'Click the surface to add one.'; return; }
  S.handles.forEach((h, i) => {
    const row = document.createElement('div');
    row.className = 'h' + (i === S.selected ? ' sel' : '');
    const name = document.createElement('span');
    name.className = 'name';
    name.textContent = `#${i}`;
    name.title = `face ${h.face}, barycentric ${h.bary.map((x) => x.toFixed(3)).join(' ')}`;
    name.onclick = () => selectHandle(i);
    row.append(name);
    for (let k = 0; k < 3; k++) {
      const input = document.createElement('input');
      input.type = 'number'; input.step = 'any';
      input.value = Number(h.target[k].toPrecision(6));
      input.title = `target ${'xyz'[k]}`;
      input.onfocus = () => { if (S.selected !== i) selectHandle(i); };
      input.onchange = () => {
        const x = Number(input.value);
        if (!Number.isFinite(x)) return;
        history.push();
        S.handles[i].target[k] = x;
        afterStateChange({ targetsOnly: true });
      };
      row.append(input);
    }
    const del = document.createElement('button');
    del.textContent = '✕'; del.title = 'Remove (Delete)';
    del.onclick = () => removeHandle(i);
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
  afterStateChange();
  status(`handle #${S.selected} on face ${face}: drag the gizmo or type its target`);
}

export function removeHandle(i) {
  if (i < 0 || i >= S.handles.length) return;
  history.push();
  S.handles.splice(i, 1);
  if (S.selected >= S.handles.length) S.selected = S.handles.length - 1;
  afterStateChange();
}
