// The dragd3d editor: orbit, handles with a translate gizmo, brush-painted region and rigidity
// mask, jobs on the server with the mesh following the SSE frames live (docs/serve.md). This
// module wires the page's controls to the modules that do the work and boots the page.
import * as sel from './selection.js';
import { $, S } from './state.js';
import {
  arapGroup, BACKGROUND, softwareGL, hooks, resize, requestRender, renderIdle, frameCamera,
  updateLabels, project,
} from './scene.js';
import { status, plot } from './status.js';
import { loadFiles, openMesh } from './files.js';
import { openSpec, importSpecFile, exportSpec, updateWeightPlaceholders } from './specio.js';
import { updateHandleVisuals } from './handles.js';
import { undo, redo } from './history.js';
import { setOp } from './paint.js';
import { setTool, setPaintTarget, setErase, setBrush, toggleHelp, setShowRest, setShowArap } from './input.js';
import { run, stopJob, saveJob, runArap, targetsPending } from './jobs.js';

hooks.meshRefreshed = updateHandleVisuals;
hooks.rendered = () => { plot.draw(); updateLabels(); };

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
