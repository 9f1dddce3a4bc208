// The 3D view: renderer, camera, lights, the groups the edit, the ARAP result and the handles
// live in, the gizmo and the orbit controls, and render scheduling (on demand, live frames
// throttled).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { TransformControls } from 'three/addons/controls/TransformControls.js';
import { $, S, logPush } from './state.js';

export const canvas = $('gl');
export const renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
export const scene = new THREE.Scene();
scene.background = new THREE.Color(0x2a2d35);
export const BACKGROUND = [0x2a, 0x2d, 0x35];
// The perspective camera, and the orthographic one that Numpad 5 swaps in; `camera` is the one
// in use (a live binding: the other modules always see the current one).
const perspCamera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
const orthoCamera = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.01, 1000);
export let camera = perspCamera;
scene.add(perspCamera, orthoCamera);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.3));
// One head light, on the camera in use (setOrtho moves it).
const headLight = new THREE.DirectionalLight(0xffffff, 1.6);
headLight.position.set(0.5, 0.8, 1);
perspCamera.add(headLight);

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
  logPush(S.renderLog, performance.now(), 500);
  hooks.rendered();
}

export function resize() {
  const r = $('view').getBoundingClientRect();
  renderer.setSize(Math.max(1, r.width), Math.max(1, r.height), false);
  perspCamera.aspect = Math.max(1, r.width) / Math.max(1, r.height);
  perspCamera.updateProjectionMatrix();
  fitOrtho();
  requestRender();
}

/** The orthographic frustum that shows at the target what the perspective camera shows. */
function fitOrtho() {
  const d = perspCamera.position.distanceTo(orbit.target) || 1;
  const h = d * Math.tan(THREE.MathUtils.degToRad(perspCamera.fov) / 2);
  orthoCamera.top = h; orthoCamera.bottom = -h;
  orthoCamera.left = -h * perspCamera.aspect; orthoCamera.right = h * perspCamera.aspect;
  orthoCamera.near = perspCamera.near; orthoCamera.far = perspCamera.far;
  orthoCamera.updateProjectionMatrix();
}

export function isOrtho() {
  return camera === orthoCamera;
}

/** Perspective or orthographic (Numpad 5), keeping the view's centre, direction and scale. */
export function setOrtho(on) {
  if (on === isOrtho()) return;
  if (on) {
    fitOrtho();
    orthoCamera.position.copy(perspCamera.position);
    orthoCamera.quaternion.copy(perspCamera.quaternion);
    orthoCamera.up.copy(perspCamera.up);
    orthoCamera.zoom = 1;
    orthoCamera.updateProjectionMatrix();
    camera = orthoCamera;
  } else {
    // The orthographic zoom becomes a distance.
    const dir = orthoCamera.position.clone().sub(orbit.target);
    const d = dir.length() / (orthoCamera.zoom || 1);
    perspCamera.position.copy(orbit.target).addScaledVector(dir.normalize(), d);
    perspCamera.quaternion.copy(orthoCamera.quaternion);
    camera = perspCamera;
  }
  camera.add(headLight);
  orbit.object = camera;
  transform.camera = camera;
  orbit.update();
  requestRender();
}

/** Zooms by `factor` (< 1: closer) about the orbit target: Numpad + / −, Ctrl+middle drag. */
export function zoomBy(factor) {
  if (isOrtho()) {
    orthoCamera.zoom /= factor;
    orthoCamera.updateProjectionMatrix();
  } else {
    const offset = camera.position.clone().sub(orbit.target);
    camera.position.copy(orbit.target).addScaledVector(offset, factor);
  }
  orbit.update();
  requestRender();
}

/** Looks at the orbit target from direction `dir` (Numpad 1 / 3 / 7), at the same distance. */
export function viewFrom(dir) {
  const d = camera.position.distanceTo(orbit.target);
  const v = new THREE.Vector3(...dir).normalize();
  // Straight down or up: a hair off the pole, so the orbit keeps a defined azimuth.
  if (Math.abs(v.y) > 0.999) v.set(0, Math.sign(v.y), 1e-4).normalize();
  camera.up.set(0, 1, 0);
  camera.position.copy(orbit.target).addScaledVector(v, d);
  camera.lookAt(orbit.target);
  orbit.update();
  requestRender();
}

/** Centres the view on `centre` (Numpad .: the selected targets), close enough to see all of
 *  `points` (the targets and their handles' points), at least `radius` round it. */
export function frameOn(centre, points, radius) {
  const c = new THREE.Vector3(...centre);
  let r = radius;
  for (const p of points) r = Math.max(r, c.distanceTo(new THREE.Vector3(...p)));
  const dir = camera.position.clone().sub(orbit.target).normalize();
  const dist = r / Math.sin(THREE.MathUtils.degToRad(perspCamera.fov) / 2) * 1.2;
  orbit.target.copy(c);
  camera.position.copy(c).addScaledVector(dir, dist);
  if (isOrtho()) { orthoCamera.zoom = 1; fitOrthoAt(dist); }
  orbit.update();
  requestRender();
}

function fitOrthoAt(dist) {
  const h = dist * Math.tan(THREE.MathUtils.degToRad(perspCamera.fov) / 2);
  orthoCamera.top = h; orthoCamera.bottom = -h;
  orthoCamera.left = -h * perspCamera.aspect; orthoCamera.right = h * perspCamera.aspect;
  orthoCamera.updateProjectionMatrix();
}

/** The view as local storage keeps it. */
export function cameraState() {
  return {
    position: camera.position.toArray(), target: orbit.target.toArray(), up: camera.up.toArray(),
    ortho: isOrtho(), zoom: camera.zoom,
  };
}

export function setCameraState(st) {
  if (!st || !Array.isArray(st.position) || !Array.isArray(st.target)) return;
  setOrtho(false);
  orbit.target.fromArray(st.target);
  perspCamera.position.fromArray(st.position);
  if (Array.isArray(st.up)) perspCamera.up.fromArray(st.up);
  perspCamera.lookAt(orbit.target);
  orbit.update();
  if (st.ortho) {
    setOrtho(true);
    orthoCamera.zoom = st.zoom || 1;
    orthoCamera.updateProjectionMatrix();
  }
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
  const fov = THREE.MathUtils.degToRad(perspCamera.fov) / 2;
  const fovX = Math.atan(Math.tan(fov) * perspCamera.aspect);
  // Some room around the mesh, so the gizmo of a handle near its edge stays in the view.
  const dist = radius / Math.sin(Math.min(fov, fovX)) * 1.05;
  orbit.target.copy(c);
  for (const cam of [perspCamera, orthoCamera]) { cam.near = radius / 200; cam.far = radius * 100; }
  const dir = new THREE.Vector3(0.25, 0.2, 0.95).normalize();
  camera.position.copy(c).addScaledVector(dir, dist);
  camera.up.set(0, 1, 0);
  camera.lookAt(c);
  if (isOrtho()) { orthoCamera.zoom = 1; fitOrthoAt(dist); }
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
  camera.updateMatrixWorld();  // the orbit may have moved it since the last render
  const v = new THREE.Vector3(p[0], p[1], p[2]).project(camera);
  const r = canvas.getBoundingClientRect();
  return { x: r.left + (v.x + 1) / 2 * r.width, y: r.top + (1 - v.y) / 2 * r.height };
}
