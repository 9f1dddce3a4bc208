// The form that holds the spec's other fields (mode, weights, prompt, prior, schedule): filled
// from a spec, read back, and the spec the page would run now.
import { MODE_WEIGHTS, buildSpec, formFromSpec, splitExtra, rebaseModel } from './spec.js';
import { $, S } from './state.js';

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

export function updateWeightPlaceholders() {
  // The learning-rate decay the server fills in: 0.0001 for a geometry-only edit, else the
  // released code's 0.0002 (DESIGN §1.6, default_lr_decay).
  $('lr-decay').placeholder = $('prior').value === 'none' ? '0.0001' : '0.0002';
  const m = MODE_WEIGHTS[$('mode').value] || MODE_WEIGHTS.default;
  for (const input of document.querySelectorAll('#weights input')) {
    const k = input.dataset.w;
    if (k in m) input.placeholder = String(m[k]);
  }
}
