// The editor's pure logic under `node --test`: face-set runs (local storage), the G / R / S
// maths, the undo history.
import test from 'node:test';
import assert from 'node:assert/strict';
import { toRuns, fromRuns, History, grow, vertexFaces } from '../../src/selection.js';
import { grab, typedDelta, rotate, scale, centroid, parseTyped } from '../../src/xform.js';

const close = (a, b, tol = 1e-12) => a.every((x, i) => Math.abs(x - b[i]) <= tol);

test('runs round-trip a face set, and stay short for a painted blob', () => {
  const set = new Uint8Array(20);
  for (const f of [0, 1, 2, 7, 8, 19]) set[f] = 1;
  const runs = toRuns(set);
  assert.deepEqual(runs, [0, 3, 7, 2, 19, 1]);
  assert.deepEqual([...fromRuns(runs, 20)], [...set]);
  assert.deepEqual(toRuns(new Uint8Array(5)), []);
  const big = new Uint8Array(1_000_000).fill(1, 1000, 900000);
  assert.equal(toRuns(big).length, 2);
});

test('runs beyond the mesh are cut off', () => {
  assert.deepEqual([...fromRuns([3, 10], 5)], [0, 0, 0, 1, 1]);
  assert.deepEqual([...fromRuns([-2, 3], 4)], [1, 1, 1, 0]);
});

test('grab moves by the delta, or along one axis only', () => {
  const t = [[1, 2, 3], [0, 0, 0]];
  assert.deepEqual(grab(t, [0.5, -1, 2]), [[1.5, 1, 5], [0.5, -1, 2]]);
  assert.deepEqual(grab(t, [0.5, -1, 2], 1), [[1, 1, 3], [0, -1, 0]]);
  assert.deepEqual(typedDelta(0.25), [0.25, 0, 0]);
  assert.deepEqual(typedDelta(-2, 2), [0, 0, -2]);
});

test('rotate turns about the pivot: 90° about z takes x to y, lengths kept', () => {
  const [r] = rotate([[2, 0, 0]], [1, 0, 0], [0, 0, 1], 90);
  assert.ok(close(r, [1, 1, 0]), `${r}`);
  const [q] = rotate([[0.3, -0.7, 1.1]], [0, 0, 0], [1, 2, 3], 37);
  assert.ok(Math.abs(Math.hypot(...q) - Math.hypot(0.3, -0.7, 1.1)) < 1e-12);
  const [same] = rotate([[0.3, -0.7, 1.1]], [0, 0, 0], [0, 1, 0], 360);
  assert.ok(close(same, [0.3, -0.7, 1.1], 1e-12));
});

test('scale multiplies the offset from the pivot, or one axis of it', () => {
  assert.deepEqual(scale([[2, 3, 4]], [1, 1, 1], 2), [[3, 5, 7]]);
  assert.deepEqual(scale([[2, 3, 4]], [1, 1, 1], 2, 0), [[3, 3, 4]]);
  assert.deepEqual(centroid([[0, 0, 0], [2, 4, 6]]), [1, 2, 3]);
});

test('typed values: numbers only', () => {
  assert.equal(parseTyped('0.1'), 0.1);
  assert.equal(parseTyped('-2'), -2);
  assert.equal(parseTyped('.5'), 0.5);
  for (const s of ['', '-', '.', '1.2.3', 'x']) assert.equal(parseTyped(s), null, s);
});

test('history: undo and redo restore snapshots; cancelLast drops a no-op', () => {
  let state = { n: 0 };
  const h = new History(() => ({ ...state }), (s) => { state = s; });
  h.push(); state.n = 1;
  h.push(); state.n = 2;
  assert.ok(h.undo()); assert.equal(state.n, 1);
  assert.ok(h.redo()); assert.equal(state.n, 2);
  h.push(); h.cancelLast();
  assert.ok(h.undo()); assert.equal(state.n, 1);
  assert.ok(h.undo()); assert.equal(state.n, 0);
  assert.equal(h.undo(), false);
});

test('grow adds the faces sharing a vertex', () => {
  // Two triangles sharing an edge, and a third touching only vertex 3.
  const faces = new Uint32Array([0, 1, 2, 1, 3, 2, 3, 4, 5]);
  const vf = vertexFaces(faces, 6);
  assert.deepEqual([...grow(new Uint8Array([1, 0, 0]), faces, vf)], [1, 1, 0]);
  assert.deepEqual([...grow(new Uint8Array([0, 1, 0]), faces, vf)], [1, 1, 1]);
});

test('handles outside a painted region; none when nothing is painted', async () => {
  const { outsideRegion, sameSet, sameHandles } = await import('../../src/selection.js');
  const region = new Uint8Array(6);
  const hs = [{ face: 1, bary: [1, 0, 0] }, { face: 4, bary: [0, 1, 0] }, { face: 2, bary: [0, 0, 1] }];
  assert.deepEqual(outsideRegion(hs, region), []);
  region[1] = region[2] = 1;
  assert.deepEqual(outsideRegion(hs, region), [1]);
  assert.ok(sameSet(region, region.slice()) && !sameSet(region, new Uint8Array(6)));
  assert.ok(sameHandles(hs, hs.map((h) => ({ ...h, target: [9, 9, 9] }))));
  assert.ok(!sameHandles(hs, hs.slice(1)));
});

test('a geometry-only spec fills in no model; a prior keeps it', async () => {
  const { formFromSpec } = await import('../../src/spec.js');
  assert.equal(formFromSpec({ prior: 'none', model: 'stabilityai/stable-diffusion-2-1-base' }).model, '');
  assert.equal(formFromSpec({ prior: 'dds', model: './sd' }).model, './sd');
});
