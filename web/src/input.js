// Pointer and keyboard: clicks and strokes of the tools on the canvas, the gizmo's drags, G / R / S
// on the selected targets, the tool and view toggles, and the shortcuts (Blender's navigation
// and transform keys; the keymap is in the help overlay and docs/serve.md). Keys go to the view
// only: while a button, a field or the help has the focus, they do what that control does, and
// moving the mouse over the view gives it the keys back.
import * as THREE from 'three';
import * as sel from './selection.js';
import * as xf from './xform.js';
import { $, S, activeSet } from './state.js';
import {
  canvas, transform, orbit, gizmoTarget, camera, frameCamera, setOrtho, isOrtho, viewFrom, frameOn, zoomBy,
} from './scene.js';
import { status, hud } from './status.js';
import {
  selectHandle, selectAllHandles, pickedHandles, addHandle, removeHandles, attachGizmo, handleObjects,
} from './handles.js';
import { history } from './history.js';
import { undo, redo, afterStateChange } from './changes.js';
import { applySelectionDisplay, setOp } from './paint.js';
import { pickSurface, pickHandle, renderFaceIds, prepareXray, dab } from './picking.js';
import { run, stopJob, saveJob, flushTargets } from './jobs.js';
import {
  setTool, setPaintTarget, setErase, setXray, setBrush, toggleHelp, setShowRest, setShowArap,
} from './tools.js';

let press = null; // {x, y, t, gizmo, stroke, last}
let mouse = null; // the last pointer position over the page (client px)

function canvasXY(ev) {
  const r = canvas.getBoundingClientRect();
  return [ev.clientX - r.left, ev.clientY - r.top];
}

window.addEventListener('pointermove', (ev) => {
  if (ctrlZoom != null) { zoomBy(Math.exp((ev.clientY - ctrlZoom) * 0.005)); ctrlZoom = ev.clientY; }
  mouse = [ev.clientX, ev.clientY];
  if (S.modal) updateModal();
}, true);

// Ctrl+middle drag zooms (Blender): up closer, down away. Before the orbit sees it (it would pan).
let ctrlZoom = null;
canvas.addEventListener('pointerdown', (ev) => {
  if (ev.button !== 1 || !(ev.ctrlKey || ev.metaKey) || S.modal) return;
  ev.preventDefault();
  ev.stopImmediatePropagation();
  ctrlZoom = ev.clientY;
  canvas.setPointerCapture(ev.pointerId);
}, true);

// A press on a handle that is not the active one grabs its target: it becomes the active one
// and follows the mouse until the button is released (the gizmo drags the active one; the
// orbit never sees the press). Shift+click adds a handle to the selection or takes it out. A
// marker wins over the active gizmo's pick zones round it (they reach past their drawn arrows,
// and a target placed beside the active one often lies in them): what is drawn under the
// pointer is what the press takes.
canvas.addEventListener('pointerdown', (ev) => {
  if (S.modal || ev.button !== 0 || S.tool !== 'handle' || !S.view) return;
  const hi = pickHandle(ev, handleObjects());
  if (hi < 0) return;
  if (ev.shiftKey) {  // Shift+click on a marker: into or out of the selection, never a gizmo drag
    ev.preventDefault();
    ev.stopImmediatePropagation();
    selectHandle(hi, { toggle: true });
    return;
  }
  if (hi === S.selected) return;
  ev.preventDefault();
  ev.stopImmediatePropagation();
  selectHandle(hi);
  mouse = [ev.clientX, ev.clientY];
  startModal('grab', { drag: true });
  canvas.setPointerCapture(ev.pointerId);
}, true);

window.addEventListener('pointerup', (ev) => {
  if (ev.button === 1) ctrlZoom = null;
  if (ev.button === 0 && S.modal && S.modal.drag) endModal(true);
}, true);

// During G / R / S a press ends it, before the gizmo and the orbit see it: left click confirms,
// right click cancels (as Blender).
canvas.addEventListener('pointerdown', (ev) => {
  if (!S.modal || S.modal.drag) return;
  ev.preventDefault();
  ev.stopImmediatePropagation();
  endModal(ev.button === 0);
}, true);

canvas.addEventListener('pointerdown', (ev) => {
  canvas.focus({ preventScroll: true });
  if (ev.button !== 0 || !S.view) return;
  const [x, y] = canvasXY(ev);
  press = { x, y, t: performance.now(), gizmo: transform.dragging, stroke: false, changed: 0, last: [x, y] };
  if (S.tool === 'brush' && !press.gizmo) {
    renderFaceIds();
    if (S.xray) prepareXray();
    history.push();
    press.stroke = true;
    press.changed += dab(x, y);
    applySelectionDisplay();
    canvas.setPointerCapture(ev.pointerId);
  }
});

canvas.addEventListener('pointermove', (ev) => {
  // The keys follow the mouse (as in Blender): over the view, a focused button or toggle gives
  // the focus back; a text field keeps it.
  const a = document.activeElement;
  if (a && a !== canvas && $('help').hidden && !isTextEntry(a)) canvas.focus({ preventScroll: true });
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
    const hi = pickHandle(ev, handleObjects());
    if (hi >= 0) { selectHandle(hi, { toggle: ev.shiftKey }); return; }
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

// A gizmo drag moves every selected target by the active one's move.
let gizmoBefore = null;
transform.addEventListener('dragging-changed', (ev) => {
  orbit.enabled = !ev.value;
  if (ev.value) {
    history.push();
    gizmoBefore = pickedHandles().map((i) => [i, S.handles[i].target.slice()]);
  } else {
    const h = S.handles[S.selected];
    const active = gizmoBefore && gizmoBefore.find(([i]) => i === S.selected);
    if (active && h && active[1].every((x, k) => x === h.target[k])) history.cancelLast();
    gizmoBefore = null;
    flushTargets();
  }
});

transform.addEventListener('objectChange', () => {
  const h = S.handles[S.selected];
  if (!h) return;
  const p = gizmoTarget.position.toArray();
  const active = gizmoBefore && gizmoBefore.find(([i]) => i === S.selected);
  if (active) {
    const d = [0, 1, 2].map((k) => p[k] - active[1][k]);
    for (const [i, t0] of gizmoBefore) S.handles[i].target = [0, 1, 2].map((k) => t0[k] + d[k]);
  } else {
    h.target = p;
  }
  afterStateChange({ targetsOnly: true });
});

// ---------------------------------------------------------------------------------------------
// G / R / S: grab, rotate, scale the selected targets (Blender's modal transforms)

const KINDS = { g: 'grab', r: 'rotate', s: 'scale' };

/** G / R / S on the selected targets; `drag`: a press-drag-release grab (ends on release). */
function startModal(kind, { drag = false } = {}) {
  if (!S.view) return;
  const idx = pickedHandles();
  if (!idx.length) { status(`${kind}: select a handle first (click it; Shift+click adds, A selects all)`, true); return; }
  history.push();
  const start = idx.map((i) => S.handles[i].target.slice());
  // Rotate and scale turn one target about its handle's point (its drag), several about their
  // centre (Blender's median point).
  const pivot = kind !== 'grab' && idx.length === 1
    ? S.view.pointOn(S.handles[idx[0]].face, S.handles[idx[0]].bary)
    : xf.centroid(start);
  const m = mouse || (() => { const r = canvas.getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2]; })();
  S.modal = {
    kind, idx, start, pivot, axis: null, typed: '', mouse0: m.slice(), drag,
    describe() {
      const v = this.typed ? ` ${this.typed}` : '';
      const ax = this.axis == null ? '' : ` along ${'XYZ'[this.axis]}`;
      return `${this.kind}${ax}${v}: move the mouse or type a value (${this.kind === 'grab' ? 'distance' : this.kind === 'rotate' ? 'degrees' : 'factor'}); ` +
        'X / Y / Z: axis; Enter or click: confirm; Esc or right click: cancel';
    },
  };
  orbit.enabled = false;
  attachGizmo();
  updateModal();
  status(S.modal.describe());
  hud();
}

/** A point of the page (client px) on the plane through `p` facing the camera. */
function unprojectAt(client, p) {
  camera.updateMatrixWorld();
  const r = canvas.getBoundingClientRect();
  const z = new THREE.Vector3(...p).project(camera).z;
  return new THREE.Vector3(((client[0] - r.left) / r.width) * 2 - 1, -((client[1] - r.top) / r.height) * 2 + 1, z)
    .unproject(camera).toArray();
}

function screenOf(p) {
  const v = new THREE.Vector3(...p).project(camera);
  const r = canvas.getBoundingClientRect();
  return [r.left + (v.x + 1) / 2 * r.width, r.top + (1 - v.y) / 2 * r.height];
}

function updateModal() {
  const M = S.modal;
  if (!M) return;
  const typed = xf.parseTyped(M.typed);
  const cur = mouse || M.mouse0;
  let next;
  if (M.kind === 'grab') {
    let d;
    if (typed != null) d = xf.typedDelta(typed, M.axis);
    else {
      const a = unprojectAt(M.mouse0, M.pivot), b = unprojectAt(cur, M.pivot);
      d = [0, 1, 2].map((k) => b[k] - a[k]);
    }
    next = xf.grab(M.start, d, M.axis);
  } else if (M.kind === 'rotate') {
    let deg = typed;
    if (deg == null) {
      const c = screenOf(M.pivot);
      const a0 = Math.atan2(M.mouse0[1] - c[1], M.mouse0[0] - c[0]);
      const a1 = Math.atan2(cur[1] - c[1], cur[0] - c[0]);
      deg = -(a1 - a0) * 180 / Math.PI;  // screen y points down
    }
    const view = new THREE.Vector3();
    camera.getWorldDirection(view);
    next = xf.rotate(M.start, M.pivot, xf.rotationAxis(M.axis, view.negate().toArray()), deg);
  } else {
    let f = typed;
    if (f == null) {
      const c = screenOf(M.pivot);
      const d0 = Math.hypot(M.mouse0[0] - c[0], M.mouse0[1] - c[1]);
      f = d0 > 1 ? Math.hypot(cur[0] - c[0], cur[1] - c[1]) / d0 : 1;
    }
    next = xf.scale(M.start, M.pivot, f, M.axis);
  }
  M.idx.forEach((i, k) => { S.handles[i].target = next[k]; });
  afterStateChange({ targetsOnly: true });
}

function endModal(confirm) {
  const M = S.modal;
  if (!M) return;
  if (!confirm) M.idx.forEach((i, k) => { S.handles[i].target = M.start[k].slice(); });
  const moved = M.idx.some((i, k) => S.handles[i].target.some((x, c) => x !== M.start[k][c]));
  if (!moved) history.cancelLast();
  S.modal = null;
  orbit.enabled = true;
  afterStateChange({ targetsOnly: true });
  attachGizmo();
  flushTargets();
  status(confirm ? (moved ? `${M.kind}: ${M.idx.length} target(s) moved` : `${M.kind}: nothing moved`) : `${M.kind} cancelled`);
  hud();
}

function modalKey(ev) {
  const M = S.modal;
  const k = ev.key;
  if (k === 'Escape') endModal(false);
  else if (k === 'Enter' || k === ' ') endModal(true);
  else if ('xyzXYZ'.includes(k) && k.length === 1) {
    const a = 'xyz'.indexOf(k.toLowerCase());
    M.axis = M.axis === a ? null : a;
    updateModal();
  } else if (/^[0-9.]$/.test(k) || (k === '-' && !M.typed)) {
    M.typed += k;
    updateModal();
  } else if (k === 'Backspace') {
    M.typed = M.typed.slice(0, -1);
    updateModal();
  } else if (KINDS[k.toLowerCase()] && KINDS[k.toLowerCase()] !== M.kind) {
    // Another of G / R / S: switch, from the targets as they were.
    const kind = KINDS[k.toLowerCase()];
    endModal(false);
    startModal(kind);
    return;
  } else return;
  ev.preventDefault();
  if (S.modal) { status(S.modal.describe()); hud(); }
}

// ---------------------------------------------------------------------------------------------
// Tools and toggles

function frameSelected() {
  const idx = pickedHandles();
  if (!idx.length) { frameCamera(); return; }
  const pts = [];
  for (const i of idx) {
    const h = S.handles[i];
    pts.push(h.target, S.view.pointOn(h.face, h.bary));
  }
  frameOn(xf.centroid(idx.map((i) => S.handles[i].target)), pts, 0.05 * S.data.diagonal);
}

// ---------------------------------------------------------------------------------------------
// Keyboard

function isTextEntry(el) {
  return el && (el.tagName === 'INPUT' && !['checkbox', 'radio', 'range', 'button', 'submit'].includes(el.type) ||
    el.tagName === 'TEXTAREA' || el.tagName === 'SELECT' || el.isContentEditable);
}

/** True when the keys belong to the view: nothing but the page or the canvas has the focus. */
function viewHasKeys() {
  const a = document.activeElement;
  return !a || a === document.body || a === document.documentElement || a === canvas;
}

const NUMPAD_VIEWS = {
  Numpad1: [[0, 0, 1], [0, 0, -1]],   // front (+Z, the front of DESIGN §1.5) / back
  Numpad3: [[1, 0, 0], [-1, 0, 0]],   // right / left
  Numpad7: [[0, 1, 0], [0, -1, 0]],   // top / bottom
};

window.addEventListener('keydown', (ev) => {
  const mod = ev.ctrlKey || ev.metaKey;
  const k = ev.key;
  // Ctrl+S saves from anywhere (a field too): the browser's "save page" is never what is meant.
  if (mod && (k === 's' || k === 'S')) { ev.preventDefault(); saveJob(); return; }
  const helpOpen = !$('help').hidden;
  if (helpOpen) {
    if (k === 'Escape' || k === '?') { ev.preventDefault(); toggleHelp(false); }
    return;  // a dialog: no other shortcut
  }
  if (!viewHasKeys()) {
    // A button, a field: the key is theirs. Enter or Esc in a field ends the typing and gives
    // the keys back to the view (the blur commits the value: its change event). At once, not
    // in a timer: the browser runs input before timers, so the next key could beat it.
    const a = document.activeElement;
    if ((k === 'Enter' || k === 'Escape') && isTextEntry(a) && a.tagName !== 'SELECT' && a.tagName !== 'TEXTAREA') a.blur();
    return;
  }
  if (S.modal) { modalKey(ev); return; }
  if (mod && (k === 'z' || k === 'Z')) { ev.preventDefault(); if (ev.shiftKey) redo(); else undo(); return; }
  if (mod && (k === 'y' || k === 'Y')) { ev.preventDefault(); redo(); return; }
  if (mod && (k === '+' || k === '=' || ev.code === 'NumpadAdd')) { ev.preventDefault(); setOp('grow'); return; }
  if (mod && (k === '-' || k === '_' || ev.code === 'NumpadSubtract')) { ev.preventDefault(); setOp('shrink'); return; }
  if (mod && (k === 'i' || k === 'I')) { ev.preventDefault(); setOp('invert'); return; }
  if (!mod && (ev.code === 'NumpadAdd' || ev.code === 'NumpadSubtract')) {
    ev.preventDefault();
    zoomBy(ev.code === 'NumpadAdd' ? 1 / 1.2 : 1.2);
    return;
  }
  const view = NUMPAD_VIEWS[ev.code];
  if (view && !ev.altKey) { ev.preventDefault(); viewFrom(view[mod ? 1 : 0]); return; }
  if (ev.code === 'Numpad5') { ev.preventDefault(); setOrtho(!isOrtho()); status(isOrtho() ? 'orthographic view (Numpad 5: perspective)' : 'perspective view (Numpad 5: orthographic)'); return; }
  if (ev.code === 'NumpadDecimal') { ev.preventDefault(); frameSelected(); return; }
  if (mod) return;
  if (ev.altKey) {
    if (k === 'a' || k === 'A' || ev.code === 'KeyA') { ev.preventDefault(); selectAllHandles(false); }
    else if (ev.code === 'KeyX') { ev.preventDefault(); setOp('clear'); }
    else if (ev.code === 'KeyZ') { ev.preventDefault(); setXray(!S.xray); status(`X-ray ${S.xray ? 'on: the brush paints through the mesh' : 'off'}`); }
    return;
  }
  switch (k) {
    case '?': toggleHelp(); break;
    case 'Escape': stopJob(); break;
    case 'Enter': run(); break;
    case 'g': case 'G': startModal('grab'); break;
    case 'r': case 'R': startModal('rotate'); break;
    case 's': case 'S': startModal('scale'); break;
    case 'h': case 'H': setTool('handle'); break;
    case 'p': case 'P': setTool('brush'); break;
    case 'o': case 'O': setTool('sphere'); break;
    case 'm': case 'M': setPaintTarget(S.paintTarget === 'rigid' ? 'region' : 'rigid'); break;
    case 'e': case 'E': setErase(!S.erase); break;
    case '[': setBrush(S.brushPx / 1.25); break;
    case ']': setBrush(S.brushPx * 1.25); break;
    case 'a': case 'A': selectAllHandles(true); break;
    case 'x': case 'X': case 'Delete': case 'Backspace': removeHandles(pickedHandles()); break;
    case 'Tab':
      if (S.handles.length) { ev.preventDefault(); selectHandle((S.selected + 1) % S.handles.length); }
      break;
    case 'v': setShowRest(!$('show-rest').checked); break;
    case 'V': setShowArap(!$('show-arap').checked); break;
    case 'f': case 'F': case 'Home': frameCamera(); break;
    default: return;
  }
  ev.preventDefault();
});
