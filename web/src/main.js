// The dragd3d editor: orbit, handles with a translate gizmo, brush-painted region and rigidity
// mask, jobs on the server with the mesh following the SSE frames live (docs/serve.md).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { TransformControls } from 'three/addons/controls/TransformControls.js';
import { getJSON, postJSON, getBinary, q, b64Uint32, dirname, basename } from './api.js';
import { MeshView, decodeMesh } from './meshview.js';
import * as sel from './selection.js';
import { Plot } from './plot.js';
import {
  MODE_WEIGHTS, buildSpec, formFromSpec, splitExtra, resolveSelection, resolveHandles,
  rebaseModel, specStem,
} from './spec.js';

const $ = (id) => document.getElementById(id);
const TARGET_POST_MS = 33; // ~30 target updates a second while dragging

// ---------------------------------------------------------------------------------------------
// State

const S = {
  files: null,
  data: null,            // the decoded mesh
  view: null,            // MeshView of the edit
  arapView: null,        // MeshView of the ARAP result
  vf: null,              // vertex -> faces
  handles: [],           // {face, bary: [3], target: [3]}
  selected: -1,
  region: new Uint8Array(0),
  rigid: new Uint8Array(0),
  tool: 'handle',
  paintTarget: 'region',
  erase: false,
  brushPx: 40,
  extra: {},             // fields of an opened spec that the page does not edit
  specPath: null,        // the spec opened from the server, if any
  job: null,             // {id, method, status, iteration, roi, es, handles, done}
  arap: null,            // the ARAP job, same shape
  framesReceived: 0,
  lastFrameTime: 0,
  lastProgress: null,
  jobsStarted: 0,
  targetPosts: 0,
  lastSaved: null,
  lastError: null,
  ready: false,
  loading: false,
  selectionStale: false, // region or mask changed since the running job started
  frameLog: [],          // the last frames: {t, iteration} (performance.now() ms)
  targetLog: [],         // the last target posts: {t, answered, iteration applied before}
  runLog: [],            // {t, id}: when each Run was clicked and the job it started
  progressLog: [],       // {t, iteration, max_handle_error_pct} of the progress events
};

function logPush(list, item, max = 2000) {
  list.push(item);
  if (list.length > max) list.splice(0, list.length - max);
}

// ---------------------------------------------------------------------------------------------
// Scene

const canvas = $('gl');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x2a2d35);
const BACKGROUND = [0x2a, 0x2d, 0x35];
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
scene.add(camera);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.3));
const headLight = new THREE.DirectionalLight(0xffffff, 1.6);
headLight.position.set(0.5, 0.8, 1);
camera.add(headLight);

const meshGroup = new THREE.Group();
const arapGroup = new THREE.Group();
const handleGroup = new THREE.Group();
scene.add(meshGroup, arapGroup, handleGroup);

// The gizmo's listeners go first, so a press on the gizmo disables orbiting before it starts.
const transform = new TransformControls(camera, canvas);
transform.setMode('translate');
transform.setSize(0.75);
const gizmoTarget = new THREE.Object3D();
scene.add(gizmoTarget);
scene.add(transform.getHelper());
const orbit = new OrbitControls(camera, canvas);
orbit.enableDamping = false;

let renderPending = false;
function requestRender() {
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
const softwareGL = /swiftshader|llvmpipe|software/i.test(glRenderer());
const liveFps = Number(new URLSearchParams(location.search).get('fps')) || (softwareGL ? 10 : 30);
let lastRender = 0;
let liveTimer = null;
function requestLiveRender() {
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
function frame() {
  renderPending = false;
  lastRender = performance.now();
  if (meshDirty && S.view) { S.view.refresh(); meshDirty = false; updateHandleVisuals(); }
  if (arapDirty && S.arapView) { S.arapView.refresh(); arapDirty = false; }
  renderer.render(scene, camera);
  plot.draw();
  updateLabels();
}

function resize() {
  const r = $('view').getBoundingClientRect();
  renderer.setSize(Math.max(1, r.width), Math.max(1, r.height), false);
  camera.aspect = Math.max(1, r.width) / Math.max(1, r.height);
  camera.updateProjectionMatrix();
  requestRender();
}
new ResizeObserver(resize).observe($('view'));

orbit.addEventListener('change', requestRender);
transform.addEventListener('change', requestRender);

const plot = new Plot($('plot'));

// ---------------------------------------------------------------------------------------------
// Status line

function status(msg, isError = false) {
  const el = $('status');
  el.textContent = msg;
  el.classList.toggle('err', isError);
  if (isError) S.lastError = msg;
}

function hud() {
  const lines = [];
  if (S.data) lines.push(`${S.data.path}  ${S.data.V} vertices, ${S.data.F} faces`);
  const j = S.job;
  if (j) {
    lines.push(`job ${j.id} ${j.method}: ${j.status}  iteration ${j.iteration}/${j.iterations ?? '?'}`);
    const p = S.lastProgress;
    if (p) {
      lines.push(`loss ${fmt(p.loss)}  handle error ${fmt(p.max_handle_error_pct)} % of diagonal`);
    }
  }
  if (S.arap) lines.push(`ARAP job ${S.arap.id}: ${S.arap.status}`);
  if (S.view && S.view.showRest) lines.push('showing the rest pose (V)');
  if (S.selectionStale && j && isRunning(j)) lines.push('region or mask changed: Run again to apply');
  $('hud').textContent = lines.join('\n');
}

function fmt(x) {
  if (x == null || !Number.isFinite(x)) return '–';
  return Math.abs(x) >= 1e-3 && Math.abs(x) < 1e4 ? x.toPrecision(4) : x.toExponential(2);
}

// ---------------------------------------------------------------------------------------------
// Files

async function loadFiles() {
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

const textures = new Map();

async function openMesh(path) {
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

/** Fits the mesh (and the ARAP mesh beside it, when shown) into the view. */
function frameCamera() {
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

// ---------------------------------------------------------------------------------------------
// Specs: open from the server, import a local file, export

async function openSpec(path) {
  if (S.job && isRunning(S.job)) {
    status('stop the running job before opening a spec', true);
    return;
  }
  try {
    const r = await getJSON(`/api/spec?path=${q(path)}`);
    if (!S.data || S.data.path !== r.mesh) {
      if (!(await openMesh(r.mesh))) return;
    }
    history.push();
    const res = r.resolved || {};
    S.handles = (res.handles || []).map((h) => ({ face: h.face, bary: h.barycentric.slice(), target: h.target.slice() }));
    S.region = res.region_faces === 'all' || !res.region_faces ? new Uint8Array(S.data.F) : sel.fromList(res.region_faces, S.data.F);
    S.rigid = sel.fromList(res.rigid_faces || [], S.data.F);
    applyForm(r.spec, dirname(r.path), dirname(r.mesh));
    S.specPath = r.path;
    S.selected = S.handles.length ? 0 : -1;
    afterStateChange();
    $('spec-select').value = path;
    status(`opened ${path}: ${S.handles.length} handle(s), region ${sel.count(S.region) || 'all'}, mask ${sel.count(S.rigid)} faces`);
  } catch (e) {
    status(`${path}: ${e.message}`, true);
  }
}

async function importSpecFile(file) {
  let spec;
  try {
    spec = JSON.parse(await file.text());
  } catch (e) {
    status(`${file.name}: not JSON (${e.message})`, true);
    return;
  }
  if (S.job && isRunning(S.job)) { status('stop the running job before importing', true); return; }
  // The file's folder is unknown here: find its mesh among the root's meshes by path, then by
  // name (the current mesh first).
  const meshes = S.files ? S.files.meshes : [];
  const ref = String(spec.mesh || '');
  let mesh = meshes.find((m) => m === ref.replace(/^\.\//, ''));
  if (!mesh && S.data && basename(S.data.path) === basename(ref)) mesh = S.data.path;
  if (!mesh) mesh = meshes.find((m) => basename(m) === basename(ref));
  if (!mesh) { status(`${file.name}: its mesh ${ref} is not under the root`, true); return; }
  if (!S.data || S.data.path !== mesh) { if (!(await openMesh(mesh))) return; }
  try {
    const region = resolveSelection(spec.region, S.data);
    const rigid = spec.rigid ? resolveSelection(spec.rigid, S.data) : new Uint8Array(S.data.F);
    const r = resolveHandles(spec, S.data, region, (f, w, P) => S.view.pointOn(f, w, P));
    history.push();
    S.handles = r.handles;
    S.region = region;
    S.rigid = rigid;
    applyForm(spec, dirname(mesh), dirname(mesh));
    S.specPath = null;
    S.selected = S.handles.length ? 0 : -1;
    afterStateChange();
    status(`imported ${file.name}: ${S.handles.length} handle(s)` +
      (r.skipped.length ? `; skipped handle(s) ${r.skipped.join(', ')} (screen handles: open the spec from the list instead)` : ''),
      r.skipped.length > 0);
  } catch (e) {
    status(`${file.name}: ${e.message}`, true);
  }
}

/** Fills the form from a spec; its other fields are kept (model rebased to the mesh's folder). */
function applyForm(spec, specDir, meshDir) {
  const f = formFromSpec(spec);
  $('mode').value = f.mode;
  for (const input of document.querySelectorAll('#weights input')) input.value = f.weights[input.dataset.w];
  $('prompt').value = f.prompt;
  $('negative').value = f.negative_prompt;
  $('prior').value = f.prior;
  $('model').value = rebaseModel(f.model, specDir, meshDir);
  $('views').value = f.views;
  $('resolution').value = f.resolution;
  $('iterations').value = f.iterations;
  $('learning-rate').value = f.learning_rate;
  $('lr-decay').value = f.lr_decay;
  $('seed').value = f.seed;
  S.extra = splitExtra(spec);
  if (spec.weights && spec.weights.overrides) S.extra.weights_overrides = spec.weights.overrides;
  updateWeightPlaceholders();
}

function readForm() {
  const weights = {};
  for (const input of document.querySelectorAll('#weights input')) weights[input.dataset.w] = input.value.trim();
  return {
    mode: $('mode').value,
    weights,
    prompt: $('prompt').value,
    negative_prompt: $('negative').value,
    prior: $('prior').value,
    model: $('model').value.trim(),
    views: Math.max(1, parseInt($('views').value, 10) || 4),
    resolution: Math.max(8, parseInt($('resolution').value, 10) || 512),
    iterations: Math.max(1, parseInt($('iterations').value, 10) || 2000),
    learning_rate: $('learning-rate').value.trim(),
    lr_decay: $('lr-decay').value.trim(),
    seed: $('seed').value.trim(),
  };
}

function currentSpec() {
  return buildSpec({
    meshPath: S.data.path, handles: S.handles, region: S.region, rigid: S.rigid,
    form: readForm(), extra: S.extra,
  });
}

function exportSpec() {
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
  status(`exported ${a.download}: save it next to ${basename(S.data.path)} and run\n` +
    `dragd3d edit ${a.download}`);
}

function updateWeightPlaceholders() {
  const m = MODE_WEIGHTS[$('mode').value] || MODE_WEIGHTS.default;
  for (const input of document.querySelectorAll('#weights input')) {
    const k = input.dataset.w;
    if (k in m) input.placeholder = String(m[k]);
  }
}

// ---------------------------------------------------------------------------------------------
// Handles on screen

const markerGeo = new THREE.SphereGeometry(1, 16, 12);
const pointMat = new THREE.MeshBasicMaterial({ color: 0xff3344, depthTest: false });
const targetMat = new THREE.MeshBasicMaterial({ color: 0x33ee77, depthTest: false });
const targetSelMat = new THREE.MeshBasicMaterial({ color: 0xffdd33, depthTest: false });
const lineMat = new THREE.LineBasicMaterial({ color: 0xffffff, depthTest: false });
let handleVisuals = []; // {point, target, line}

function rebuildHandles() {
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

function updateHandleVisuals() {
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

function attachGizmo() {
  if (S.selected >= 0 && S.selected < S.handles.length) {
    gizmoTarget.position.fromArray(S.handles[S.selected].target);
    gizmoTarget.updateMatrixWorld();
    if (transform.object !== gizmoTarget) transform.attach(gizmoTarget);
  } else {
    transform.detach();
  }
}

function selectHandle(i) {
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

function refreshHandleInputs() {
  const rows = $('handle-list').querySelectorAll('.h');
  rows.forEach((row, i) => {
    const h = S.handles[i];
    if (!h) return;
    row.querySelectorAll('input').forEach((input, k) => {
      if (document.activeElement !== input) input.value = Number(h.target[k].toPrecision(6));
    });
  });
}

function addHandle(face, point) {
  const bary = S.view.barycentric(face, point);
  history.push();
  // The target starts on the handle's point in the shown pose (the user sees it there).
  const p = S.view.pointOn(face, bary);
  S.handles.push({ face, bary, target: p });
  S.selected = S.handles.length - 1;
  afterStateChange();
  status(`handle #${S.selected} on face ${face}: drag the gizmo or type its target`);
}

function removeHandle(i) {
  if (i < 0 || i >= S.handles.length) return;
  history.push();
  S.handles.splice(i, 1);
  if (S.selected >= S.handles.length) S.selected = S.handles.length - 1;
  afterStateChange();
}

// ---------------------------------------------------------------------------------------------
// Undo / redo of the editable state

const history = new sel.History(
  () => ({
    handles: S.handles.map((h) => ({ face: h.face, bary: h.bary.slice(), target: h.target.slice() })),
    region: S.region.slice(),
    rigid: S.rigid.slice(),
    selected: S.selected,
  }),
  (st) => {
    S.handles = st.handles;
    S.region = st.region;
    S.rigid = st.rigid;
    S.selected = Math.min(st.selected, S.handles.length - 1);
  },
);

function undo() {
  if (history.undo()) { afterStateChange(); status('undone'); }
}

function redo() {
  if (history.redo()) { afterStateChange(); status('redone'); }
}

/** Everything the state feeds: the display, and the running job (targets or a resumed job). */
function afterStateChange({ targetsOnly = false } = {}) {
  if (targetsOnly) {
    updateHandleVisuals();
    refreshHandleInputs();
    attachGizmo();
    requestRender();
  } else {
    applySelectionDisplay();
    rebuildHandles();
  }
  const j = S.job;
  if (j && isRunning(j) && j.method === 'edit') {
    if (sameHandles(j.handles, S.handles)) {
      targetsChanged();
    } else if (S.handles.length) {
      resumeJob();
    } else {
      stopJob();
    }
    if (!sameSet(j.region, S.region) || !sameSet(j.rigid, S.rigid)) S.selectionStale = true;
  }
  hud();
}

function sameHandles(a, b) {
  if (!a || a.length !== b.length) return false;
  return a.every((h, i) => h.face === b[i].face && h.bary.every((w, k) => w === b[i].bary[k]));
}

function sameSet(a, b) {
  if (!a || a.length !== b.length) return false;
  for (let i = 0; i < a.length; i++) if (a[i] !== b[i]) return false;
  return true;
}

function applySelectionDisplay() {
  if (!S.view) return;
  S.view.setTint(S.region, S.rigid);
  $('sel-counts').textContent = `region ${sel.count(S.region) || 'all'} · mask ${sel.count(S.rigid)} faces`;
  requestRender();
}

function activeSet() {
  return S.paintTarget === 'rigid' ? S.rigid : S.region;
}

function setActiveSet(set) {
  if (S.paintTarget === 'rigid') S.rigid = set; else S.region = set;
}

function setOp(op) {
  if (!S.data) return;
  history.push();
  const cur = activeSet();
  let next;
  if (op === 'grow') next = sel.grow(cur, S.data.faces, S.vf);
  else if (op === 'shrink') next = sel.shrink(cur, S.data.faces, S.vf);
  else if (op === 'invert') next = sel.invert(cur);
  else next = new Uint8Array(S.data.F);
  if (sameSet(cur, next)) { history.cancelLast(); return; }
  setActiveSet(next);
  afterStateChange();
  status(`${op} ${S.paintTarget === 'rigid' ? 'mask' : 'region'}: ${sel.count(next)} faces`);
}

// ---------------------------------------------------------------------------------------------
// Picking: the raycaster for clicks, a face-id render for the brush

const raycaster = new THREE.Raycaster();

function ndc(ev) {
  const r = canvas.getBoundingClientRect();
  return new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1);
}

function pickSurface(ev) {
  if (!S.view) return null;
  raycaster.setFromCamera(ndc(ev), camera);
  const hit = raycaster.intersectObject(S.view.mesh, false)[0];
  if (!hit) return null;
  return { face: S.view.hitFace(hit), point: hit.point.toArray() };
}

function pickHandle(ev) {
  raycaster.setFromCamera(ndc(ev), camera);
  const objs = handleVisuals.flatMap((v) => [v.target, v.point]);
  const hit = raycaster.intersectObjects(objs, false)[0];
  return hit ? hit.object.userData.handle : -1;
}

let idTarget = null;
let idBuffer = null;
const idScene = new THREE.Scene();

function renderFaceIds() {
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
function dab(x, y) {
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

// ---------------------------------------------------------------------------------------------
// Pointer and keyboard

let press = null; // {x, y, t, gizmo, stroke, last}

function canvasXY(ev) {
  const r = canvas.getBoundingClientRect();
  return [ev.clientX - r.left, ev.clientY - r.top];
}

canvas.addEventListener('pointerdown', (ev) => {
  canvas.focus();
  if (ev.button !== 0 || !S.view) return;
  const [x, y] = canvasXY(ev);
  press = { x, y, t: performance.now(), gizmo: transform.dragging, stroke: false, changed: 0, last: [x, y] };
  if (S.tool === 'brush' && !press.gizmo) {
    renderFaceIds();
    history.push();
    press.stroke = true;
    press.changed += dab(x, y);
    applySelectionDisplay();
    canvas.setPointerCapture(ev.pointerId);
  }
});

canvas.addEventListener('pointermove', (ev) => {
  const [x, y] = canvasXY(ev);
  const cur = $('brush-cursor');
  if (S.tool === 'brush') {
    cur.hidden = false;
    cur.style.left = `${x - S.brushPx}px`; cur.style.top = `${y - S.brushPx}px`;
    cur.style.width = cur.style.height = `${2 * S.brushPx}px`;
  }
  if (press && press.stroke) {
    const [lx, ly] = press.last;
    const n = Math.max(1, Math.ceil(Math.hypot(x - lx, y - ly) / Math.max(1, S.brushPx / 3)));
    let changed = 0;
    for (let i = 1; i <= n; i++) changed += dab(lx + (x - lx) * i / n, ly + (y - ly) * i / n);
    press.last = [x, y];
    if (changed) { press.changed += changed; applySelectionDisplay(); }
  }
});

canvas.addEventListener('pointerleave', () => { $('brush-cursor').hidden = true; });

canvas.addEventListener('pointerup', (ev) => {
  if (!press || ev.button !== 0) return;
  const p = press;
  press = null;
  if (p.stroke) {
    if (!p.changed) history.cancelLast();
    else afterStateChange();
    return;
  }
  const [x, y] = canvasXY(ev);
  if (p.gizmo || Math.hypot(x - p.x, y - p.y) > 4) return; // a drag, not a click
  if (S.tool === 'handle') {
    const hi = pickHandle(ev);
    if (hi >= 0) { selectHandle(hi); return; }
    const hit = pickSurface(ev);
    if (hit) addHandle(hit.face, hit.point);
  } else if (S.tool === 'sphere') {
    const hit = pickSurface(ev);
    if (!hit) return;
    const radius = Number($('sphere-radius').value);
    if (!(radius > 0)) { status('set a sphere radius', true); return; }
    history.push();
    const set = activeSet();
    let changed = 0;
    // The sphere is centred on the clicked surface point, in the rest pose (as the spec's rule).
    const c = S.view.pointOn(hit.face, S.view.barycentric(hit.face, hit.point), S.data.rest);
    for (const f of sel.sphereFaces(S.data.rest, S.data.faces, c, radius)) {
      const v = S.erase ? 0 : 1;
      if (set[f] !== v) { set[f] = v; changed++; }
    }
    if (!changed) { history.cancelLast(); return; }
    afterStateChange();
    status(`sphere r=${radius}: ${changed} faces ${S.erase ? 'erased' : 'added'}`);
  }
});

canvas.addEventListener('contextmenu', (ev) => ev.preventDefault());

let gizmoBefore = null;
transform.addEventListener('dragging-changed', (ev) => {
  orbit.enabled = !ev.value;
  if (ev.value) {
    history.push();
    gizmoBefore = S.selected >= 0 ? S.handles[S.selected].target.slice() : null;
  } else {
    const h = S.handles[S.selected];
    if (gizmoBefore && h && gizmoBefore.every((x, k) => x === h.target[k])) history.cancelLast();
    gizmoBefore = null;
    flushTargets();
  }
});

transform.addEventListener('objectChange', () => {
  const h = S.handles[S.selected];
  if (!h) return;
  h.target = gizmoTarget.position.toArray();
  afterStateChange({ targetsOnly: true });
});

function setTool(tool) {
  S.tool = tool;
  for (const r of document.querySelectorAll('input[name=tool]')) r.checked = r.value === tool;
  if (tool === 'brush') {
    orbit.mouseButtons = { LEFT: null, MIDDLE: THREE.MOUSE.DOLLY, RIGHT: THREE.MOUSE.ROTATE };
  } else {
    orbit.mouseButtons = { LEFT: THREE.MOUSE.ROTATE, MIDDLE: THREE.MOUSE.DOLLY, RIGHT: THREE.MOUSE.PAN };
    $('brush-cursor').hidden = true;
  }
  // The gizmo only in the handle tool, so painting near a target paints.
  transform.enabled = tool === 'handle';
  transform.getHelper().visible = tool === 'handle';
  requestRender();
}

function setPaintTarget(t) {
  S.paintTarget = t;
  for (const r of document.querySelectorAll('input[name=target]')) r.checked = r.value === t;
}

function setErase(on) {
  S.erase = on;
  $('erase').checked = on;
  $('brush-cursor').classList.toggle('erase', on);
}

function setBrush(px) {
  S.brushPx = Math.max(4, Math.min(200, Math.round(px)));
  $('brush-radius').value = S.brushPx;
  $('brush-radius-value').textContent = S.brushPx;
}

function toggleHelp(show) {
  $('help').hidden = show === undefined ? !$('help').hidden : !show;
}

function setShowRest(on) {
  $('show-rest').checked = on;
  if (S.view) { S.view.showRest = on; meshDirty = true; }
  if (S.arapView) { S.arapView.showRest = on; arapDirty = true; }
  hud();
  requestRender();
}

function setShowArap(on) {
  $('show-arap').checked = on;
  arapGroup.visible = on;
  layoutArap();
  requestRender();
}

window.addEventListener('keydown', (ev) => {
  const t = ev.target;
  const typing = t && (t.tagName === 'INPUT' && !['checkbox', 'radio', 'range'].includes(t.type) ||
    t.tagName === 'TEXTAREA' || t.tagName === 'SELECT');
  const mod = ev.ctrlKey || ev.metaKey;
  const k = ev.key;
  if (mod && (k === 'z' || k === 'Z')) {
    if (typing) return;
    ev.preventDefault();
    if (ev.shiftKey) redo(); else undo();
    return;
  }
  if (mod && (k === 'y' || k === 'Y')) { if (typing) return; ev.preventDefault(); redo(); return; }
  if (mod && (k === 's' || k === 'S')) { ev.preventDefault(); saveJob(); return; }
  if (typing || mod || ev.altKey) return;
  switch (k) {
    case '?': toggleHelp(); break;
    case 'Escape': if (!$('help').hidden) toggleHelp(false); else stopJob(); break;
    case 'Enter': run(); break;
    case 'h': case 'H': setTool('handle'); break;
    case 'p': case 'P': setTool('brush'); break;
    case 'o': case 'O': setTool('sphere'); break;
    case 'r': case 'R': setPaintTarget('region'); break;
    case 'm': case 'M': setPaintTarget('rigid'); break;
    case 'e': case 'E': setErase(!S.erase); break;
    case '[': setBrush(S.brushPx / 1.25); break;
    case ']': setBrush(S.brushPx * 1.25); break;
    case 'g': setOp('grow'); break;
    case 'G': setOp('shrink'); break;
    case 'i': case 'I': setOp('invert'); break;
    case 'x': case 'X': setOp('clear'); break;
    case 'Delete': case 'Backspace': removeHandle(S.selected); break;
    case 'Tab':
      if (S.handles.length) { ev.preventDefault(); selectHandle((S.selected + 1) % S.handles.length); }
      break;
    case 'v': case 'V': setShowRest(!$('show-rest').checked); break;
    case 'a': case 'A': setShowArap(!$('show-arap').checked); break;
    case 'f': case 'F': frameCamera(); break;
    default: return;
  }
});

// ---------------------------------------------------------------------------------------------
// Jobs

function isRunning(j) {
  return j && !j.done;
}

function jobBody(method, resume) {
  const body = { spec: currentSpec(), method };
  const base = dirname(S.data.path);
  if (base) body.base = base;
  if (resume) body.resume = resume;
  return body;
}

async function run() {
  if (!S.data) { status('open a mesh first', true); return; }
  if (!S.handles.length) { status('add a handle first: click the surface', true); return; }
  if (S.job && isRunning(S.job)) { status('a job is running: Stop it first', true); return; }
  if (S.arap && isRunning(S.arap)) { status('the ARAP job is still running', true); return; }
  plot.clear();
  const t = performance.now();
  const job = await startEdit(null);
  if (job) logPush(S.runLog, { t, id: job.id });
}

async function startEdit(resumeId) {
  const body = jobBody('edit', resumeId);
  let created;
  try {
    try {
      created = await postJSON('/api/jobs', body);
    } catch (e) {
      // The old job may still hold the mesh: stop it, then start the resumed one.
      if (e.status !== 409 || !resumeId) throw e;
      await cancelAndWait(S.job);
      created = await postJSON('/api/jobs', body);
    }
  } catch (e) {
    status(`Run: ${e.message}`, true);
    return null;
  }
  const old = S.job;
  if (old && !old.done) {
    // The resumed job replaces it (the server may have stopped it already).
    if (old.es) old.es.close();
    old.done = true;
    old.status = 'replaced';
    postJSON(`/api/jobs/${old.id}/cancel`, {}).catch(() => {});
  }
  const job = {
    id: created.id, method: 'edit', status: 'loading', iteration: 0,
    iterations: created.iterations,
    roi: created.roi_vertices ? b64Uint32(created.roi_vertices) : null,
    handles: S.handles.map((h) => ({ face: h.face, bary: h.bary.slice() })),
    region: S.region.slice(), rigid: S.rigid.slice(),
    resumedFrom: resumeId, done: false,
  };
  S.job = job;
  S.jobsStarted++;
  S.selectionStale = false;
  S.lastProgress = null;
  if (resumeId) plot.nextJob();
  $('stop-btn').disabled = false;
  $('save-btn').disabled = true;
  $('run-btn').disabled = true;
  status(resumeId ? `job ${job.id} resumes from ${resumeId}` : `job ${job.id} started`);
  listen(job, {
    frame: (d) => {
      if (!job.roi) return;
      job.iteration = Math.max(job.iteration, d.iteration ?? 0);
      job.frameWanted = Math.max(job.frameWanted ?? -1, d.iteration ?? 0);
      pullFrame(job);
    },
    progress: (d) => {
      S.lastProgress = d;
      logPush(S.progressLog, { t: performance.now(), id: job.id, iteration: d.iteration, max_handle_error_pct: d.max_handle_error_pct });
      job.iteration = Math.max(job.iteration, d.iteration ?? 0);
      plot.add(d);
      requestLiveRender();
    },
    start: (d) => {
      job.status = 'running';
      if (d.roi_vertices) job.roi = b64Uint32(d.roi_vertices);
      if (d.iterations) job.iterations = d.iterations;
      if (!job.roi) return;
      // Vertices outside this job's ROI do not move in it.
      const inRoi = new Uint8Array(S.data.V);
      for (const v of job.roi) inRoi[v] = 1;
      const cur = S.view.current, rest = S.data.rest;
      for (let v = 0; v < S.data.V; v++) {
        if (!inRoi[v]) { cur[3 * v] = rest[3 * v]; cur[3 * v + 1] = rest[3 * v + 1]; cur[3 * v + 2] = rest[3 * v + 2]; }
      }
      meshDirty = true;
      requestRender();
    },
    preview: (d) => {
      const img = $('preview');
      img.src = `data:image/png;base64,${d.png}`;
      img.hidden = false;
    },
    done: async (d) => {
      if (S.job !== job) return;
      try {
        const buf = await getBinary(`/api/jobs/${job.id}/vertices?format=f32`);
        const P = new Float32Array(buf);
        if (P.length === S.view.current.length) { S.view.current.set(P); meshDirty = true; }
      } catch (e) {
        status(`job ${job.id}: ${e.message}`, true);
      }
      $('stop-btn').disabled = true;
      $('run-btn').disabled = false;
      $('save-btn').disabled = !(d.status === 'done' || d.status === 'stopped');
      const s = d.summary;
      if (d.status === 'failed') status(`job ${job.id} failed: ${d.error}`, true);
      else status(`job ${job.id} ${d.status}` + (s ? `: ${s.iterations_done ?? ''} iterations, handle error ${fmt(s.max_handle_error_pct)} % of diagonal` : ''));
      requestRender();
      if ($('arap-auto').checked && d.status !== 'failed') runArap();
    },
  });
  return job;
}

/** Fetches the job's latest ROI positions while the stream announces newer frames than the page
 * shows: one request at a time, so a page that renders slowly skips frames instead of queueing
 * them (the stream itself carries only their iterations). */
async function pullFrame(job) {
  if (job.pulling) return;
  job.pulling = true;
  try {
    while (!job.done && job.frameWanted > (job.frameShown ?? -1)) {
      const wanted = job.frameWanted;
      const res = await fetch(`/api/jobs/${job.id}/frame`, { cache: 'no-store' });
      if (!res.ok || job.done) break;
      const iteration = Number(res.headers.get('X-Iteration'));
      const positions = new Float32Array(await res.arrayBuffer());
      if (job.done) break;
      job.frameShown = Math.max(iteration, wanted);  // the latest frame, at least the one announced
      if (positions.length !== job.roi.length * 3) break;
      S.view.setRoiPositions(job.roi, positions);
      S.framesReceived++;
      S.lastFrameTime = performance.now();
      logPush(S.frameLog, { t: S.lastFrameTime, iteration });
      meshDirty = true;
      requestLiveRender();
    }
  } catch { /* the job went away; its done event says how */ }
  job.pulling = false;
}

/** Opens the job's event stream; `on` maps event names to handlers of the parsed data. */
function listen(job, on) {
  const es = new EventSource(`/api/jobs/${job.id}/events?positions=0`);
  job.es = es;
  for (const name of ['start', 'progress', 'frame', 'preview']) {
    es.addEventListener(name, (ev) => {
      if (job.done) return;
      let d;
      try { d = JSON.parse(ev.data); } catch { return; }
      on[name] && on[name](d);
      hud();
    });
  }
  es.addEventListener('done', (ev) => {
    es.close();
    let d = {};
    try { d = JSON.parse(ev.data); } catch { /* keep {} */ }
    finish(job, d, on);
  });
  es.onerror = async () => {
    // The stream broke without `done` (server gone, or the job unknown): ask for the status.
    if (job.done) return;
    try {
      const st = await getJSON(`/api/jobs/${job.id}`);
      if (!['loading', 'running'].includes(st.status)) {
        es.close();
        finish(job, { status: st.status, error: st.error, summary: st.summary }, on);
      }
    } catch (e) {
      es.close();
      finish(job, { status: 'failed', error: e.message, summary: null }, on);
    }
  };
}

function finish(job, d, on) {
  if (job.done) return;
  job.done = true;
  job.status = d.status || 'done';
  job.summary = d.summary;
  job.error = d.error;
  for (const w of job.waiters || []) w();
  job.waiters = [];
  on.done && on.done(d);
  hud();
}

function waitDone(job, ms = 15000) {
  if (!job || job.done) return Promise.resolve();
  return new Promise((resolve) => {
    (job.waiters ||= []).push(resolve);
    setTimeout(resolve, ms);
  });
}

async function cancelAndWait(job) {
  if (!job) return;
  try { await postJSON(`/api/jobs/${job.id}/cancel`, {}); } catch { /* already over */ }
  await waitDone(job);
}

async function resumeJob() {
  const old = S.job;
  if (!old || old.restarting) return;
  old.restarting = true;
  const job = await startEdit(old.id);
  if (!job) old.restarting = false;
}

async function stopJob() {
  const j = S.job;
  if (!j || !isRunning(j)) return;
  try {
    await postJSON(`/api/jobs/${j.id}/cancel`, {});
    status(`stopping job ${j.id}…`);
  } catch (e) {
    status(`Stop: ${e.message}`, true);
  }
}

// Target changes while a job runs: the latest targets, at most ~30 posts a second, one at a time.
const poster = { inflight: false, pending: false, last: 0, timer: null };

function targetsChanged() {
  poster.pending = true;
  pumpTargets();
}

function flushTargets() {
  if (poster.timer) { clearTimeout(poster.timer); poster.timer = null; poster.last = 0; }
  pumpTargets();
}

async function pumpTargets() {
  const j = S.job;
  if (!j || !isRunning(j) || j.method !== 'edit') { poster.pending = false; return; }
  if (poster.inflight || !poster.pending) return;
  const wait = TARGET_POST_MS - (performance.now() - poster.last);
  if (wait > 0) {
    if (!poster.timer) poster.timer = setTimeout(() => { poster.timer = null; pumpTargets(); }, wait);
    return;
  }
  poster.pending = false;
  poster.inflight = true;
  poster.last = performance.now();
  try {
    const sent = performance.now();
    const r = await postJSON(`/api/jobs/${j.id}/targets`, { targets: S.handles.map((h) => h.target) });
    S.targetPosts++;
    logPush(S.targetLog, { t: sent, answered: performance.now(), iteration: r && r.iteration });
  } catch (e) {
    if (!j.done) status(`targets: ${e.message}`, true);
  } finally {
    poster.inflight = false;
    pumpTargets();
  }
}

async function saveJob() {
  const j = S.job;
  if (!j || !j.done || !['done', 'stopped'].includes(j.status)) {
    status('nothing to save: run an edit and let it finish or stop it', true);
    return;
  }
  try {
    const r = await postJSON(`/api/jobs/${j.id}/save`, {});
    S.lastSaved = r;
    status(`saved ${r.mesh}\nand ${r.spec}`);
    loadFiles().catch(() => {});
  } catch (e) {
    status(`Save: ${e.message}`, true);
  }
}

async function runArap() {
  if (!S.data || !S.handles.length) { status('ARAP: add a handle first', true); return; }
  if (S.job && isRunning(S.job)) { status('ARAP runs after the edit: Stop it first', true); return; }
  if (S.arap && isRunning(S.arap)) return;
  let created;
  try {
    created = await postJSON('/api/jobs', jobBody('arap', null));
  } catch (e) {
    status(`ARAP: ${e.message}`, true);
    return;
  }
  const job = { id: created.id, method: 'arap', status: 'loading', iteration: 0, done: false };
  S.arap = job;
  hud();
  listen(job, {
    start: () => { job.status = 'running'; },
    done: async (d) => {
      if (S.arap !== job) return;
      if (d.status === 'failed') { status(`ARAP job ${job.id} failed: ${d.error}`, true); return; }
      try {
        const P = new Float32Array(await getBinary(`/api/jobs/${job.id}/vertices?format=f32`));
        if (!S.arapView) {
          S.arapView = new MeshView(S.data, textures);
          S.arapView.setFlat($('flat').checked);
          arapGroup.add(S.arapView.mesh);
        }
        S.arapView.current.set(P);
        S.arapView.showRest = S.view.showRest;
        S.arapView.setTint(S.region, S.rigid);
        arapDirty = true;
        const first = !$('show-arap').checked;
        setShowArap(true);
        if (first) frameCamera();
        status(`ARAP job ${job.id} ${d.status}: shown beside (A toggles)`);
      } catch (e) {
        status(`ARAP: ${e.message}`, true);
      }
    },
  });
}

/** The ARAP mesh stands to the right of the edit, one bounding-box width and a gap away. */
function layoutArap() {
  if (!S.data) return;
  const w = S.data.bboxMax[0] - S.data.bboxMin[0];
  arapGroup.position.set(w * 1.15, 0, 0);
  arapGroup.visible = $('show-arap').checked && !!S.arapView;
}

function updateLabels() {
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
function project(p) {
  const v = new THREE.Vector3(p[0], p[1], p[2]).project(camera);
  const r = canvas.getBoundingClientRect();
  return { x: r.left + (v.x + 1) / 2 * r.width, y: r.top + (1 - v.y) / 2 * r.height };
}

// ---------------------------------------------------------------------------------------------
// Wiring

$('mesh-select').onchange = (e) => { if (e.target.value) openMesh(e.target.value); };
$('spec-select').onchange = (e) => { if (e.target.value) openSpec(e.target.value); };
$('import-btn').onclick = () => $('import-file').click();
$('import-file').onchange = (e) => {
  const f = e.target.files[0];
  if (f) importSpecFile(f);
  e.target.value = '';
};
$('export-btn').onclick = exportSpec;
for (const r of document.querySelectorAll('input[name=tool]')) r.onchange = () => setTool(r.value);
for (const r of document.querySelectorAll('input[name=target]')) r.onchange = () => setPaintTarget(r.value);
$('erase').onchange = (e) => setErase(e.target.checked);
$('brush-radius').oninput = (e) => setBrush(Number(e.target.value));
$('grow-btn').onclick = () => setOp('grow');
$('shrink-btn').onclick = () => setOp('shrink');
$('invert-btn').onclick = () => setOp('invert');
$('clear-btn').onclick = () => setOp('clear');
$('undo-btn').onclick = undo;
$('redo-btn').onclick = redo;
$('mode').onchange = updateWeightPlaceholders;
$('run-btn').onclick = run;
$('stop-btn').onclick = stopJob;
$('save-btn').onclick = saveJob;
$('arap-btn').onclick = runArap;
$('show-rest').onchange = (e) => setShowRest(e.target.checked);
$('show-arap').onchange = (e) => setShowArap(e.target.checked);
$('flat').onchange = (e) => {
  S.view && S.view.setFlat(e.target.checked);
  S.arapView && S.arapView.setFlat(e.target.checked);
  requestRender();
};
$('frame-btn').onclick = frameCamera;
$('help-btn').onclick = () => toggleHelp();
$('help').onclick = () => toggleHelp(false);
updateWeightPlaceholders();
setTool('handle');

/** Read-only state for tests and scripts (docs/serve.md, "The page"). */
window.dragd3dEditor = Object.freeze({
  get ready() { return S.ready; },
  get meshPath() { return S.data ? S.data.path : null; },
  get vertexCount() { return S.data ? S.data.V : 0; },
  get faceCount() { return S.data ? S.data.F : 0; },
  get diagonal() { return S.data ? S.data.diagonal : null; },
  get handles() { return S.handles.map((h) => ({ face: h.face, barycentric: h.bary.slice(), target: h.target.slice() })); },
  get selectedHandle() { return S.selected; },
  get regionFaces() { return sel.toList(S.region); },
  get rigidFaces() { return sel.toList(S.rigid); },
  get jobId() { return S.job ? S.job.id : null; },
  get jobStatus() { return S.job ? S.job.status : null; },
  get iteration() { return S.job ? S.job.iteration : 0; },
  get jobsStarted() { return S.jobsStarted; },
  get framesReceived() { return S.framesReceived; },
  get lastFrameTime() { return S.lastFrameTime; },
  get lastProgress() { return S.lastProgress ? { ...S.lastProgress } : null; },
  get progressLog() { return S.progressLog.slice(); },
  get frameLog() { return S.frameLog.slice(); },
  get targetLog() { return S.targetLog.slice(); },
  get runLog() { return S.runLog.slice(); },
  get now() { return performance.now(); },
  get timeOrigin() { return performance.timeOrigin; },
  get targetPosts() { return S.targetPosts; },
  get targetsPending() { return poster.pending || poster.inflight || !!poster.timer; },
  get arapJobId() { return S.arap ? S.arap.id : null; },
  get arapStatus() { return S.arap ? S.arap.status : null; },
  get arapShown() { return !!S.arapView && arapGroup.visible; },
  get lastSaved() { return S.lastSaved ? { ...S.lastSaved } : null; },
  get lastError() { return S.lastError; },
  get showingRest() { return !!(S.view && S.view.showRest); },
  get background() { return BACKGROUND.slice(); },
  get renderIdle() { return !renderPending && !meshDirty && !liveTimer; },
  get softwareGL() { return softwareGL; },
  /** Page coordinates of a scene point [x, y, z]. */
  project: (p) => project(p),
});

async function boot() {
  resize();
  try {
    const files = await loadFiles();
    const want = new URLSearchParams(location.search).get('mesh');
    const open = want || files.open;
    if (open && (files.specs.includes(open) || /\.json$/i.test(open))) await openSpec(open);
    else if (open) await openMesh(open);
    else if (files.meshes.length === 1) await openMesh(files.meshes[0]);
    else status(`${files.meshes.length} meshes under ${files.root}: choose one`);
  } catch (e) {
    status(`cannot reach the server: ${e.message}`, true);
  }
}
boot();
