// The tools and the view's toggles: the active tool (and what the mouse buttons do in it), the
// paint target, erase, X-ray, the brush size, the help overlay, the rest pose and the ARAP result
// beside.
import * as THREE from 'three';
import { $, S } from './state.js';
import { canvas, transform, orbit, arapGroup, requestRender, markMeshDirty, markArapDirty, layoutArap } from './scene.js';
import { hud } from './status.js';
import { saveSessionSoon } from './session.js';

export function setTool(tool) {
  S.tool = tool;
  for (const r of document.querySelectorAll('input[name=tool]')) r.checked = r.value === tool;
  // Blender's navigation: middle drag orbits (Shift: pans), the wheel zooms; the left button
  // orbits on empty space too, except in the brush tool, where it paints (the right orbits).
  if (tool === 'brush') {
    orbit.mouseButtons = { LEFT: null, MIDDLE: THREE.MOUSE.ROTATE, RIGHT: THREE.MOUSE.ROTATE };
  } else {
    orbit.mouseButtons = { LEFT: THREE.MOUSE.ROTATE, MIDDLE: THREE.MOUSE.ROTATE, RIGHT: THREE.MOUSE.PAN };
    $('brush-cursor').hidden = true;
  }
  // The gizmo only in the handle tool, so painting near a target paints.
  transform.enabled = tool === 'handle';
  transform.getHelper().visible = tool === 'handle';
  saveSessionSoon();
  requestRender();
}

export function setPaintTarget(t) {
  S.paintTarget = t;
  for (const r of document.querySelectorAll('input[name=target]')) r.checked = r.value === t;
  saveSessionSoon();
}

export function setErase(on) {
  S.erase = on;
  $('erase').checked = on;
  $('brush-cursor').classList.toggle('erase', on);
}

export function setXray(on) {
  S.xray = on;
  $('xray').checked = on;
  $('brush-cursor').classList.toggle('xray', on);
  saveSessionSoon();
}

export function setBrush(px) {
  S.brushPx = Math.max(4, Math.min(200, Math.round(px)));
  $('brush-radius').value = S.brushPx;
  $('brush-radius-value').textContent = S.brushPx;
}

export function toggleHelp(show) {
  $('help').hidden = show === undefined ? !$('help').hidden : !show;
  if (!$('help').hidden) $('help').focus({ preventScroll: true });
  else canvas.focus({ preventScroll: true });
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
