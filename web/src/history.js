// Undo / redo of the editable state (handles, region, mask), and what a change of it feeds: the
// display and the running job (its targets, or a resumed job).
import * as sel from './selection.js';
import { S, isRunning } from './state.js';
import { requestRender } from './scene.js';
import { status, hud } from './status.js';
import { rebuildHandles, updateHandleVisuals, refreshHandleInputs, attachGizmo } from './handles.js';
import { applySelectionDisplay } from './paint.js';
import { targetsChanged, resumeJob, stopJob } from './jobs.js';

export const history = new sel.History(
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

export function undo() {
  if (history.undo()) { afterStateChange(); status('undone'); }
}

export function redo() {
  if (history.redo()) { afterStateChange(); status('redone'); }
}

/** Everything the state feeds: the display, and the running job (targets or a resumed job). */
export function afterStateChange({ targetsOnly = false } = {}) {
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

export function sameHandles(a, b) {
  if (!a || a.length !== b.length) return false;
  return a.every((h, i) => h.face === b[i].face && h.bary.every((w, k) => w === b[i].bary[k]));
}

export function sameSet(a, b) {
  if (!a || a.length !== b.length) return false;
  for (let i = 0; i < a.length; i++) if (a[i] !== b[i]) return false;
  return true;
}
