// Specs: open one from the server, import a local file, export the page's; the form that holds
// the spec's other fields.
import { getJSON, q, dirname, basename } from './api.js';
import * as sel from './selection.js';
import {
  MODE_WEIGHTS, buildSpec, formFromSpec, splitExtra, resolveSelection, resolveHandles,
  rebaseModel, specStem,
} from './spec.js';
import { $, S, isRunning } from './state.js';
import { status } from './status.js';
import { openMesh } from './files.js';
import { history, afterStateChange } from './history.js';

export async function openSpec(path) {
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

export async function importSpecFile(file) {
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
export function applyForm(spec, specDir, meshDir) {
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

export function readForm() {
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

export function currentSpec() {
  return buildSpec({
    meshPath: S.data.path, handles: S.handles, region: S.region, rigid: S.rigid,
    form: readForm(), extra: S.extra,
  });
}

export function exportSpec() {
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

export function updateWeightPlaceholders() {
  const m = MODE_WEIGHTS[$('mode').value] || MODE_WEIGHTS.default;
  for (const input of document.querySelectorAll('#weights input')) {
    const k = input.dataset.w;
    if (k in m) input.placeholder = String(m[k]);
  }
}
