// Feedback: the status line, the HUD over the view and the loss plot.
import { $, S, isRunning } from './state.js';
import { Plot } from './plot.js';

export const plot = new Plot($('plot'));

export function status(msg, isError = false) {
  const el = $('status');
  el.textContent = msg;
  el.classList.toggle('err', isError);
  if (isError) S.lastError = msg;
}

export function hud() {
  const lines = [];
  if (S.data) lines.push(`${S.data.path}  ${S.data.V} vertices, ${S.data.F} faces`);
  const j = S.job;
  if (j) {
    lines.push(`job ${j.id} ${j.method}: ${j.status}  iteration ${j.iteration}/${j.iterations ?? '?'}`);
    const p = S.lastProgress;
    if (p) {
      lines.push(`loss ${fmt(p.loss)}  handle error ${fmt(p.max_handle_error_pct)} % of diagonal`);
    }
  }
  if (S.arap) lines.push(`ARAP job ${S.arap.id}: ${S.arap.status}`);
  if (S.view && S.view.showRest) lines.push('showing the rest pose (V)');
  if (S.selectionStale && j && isRunning(j)) lines.push('region or mask changed: Run again to apply');
  $('hud').textContent = lines.join('\n');
}

export function fmt(x) {
  if (x == null || !Number.isFinite(x)) return '–';
  return Math.abs(x) >= 1e-3 && Math.abs(x) < 1e4 ? x.toPrecision(4) : x.toExponential(2);
}
