// The region of influence and the rigidity mask: their tint, the set the tools paint, and the
// grow / shrink / invert / clear operations.
import * as sel from './selection.js';
import { $, S, activeSet } from './state.js';
import { wire } from './wire.js';
import { requestRender } from './scene.js';
import { status } from './status.js';
import { history } from './history.js';

export function applySelectionDisplay() {
  if (!S.view) return;
  S.view.setTint(S.region, S.rigid, flippedShown(S.job, S.metrics));
  $('sel-counts').textContent = `region ${sel.count(S.region) || 'all'} · mask ${sel.count(S.rigid)} faces`;
  requestRender();
}

export function setActiveSet(set) {
  if (S.paintTarget === 'rigid') S.rigid = set; else S.region = set;
}

/** The flipped faces of the edit's result as a per-face set: those of its metrics (the faces
 *  `dragd3d metrics` counts), while the mesh shows that result; else null. */
export function flippedShown(job, metrics) {
  const list = job && job.done && metrics && metrics.id === job.id && metrics.flipped_faces && metrics.flipped_faces.faces;
  return list && list.length ? sel.fromList(list, S.data.F) : null;
}

export function setOp(op) {
  if (!S.data) return;
  history.push();
  const cur = activeSet();
  let next;
  if (op === 'grow') next = sel.grow(cur, S.data.faces, S.vf);
  else if (op === 'shrink') next = sel.shrink(cur, S.data.faces, S.vf);
  else if (op === 'invert') next = sel.invert(cur);
  else next = new Uint8Array(S.data.F);
  if (sel.sameSet(cur, next)) { history.cancelLast(); return; }
  setActiveSet(next);
  wire.stateChanged();
  status(`${op} ${S.paintTarget === 'rigid' ? 'mask' : 'region'}: ${sel.count(next)} faces`);
}
