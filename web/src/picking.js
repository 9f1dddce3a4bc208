// Picking: the raycaster for clicks, a face-id render for the brush.
import * as THREE from 'three';
import { S, activeSet } from './state.js';
import { canvas, renderer, camera } from './scene.js';

const raycaster = new THREE.Raycaster();

// The ray from the camera as it is now, against objects as they are now: a press may come before
// the next frame (throttled on a software GL) brings the matrices up to date after a zoom, a new
// handle or a resize of the markers.
function aim(ev, objs) {
  camera.updateMatrixWorld();
  for (const o of objs) o.updateWorldMatrix(true, false);
  raycaster.setFromCamera(ndc(ev), camera);
}

function ndc(ev) {
  const r = canvas.getBoundingClientRect();
  return new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1);
}

export function pickSurface(ev) {
  if (!S.view) return null;
  aim(ev, [S.view.mesh]);
  const hit = raycaster.intersectObject(S.view.mesh, false)[0];
  if (!hit) return null;
  return { face: S.view.hitFace(hit), point: hit.point.toArray() };
}

/** The handle whose marker (of `objs`, handles.js handleObjects) is under the pointer, or -1. */
export function pickHandle(ev, objs) {
  aim(ev, objs);
  const hit = raycaster.intersectObjects(objs, false)[0];
  return hit ? hit.object.userData.handle : -1;
}

let idTarget = null;
let idBuffer = null;
const idScene = new THREE.Scene();

export function renderFaceIds() {
  xray = null;
  const w = canvas.width, h = canvas.height;
  if (!idTarget || idTarget.width !== w || idTarget.height !== h) {
    if (idTarget) idTarget.dispose();
    idTarget = new THREE.WebGLRenderTarget(w, h, { samples: 0 });
    idBuffer = new Uint8Array(w * h * 4);
  }
  idScene.add(S.view.idMesh);
  const clear = renderer.getClearColor(new THREE.Color());
  const alpha = renderer.getClearAlpha();
  renderer.setClearColor(0x000000, 1);
  renderer.setRenderTarget(idTarget);
  renderer.render(idScene, camera);
  renderer.readRenderTargetPixels(idTarget, 0, 0, w, h, idBuffer);
  renderer.setRenderTarget(null);
  renderer.setClearColor(clear, alpha);
  idScene.remove(S.view.idMesh);
}

// X-ray painting: the screen position (CSS px of the canvas) of every face's centroid in the
// shown pose, bucketed on a grid, made once per stroke (the camera does not move during one).
let xray = null; // {cx: Float32Array, cy: Float32Array, cell, cols, rows, buckets: Map}

/** Prepares a stroke that paints through the mesh: every face whose centroid lies under the
 *  brush, seen or hidden (Blender's X-ray). */
export function prepareXray() {
  const P = S.view.shown, F = S.data.faces, n = S.data.F;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  const cx = new Float32Array(n), cy = new Float32Array(n);
  camera.updateMatrixWorld();
  const m = new THREE.Matrix4().multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse);
  const e = m.elements;
  const cell = 32, cols = Math.ceil(w / cell) + 1, rows = Math.ceil(h / cell) + 1;
  const buckets = new Map();
  for (let f = 0; f < n; f++) {
    let x = 0, y = 0, z = 0;
    for (let k = 0; k < 3; k++) {
      const v = 3 * F[3 * f + k];
      x += P[v]; y += P[v + 1]; z += P[v + 2];
    }
    x /= 3; y /= 3; z /= 3;
    const cw = e[3] * x + e[7] * y + e[11] * z + e[15];
    if (!(cw > 0)) { cx[f] = NaN; continue; }
    const nx = (e[0] * x + e[4] * y + e[8] * z + e[12]) / cw;
    const ny = (e[1] * x + e[5] * y + e[9] * z + e[13]) / cw;
    const sx = (nx + 1) / 2 * w, sy = (1 - ny) / 2 * h;
    cx[f] = sx; cy[f] = sy;
    const bx = Math.floor(sx / cell), by = Math.floor(sy / cell);
    if (bx < 0 || by < 0 || bx >= cols || by >= rows) continue;
    const key = by * cols + bx;
    let b = buckets.get(key);
    if (!b) buckets.set(key, (b = []));
    b.push(f);
  }
  xray = { cx, cy, cell, cols, rows, buckets };
}

function dabXray(x, y) {
  const { cx, cy, cell, cols, rows, buckets } = xray;
  const r = S.brushPx, r2 = r * r;
  const set = activeSet();
  const val = S.erase ? 0 : 1;
  let changed = 0;
  const bx0 = Math.max(0, Math.floor((x - r) / cell)), bx1 = Math.min(cols - 1, Math.floor((x + r) / cell));
  const by0 = Math.max(0, Math.floor((y - r) / cell)), by1 = Math.min(rows - 1, Math.floor((y + r) / cell));
  for (let by = by0; by <= by1; by++) {
    for (let bx = bx0; bx <= bx1; bx++) {
      const b = buckets.get(by * cols + bx);
      if (!b) continue;
      for (const f of b) {
        const dx = cx[f] - x, dy = cy[f] - y;
        if (dx * dx + dy * dy <= r2 && set[f] !== val) { set[f] = val; changed++; }
      }
    }
  }
  return changed;
}

/** Paints the faces within the brush at CSS position (x, y) of the canvas: those seen (the
 *  face-id render), or all of them in X-ray (prepareXray first). */
export function dab(x, y) {
  if (S.xray && xray) return dabXray(x, y);
  const w = canvas.width, h = canvas.height;
  const sx = w / canvas.clientWidth;
  const cx = x * sx, cy = h - 1 - y * sx, r = S.brushPx * sx;
  const set = activeSet();
  const val = S.erase ? 0 : 1;
  let changed = 0;
  const x0 = Math.max(0, Math.floor(cx - r)), x1 = Math.min(w - 1, Math.ceil(cx + r));
  const y0 = Math.max(0, Math.floor(cy - r)), y1 = Math.min(h - 1, Math.ceil(cy + r));
  const r2 = r * r;
  for (let py = y0; py <= y1; py++) {
    const dy = py - cy;
    for (let px = x0; px <= x1; px++) {
      const dx = px - cx;
      if (dx * dx + dy * dy > r2) continue;
      const o = 4 * (py * w + px);
      const id = idBuffer[o] + (idBuffer[o + 1] << 8) + (idBuffer[o + 2] << 16) - 1;
      if (id >= 0 && id < set.length && set[id] !== val) { set[id] = val; changed++; }
    }
  }
  return changed;
}
