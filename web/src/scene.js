// The 3D view: renderer, camera, lights, the groups the edit, the ARAP result and the handles
// live in, the gizmo and the orbit controls, and render scheduling (on demand, live frames
// throttled).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { TransformControls } from 'three/addons/controls/TransformControls.js';
import { $, S } from './state.js';

export const canvas = $('gl');
export const renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
export const scene = new THREE.Scene();
scene.background = new THREE.Color(0x2a2d35);
export const BACKGROUND = [0x2a, 0x2d, 0x35];
export const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
scene.add(camera);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.3));
const headLight = new THREE.DirectionalLight(0xffffff, 1.6);
headLight.position.set(0.5, 0.8, 1);
camera.add(headLight);

export const meshGroup = new THREE.Group();
export const arapGroup = new THREE.Group();
export const handleGroup = new THREE.Group();
scene.add(meshGroup, arapGroup, handleGroup);

// The gizmo's listeners go first, so a press on the gizmo disables orbiting before it starts.
export const transform = new TransformControls(camera, canvas);
transform.setMode('translate');
transform.setSize(0.75);
export const gizmoTarget = new THREE.Object3D();
scene.add(gizmoTarget);
scene.add(transform.getHelper());
export const orbit = new OrbitControls(camera, canvas);
orbit.enableDamping = false;

let renderPending = false;
export function requestRender() {
  if (renderPending) return;
  renderPending = true;
  // On a software GL every render costs tens of milliseconds of CPU: the gizmo and the orbit
  // re-render at most liveFps times a second too, so the job's events are not queued behind them.
  const wait = softwareGL ? 1000 / liveFps - (performance.now() - lastRender) : 0;
  if (wait > 0) setTimeout(() => requestAnimationFrame(frame), wait);
  else requestAnimationFrame(frame);
}

// Live frames re-render at most this often: 30/s, 10/s on a software GL (SwiftShader, as in
// headless tests), where every render takes CPU from the job itself. `?fps=N` overrides.
export const softwareGL = /swiftshader|llvmpipe|software/i.test(glRenderer());
const liveFps = Number(new URLSearchParams(location.search).get('fps')) || (softwareGL ? 10 : 30);
let lastRender = 0;
let liveTimer = null;
export function requestLiveRender() {
  const wait = 1000 / liveFps - (performance.now() - lastRender);
  if (wait <= 0) { requestRender(); return; }
  if (!liveTimer) liveTimer = setTimeout(() => { liveTimer = null; requestRender(); }, wait);
}

function glRenderer() {
  const gl = renderer.getContext();
  const ext = gl.getExtension('WEBGL_debug_renderer_info');
  return String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER) || '');
}

let meshDirty = false;
let arapDirty = false;
/** The edit's (the ARAP result's) live positions changed: refresh them before the next render. */
export function markMeshDirty() { meshDirty = true; }
export function markArapDirty() { arapDirty = true; }
/** No render pending, nothing waiting to be refreshed. */
export function renderIdle() { return !renderPending && !meshDirty && !liveTimer; }

/** What the other modules do at each render: after the edit's positions were refreshed (the
 *  handles follow the surface), and after the scene was drawn (plot, labels). */
export const hooks = { meshRefreshed: () => {}, rendered: () => {} };

function frame() {
  renderPending = false;
  lastRender = performance.now();
  if (meshDirty && S.view) { S.view.refresh(); meshDirty = false; hooks.meshRefreshed(); }
  if (arapDirty && S.arapView) { S.arapView.refresh(); arapDirty = false; }
  renderer.render(scene, camera);
  hooks.rendered();
}

export function resize() {
  const r = $('view').getBoundingClientRect();
  renderer.setSize(Math.max(1, r.width), Math.max(1, r.height), false);
  camera.aspect = Math.max(1, r.width) / Math.max(1, r.height);
  camera.updateProjectionMatrix();
  requestRender();
}
new ResizeObserver(resize).observe($('view'));

orbit.addEventListener('change', requestRender);
transform.addEventListener('change', requestRender);

/** Fits the mesh (and the ARAP mesh beside it, when shown) into the view. */
export function frameCamera() {
  if (!S.data) return;
  layoutArap();
  const { bboxMin: a, bboxMax: b } = S.data;
  const lo = new THREE.Vector3(...a), hi = new THREE.Vector3(...b);
  if (arapGroup.visible) hi.x += arapGroup.position.x;
  const c = lo.clone().add(hi).multiplyScalar(0.5);
  const radius = hi.clone().sub(lo).length() / 2;
  const fov = THREE.MathUtils.degToRad(camera.fov) / 2;
  const fovX = Math.atan(Math.tan(fov) * camera.aspect);
  const dist = radius / Math.sin(Math.min(fov, fovX)) * 0.9;
  orbit.target.copy(c);
  camera.near = radius / 200;
  camera.far = radius * 100;
  const dir = new THREE.Vector3(0.25, 0.2, 0.95).normalize();
  camera.position.copy(c).addScaledVector(dir, dist);
  camera.updateProjectionMatrix();
  orbit.update();
  requestRender();
}

/** The ARAP mesh stands to the right of the edit, one bounding-box width and a gap away. */
export function layoutArap() {
  if (!S.data) return;
  const w = S.data.bboxMax[0] - S.data.bboxMin[0];
  arapGroup.position.set(w * 1.15, 0, 0);
  arapGroup.visible = $('show-arap').checked && !!S.arapView;
}

export function updateLabels() {
  const box = $('labels');
  if (!S.data || !S.arapView || !arapGroup.visible) { box.textContent = ''; return; }
  const { bboxMin: a, bboxMax: b } = S.data;
  const top = (x) => project([x, b[1], (a[2] + b[2]) / 2]);
  const items = [['DragD3D', top((a[0] + b[0]) / 2)], ['ARAP', top((a[0] + b[0]) / 2 + arapGroup.position.x)]];
  box.textContent = '';
  for (const [text, p] of items) {
    const d = document.createElement('div');
    d.textContent = text;
    const r = canvas.getBoundingClientRect();
    d.style.left = `${p.x - r.left}px`; d.style.top = `${p.y - r.top - 20}px`;
    box.append(d);
  }
}

/** Page (client) coordinates of a point of the scene. */
export function project(p) {
  const v = new THREE.Vector3(p[0], p[1], p[2]).project(camera);
  const r = canvas.getBoundingClientRect();
  return { x: r.left + (v.x + 1) / 2 * r.width, y: r.top + (1 - v.y) / 2 * r.height };
}
