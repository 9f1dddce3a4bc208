// Pointer and keyboard: clicks and strokes of the tools on the canvas, the gizmo's drags, the
// tool and view toggles, and the shortcuts.
import * as THREE from 'three';
import * as sel from './selection.js';
import { $, S } from './state.js';
import {
  canvas, transform, orbit, gizmoTarget, arapGroup, requestRender, markMeshDirty, markArapDirty,
  layoutArap, frameCamera,
} from './scene.js';
import { status, hud } from './status.js';
import { selectHandle, addHandle, removeHandle } from './handles.js';
import { history, undo, redo, afterStateChange } from './history.js';
import { applySelectionDisplay, activeSet, setOp } from './paint.js';
import { pickSurface, pickHandle, renderFaceIds, dab } from './picking.js';
import { run, stopJob, saveJob, flushTargets } from './jobs.js';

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

export function setTool(tool) {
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

export function setPaintTarget(t) {
  S.paintTarget = t;
  for (const r of document.querySelectorAll('input[name=target]')) r.checked = r.value === t;
}

export function setErase(on) {
  S.erase = on;
  $('erase').checked = on;
  $('brush-cursor').classList.toggle('erase', on);
}

export function setBrush(px) {
  S.brushPx = Math.max(4, Math.min(200, Math.round(px)));
  $('brush-radius').value = S.brushPx;
  $('brush-radius-value').textContent = S.brushPx;
}

export function toggleHelp(show) {
  $('help').hidden = show === undefined ? !$('help').hidden : !show;
}

export function setShowRest(on) {
  $('show-rest').checked = on;
  if (S.view) { S.view.showRest = on; markMeshDirty(); }
  if (S.arapView) { S.arapView.showRest = on; markArapDirty(); }
  hud();
  requestRender();
}

export function setShowArap(on) {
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
