// What a change of the editable state feeds: the display, the running job (its targets, or a
// resumed job), the ended job (a target moved after it: go on from its pose) and the session
// kept in local storage; undo and redo, which are such changes.
import * as sel from './selection.js';
import { sameHandles, sameSet } from './selection.js';
import { S, isRunning } from './state.js';
import { requestRender, transform } from './scene.js';
import { status, hud } from './status.js';
import { history } from './history.js';
import { rebuildHandles, updateHandleVisuals, refreshHandleInputs, attachGizmo } from './handles.js';
import { applySelectionDisplay } from './paint.js';
import { targetsChanged, resumeJob, stopJob, resumeAfterEnd } from './jobs.js';
import { saveSessionSoon } from './session.js';

export function undo() {
  if (history.undo()) { afterStateChange(); status(`undone: ${describeState()}`); } else status('nothing to undo');
}

export function redo() {
  if (history.redo()) { afterStateChange(); status(`redone: ${describeState()}`); } else status('nothing to redo');
}

function describeState() {
  return `${S.handles.length} handle(s), region ${sel.count(S.region) || 'all'}, mask ${sel.count(S.rigid)} faces`;
}

/** Everything the state feeds: the display, and the running job (targets or a resumed job). */
export function afterStateChange({ targetsOnly = false } = {}) {
  if (!targetsOnly) {
    S.runAnyway = false;
    countUnheldAreas();
  }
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
  } else if (j && j.done && j.method === 'edit' && ['done', 'stopped'].includes(j.status) && targetsOnly &&
             sameHandles(j.handles, S.handles) && sameSet(j.region, S.region) && sameSet(j.rigid, S.rigid)) {
    // A target moved after the job ended: go on from its pose once the move is over.
    S.resumeWanted = true;
    if (!transform.dragging && !S.modal) resumeAfterEnd();
  } else if (j && j.done && j.method === 'edit' && targetsOnly && !transform.dragging && !S.modal) {
    // It cannot go on from there (it failed, or the handles, region or mask changed): say so.
    status(`job ${j.id} ended (${j.status}) and cannot go on from its pose with these handles, region and mask: Run (Enter) starts again`);
  }
  S.dirty = true;
  saveSessionSoon();
  hud();
}

/** S.unheldAreas: the region's painted areas that hold no handle (said before Run). */
export function countUnheldAreas() {
  S.unheldAreas = S.data ? sel.areasWithoutHandle(S.region, S.data.faces, S.vf, S.handles.map((h) => h.face)) : 0;
}
