// The edit specification: built from the page's state, read back from a file.
import { basename, dirname } from './api.js';
import { sphereFaces, fromList, toList, count } from './selection.js';

/** The mode tables of docs/edit.md (a, b, c, d). */
export const MODE_WEIGHTS = {
  default: { a: 0.6, b: 0.12, c: 0, d: 0 },
  stretch: { a: 100, b: 1, c: 0, d: 100 },
  rotation: { a: 5, b: 100, c: 100, d: 0 },
};

/** Fields the page owns; the others of an opened spec are kept as they were ("extra"). */
const OWNED = new Set(['mesh', 'handles', 'region', 'rigid', 'mode', 'weights', 'prompt',
  'negative_prompt', 'prior', 'model', 'views', 'resolution', 'iterations', 'learning_rate', 'lr_decay', 'seed']);
/** Fields never carried over: the output folder, the record of a past run. */
const DROPPED = new Set(['output', 'target_schedule', 'description', '$schema']);

export function splitExtra(spec) {
  const extra = {};
  for (const [k, v] of Object.entries(spec || {})) {
    if (!OWNED.has(k) && !DROPPED.has(k)) extra[k] = v;
  }
  return extra;
}

function joinPath(a, b) {
  const parts = (a ? a.split('/') : []).concat(b.split('/'));
  const out = [];
  for (const p of parts) {
    if (p === '' || p === '.') continue;
    if (p === '..' && out.length && out[out.length - 1] !== '..') out.pop();
    else out.push(p);
  }
  return out.join('/');
}

function relativePath(from, to) {
  const f = from ? from.split('/') : [], t = to.split('/');
  let i = 0;
  while (i < f.length && i < t.length && f[i] === t[i]) i++;
  return [...Array(f.length - i).fill('..'), ...t.slice(i)].join('/') || '.';
}

/** A model given relative to `fromDir` (./ or ../), rewritten relative to `toDir`. */
export function rebaseModel(model, fromDir, toDir) {
  if (!model || !(model.startsWith('./') || model.startsWith('../'))) return model;
  return relativePath(toDir, joinPath(fromDir, model));
}

/**
 * The specification of the page's state. `form` = {mode, weights, prompt, negative_prompt,
 * prior, model, views, resolution, iterations} as read from the inputs; mesh is the mesh's
 * file name, so the spec belongs next to the mesh (and runs with base = the mesh's folder).
 */
export function buildSpec({ meshPath, handles, region, rigid, form, extra }) {
  const spec = { mesh: basename(meshPath) };
  if (form.prompt) spec.prompt = form.prompt;
  if (form.negative_prompt) spec.negative_prompt = form.negative_prompt;
  spec.handles = handles.map((h) => ({ face: h.face, barycentric: h.bary.slice(), target: h.target.slice() }));
  Object.assign(spec, extra || {});
  spec.region = count(region) ? { faces: toList(region) } : 'all';
  if (count(rigid)) spec.rigid = { faces: toList(rigid) };
  spec.mode = form.mode;
  const w = {};
  for (const [k, v] of Object.entries(form.weights)) if (v !== '' && v != null) w[k] = Number(v);
  if (extra && extra.weights_overrides) w.overrides = extra.weights_overrides;
  if (Object.keys(w).length) spec.weights = w;
  spec.prior = form.prior;
  if (form.model) spec.model = form.model;
  spec.views = form.views;
  spec.resolution = form.resolution;
  spec.iterations = form.iterations;
  for (const k of ['learning_rate', 'lr_decay', 'seed']) {
    if (form[k] !== '' && form[k] != null) spec[k] = Number(form[k]);
  }
  delete spec.weights_overrides;
  return spec;
}

/** The form fields of a specification (missing ones: the page's defaults). */
export function formFromSpec(spec) {
  const w = spec.weights || {};
  const weights = {};
  for (const k of ['user', 'boundary', 'a', 'b', 'c', 'd', 'rigid_b', 'rigid_c']) {
    weights[k] = w[k] ?? '';
  }
  return {
    mode: spec.mode || 'default',
    weights,
    prompt: spec.prompt || '',
    negative_prompt: spec.negative_prompt || '',
    prior: spec.prior || 'dds',
    // A geometry-only edit has no model: a saved spec names the default one anyway.
    model: spec.prior === 'none' ? '' : spec.model || '',
    views: spec.views ?? 4,
    resolution: spec.resolution ?? 512,
    iterations: spec.iterations ?? 2000,
    learning_rate: spec.learning_rate ?? '',
    lr_decay: spec.lr_decay ?? '',
    seed: spec.seed ?? '',
  };
}

/**
 * Resolves a selection of the specification ("all", faces, vertices, sphere) to a face set
 * on the page (the server does this for specs it opens; this is for files imported locally).
 */
export function resolveSelection(sel, data) {
  const { F, faces, rest } = data;
  if (sel == null || sel === 'all') return new Uint8Array(F);
  if (sel.faces) return fromList(sel.faces, F);
  if (sel.vertices) {
    const mark = new Uint8Array(data.V);
    for (const v of sel.vertices) if (v >= 0 && v < data.V) mark[v] = 1;
    const out = new Uint8Array(F);
    for (let f = 0; f < F; f++) {
      if (mark[faces[3 * f]] && mark[faces[3 * f + 1]] && mark[faces[3 * f + 2]]) out[f] = 1;
    }
    return out;
  }
  if (sel.sphere) return fromList(sphereFaces(rest, faces, sel.sphere.center, sel.sphere.radius), F);
  throw new Error(`unsupported selection ${JSON.stringify(sel).slice(0, 60)}`);
}

/**
 * Handles of a specification imported locally: face + barycentric or vertex; target or offset.
 * Screen handles need the server (open the spec from the list instead); they are reported.
 */
export function resolveHandles(spec, data, region, pointOn) {
  const out = [];
  const skipped = [];
  const hasRegion = count(region) > 0;
  (spec.handles || []).forEach((h, i) => {
    let face, bary;
    if (h.face != null && h.barycentric) {
      face = h.face; bary = h.barycentric.slice();
    } else if (h.vertex != null) {
      const { faces, F } = data;
      let any = -1;
      face = -1;
      for (let f = 0; f < F; f++) {
        if (faces[3 * f] !== h.vertex && faces[3 * f + 1] !== h.vertex && faces[3 * f + 2] !== h.vertex) continue;
        if (any < 0) any = f;
        if (!hasRegion || region[f]) { face = f; break; }
      }
      if (face < 0) face = any;
      if (face < 0) { skipped.push(i); return; }
      bary = [0, 0, 0];
      for (let k = 0; k < 3; k++) if (faces[3 * face + k] === h.vertex) { bary[k] = 1; break; }
    } else {
      skipped.push(i);
      return;
    }
    const p = pointOn(face, bary, data.rest);
    let target;
    if (h.target) target = h.target.slice();
    else if (h.offset) target = [p[0] + h.offset[0], p[1] + h.offset[1], p[2] + h.offset[2]];
    else { skipped.push(i); return; }
    out.push({ face, bary, target });
  });
  return { handles: out, skipped };
}

export function specStem(meshPath) {
  const b = basename(meshPath);
  const i = b.lastIndexOf('.');
  return i > 0 ? b.slice(0, i) : b;
}

export { dirname };
