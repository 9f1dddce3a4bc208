// The page's modules form layers with one-way imports (issue 37): a module imports only from its
// own layer or lower ones, and nothing imports in a cycle. The graph is read from the sources'
// `import … from './x.js'` lines, so a new module must be given a layer here.
import test from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const SRC = path.join(path.dirname(fileURLToPath(import.meta.url)), '..', '..', 'src');

// 0 the state and the spec model, 1 the scene, the picking and the feedback, 2 the tools,
// 3 the jobs and the files, 4 the keys and main.js wiring them.
export const LAYERS = {
  'api.js': 0, 'selection.js': 0, 'xform.js': 0, 'spec.js': 0, 'state.js': 0, 'plot.js': 0, 'wire.js': 0,
  'meshview.js': 1, 'scene.js': 1, 'picking.js': 1, 'status.js': 1, 'session.js': 1, 'form.js': 1,
  'history.js': 2, 'paint.js': 2, 'handles.js': 2, 'tools.js': 2,
  'jobs.js': 3, 'changes.js': 3, 'files.js': 3, 'specio.js': 3,
  'input.js': 4, 'main.js': 4,
};

function graph() {
  const g = new Map();
  for (const f of fs.readdirSync(SRC).filter((n) => n.endsWith('.js'))) {
    const text = fs.readFileSync(path.join(SRC, f), 'utf8');
    g.set(f, [...text.matchAll(/^\s*import\s(?:[^'"]*?from\s+)?['"]\.\/([\w.-]+)['"]/gms)].map((m) => m[1]));
  }
  return g;
}

/** The first cycle of `g` as a list of modules (first = last), or null. */
export function findCycle(g) {
  const state = new Map();  // 1 on the stack, 2 done
  const stack = [];
  const visit = (n) => {
    state.set(n, 1);
    stack.push(n);
    for (const m of g.get(n) || []) {
      if (state.get(m) === 1) return [...stack.slice(stack.indexOf(m)), m];
      if (!state.get(m)) { const c = visit(m); if (c) return c; }
    }
    stack.pop();
    state.set(n, 2);
    return null;
  };
  for (const n of g.keys()) if (!state.get(n)) { const c = visit(n); if (c) return c; }
  return null;
}

test('the cycle finder finds a cycle and passes a DAG', () => {
  assert.deepEqual(findCycle(new Map([['a', ['b']], ['b', ['c']], ['c', ['a']]])), ['a', 'b', 'c', 'a']);
  assert.equal(findCycle(new Map([['a', ['b', 'c']], ['b', ['c']], ['c', []]])), null);
});

test('no import cycle among the page modules', () => {
  const c = findCycle(graph());
  assert.equal(c, null, `import cycle: ${c && c.join(' → ')}`);
});

test('every module has a layer and imports only from its layer or lower ones', () => {
  const bad = [];
  for (const [f, deps] of graph()) {
    if (!(f in LAYERS)) { bad.push(`${f} has no layer (web/test/unit/layers_test.mjs)`); continue; }
    for (const d of deps) if (!(LAYERS[d] <= LAYERS[f])) bad.push(`${f} (layer ${LAYERS[f]}) imports ${d} (layer ${LAYERS[d]})`);
  }
  assert.deepEqual(bad, []);
});
