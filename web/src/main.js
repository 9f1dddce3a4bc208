// The dragd3d editor: orbit, handles with a translate gizmo, brush-painted region and rigidity
// mask, jobs on the server with the mesh following the SSE frames live (docs/serve.md). This
// module wires the page's controls to the modules that do the work and boots the page.
import * as sel from './selection.js';
import { $, S, isRunning } from './state.js';
import {
  arapGroup, BACKGROUND, softwareGL, hooks, resize, requestRender, renderIdle, frameCamera,
  updateLabels, project, canvas, orbit, cameraState, setCameraState, isOrtho,
} from './scene.js';
import { status, plot, hud, currentWarnings } from './status.js';
import { sessionHooks, saveSession, saveSessionSoon, lastMesh } from './session.js';
import { wire } from './wire.js';
import { arapMarkerCount, updateArapMarkers, updateHandleVisuals, growRegionToHandles } from './handles.js';
import { updateWeightPlaceholders } from './form.js';
import { loadFiles, openMesh } from './files.js';
import { openSpec, importSpecFile, exportSpec } from './specio.js';
import { undo, redo, afterStateChange } from './changes.js';
import { setOp, flippedShown } from './paint.js';
import { setTool, setPaintTarget, setErase, setXray, setBrush, toggleHelp, setShowRest, setShowArap } from './tools.js';
import { run, stopJob, saveJob, runArap, targetsPending } from './jobs.js';
import './input.js';

wire.stateChanged = afterStateChange;
wire.filesChanged = () => { loadFiles().catch(() => {}); };
wire.redraw = requestRender;
hooks.meshRefreshed = updateHandleVisuals;
hooks.rendered = () => { plot.draw(); updateLabels(); updateArapMarkers(); };
sessionHooks.camera = cameraState;
sessionHooks.setCamera = setCameraState;
orbit.addEventListener('change', saveSessionSoon);

$('mesh-select').onchange = (e) => { if (e.target.value) openMesh(e.target.value); };
$('spec-select').onchange = (e) => { if (e.target.value) openSpec(e.target.value); };
$('import-btn').onclick = () => $('import-file').click();
$('import-file').onchange = (e) => {
  const f = e.target.files[0];
  if (f) importSpecFile(f);
  e.target.value = '';
};
$('export-btn').onclick = exportSpec;
// A tool or a toggle chosen with the mouse hands the keys back to the view (so ] after a click
// on Brush resizes the brush); buttons keep the focus, so Enter on them is theirs (issue 29, 9).
const toView = () => canvas.focus({ preventScroll: true });
for (const r of document.querySelectorAll('input[name=tool]')) r.onchange = () => { setTool(r.value); toView(); };
for (const r of document.querySelectorAll('input[name=target]')) r.onchange = () => { setPaintTarget(r.value); toView(); };
$('erase').onchange = (e) => { setErase(e.target.checked); toView(); };
$('xray').onchange = (e) => { setXray(e.target.checked); toView(); };
$('brush-radius').oninput = (e) => setBrush(Number(e.target.value));
$('grow-btn').onclick = () => setOp('grow');
$('shrink-btn').onclick = () => setOp('shrink');
$('invert-btn').onclick = () => setOp('invert');
$('clear-btn').onclick = () => setOp('clear');
$('undo-btn').onclick = undo;
$('redo-btn').onclick = redo;
$('mode').onchange = updateWeightPlaceholders;
$('prior').addEventListener('change', updateWeightPlaceholders);
// The form is part of the session: kept as it is typed.
for (const el of document.querySelectorAll('#panel input, #panel select')) {
  if (el.type === 'file') continue;
  el.addEventListener('input', () => { S.dirty = true; saveSessionSoon(); });
  el.addEventListener('change', saveSessionSoon);
}
$('run-btn').onclick = run;
$('grow-to-handles').onclick = growRegionToHandles;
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

// Leaving: the session is kept; ask first when there is unsaved work (handles placed or moved
// since the last Save or Export) or a job still running.
window.addEventListener('beforeunload', (ev) => {
  saveSession();
  if ((S.dirty && S.handles.length) || (S.job && isRunning(S.job))) {
    ev.preventDefault();
    ev.returnValue = '';
  }
});
window.addEventListener('pagehide', saveSession);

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
  /** The loss plot's points: [x (iteration, after the previous job's when resumed), loss]. */
  get plotPoints() { return plot.points.map((p) => [p.x, p.loss]); },
  get frameLog() { return S.frameLog.slice(); },
  get renderLog() { return S.renderLog.slice(); },
  get targetLog() { return S.targetLog.slice(); },
  get runLog() { return S.runLog.slice(); },
  get now() { return performance.now(); },
  get timeOrigin() { return performance.timeOrigin; },
  get targetPosts() { return S.targetPosts; },
  get targetsPending() { return targetsPending(); },
  get arapJobId() { return S.arap ? S.arap.id : null; },
  get arapStatus() { return S.arap ? S.arap.status : null; },
  get arapShown() { return !!S.arapView && arapGroup.visible; },
  get lastSaved() { return S.lastSaved ? { ...S.lastSaved } : null; },
  get lastError() { return S.lastError; },
  get showingRest() { return !!(S.view && S.view.showRest); },
  get background() { return BACKGROUND.slice(); },
  get renderIdle() { return renderIdle(); },
  get softwareGL() { return softwareGL; },
  get pickedHandles() { return [...S.picked].sort((a, b) => a - b); },
  get camera() { return cameraState(); },
  get orthographic() { return isOrtho(); },
  get warnings() { return currentWarnings(); },
  get jobWarnings() { return S.job && S.job.warnings ? S.job.warnings.slice() : []; },
  get metrics() { return S.metrics ? { ...S.metrics } : null; },
  get arapMetrics() { return S.arapMetrics ? { ...S.arapMetrics } : null; },
  get arapSummary() { return S.arap && S.arap.summary ? { ...S.arap.summary } : null; },
  get arapMarkers() { return arapMarkerCount(); },
  /** Faces painted as flipped on the mesh (the edit's metrics' list, while its result shows). */
  get flippedShown() { const f = flippedShown(S.job, S.metrics); return f ? sel.count(f) : 0; },
  get jobSummary() { return S.job && S.job.summary ? { ...S.job.summary } : null; },
  get resumedFrom() { return S.job ? S.job.resumedFrom ?? null : null; },
  get offline() { return S.offline; },
  get dirty() { return S.dirty; },
  get xray() { return S.xray; },
  get modal() { return S.modal ? S.modal.kind : null; },
  get shownPositions() { return S.view ? Array.from(S.view.shown) : []; },
  get restPositions() { return S.data ? Array.from(S.data.rest) : []; },
  /** Page coordinates of a scene point [x, y, z]. */
  project: (p) => project(p),
});

async function boot() {
  resize();
  let files;
  try {
    files = await loadFiles();
  } catch (e) {
    // Not up yet, or gone: say so and try again.
    S.offline = e.status === 0;
    status(`cannot reach the server: ${e.message}; retrying every 2 s…`, true);
    hud();
    setTimeout(boot, 2000);
    return;
  }
  S.offline = false;
  try {
    const want = new URLSearchParams(location.search).get('mesh');
    const last = lastMesh();
    const open = want || files.open || (last && files.meshes.includes(last) ? last : null);
    if (open && (files.specs.includes(open) || /\.json$/i.test(open))) await openSpec(open);
    else if (open) await openMesh(open);
    else if (files.meshes.length === 1) await openMesh(files.meshes[0]);
    else status(`${files.meshes.length} meshes under ${files.root}: choose one`);
  } catch (e) {
    status(`${e.message}`, true);
  }
  hud();
}
boot();
