// Picking: the raycaster for clicks, a face-id render for the brush.
import * as THREE from 'three';
import { S } from './state.js';
import { canvas, renderer, camera } from './scene.js';
import { handleObjects } from './handles.js';
import { activeSet } from './paint.js';

const raycaster = new THREE.Raycaster();

function ndc(ev) {
  const r = canvas.getBoundingClientRect();
  return new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1);
}

export function pickSurface(ev) {
  if (!S.view) return null;
  raycaster.setFromCamera(ndc(ev), camera);
  const hit = raycaster.intersectObject(S.view.mesh, false)[0];
  if (!hit) return null;
  return { face: S.view.hitFace(hit), point: hit.point.toArray() };
}

export function pickHandle(ev) {
  raycaster.setFromCamera(ndc(ev), camera);
  const objs = handleObjects();
  const hit = raycaster.intersectObjects(objs, false)[0];
  return hit ? hit.object.userData.handle : -1;
}

let idTarget = null;
let idBuffer = null;
const idScene = new THREE.Scene();

export function renderFaceIds() {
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

/** Paints the faces seen within the brush at CSS position (x, y) of the canvas. */
export function dab(x, y) {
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
