// The maths of G / R / S on handle targets (Blender's grab, rotate, scale), on plain arrays so
// `node --test` checks it: each takes the targets as they were when the operation began and
// returns the new ones.

const AXES = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];

/** Moves every target by `delta` ([x, y, z]); with `axis` (0, 1, 2) only along that axis. */
export function grab(start, delta, axis = null) {
  const d = axis == null ? delta : AXES[axis].map((e) => e * delta[axis]);
  return start.map((t) => [t[0] + d[0], t[1] + d[1], t[2] + d[2]]);
}

/** The move of a typed grab: `value` along `axis` (X when none is given, as Blender's). */
export function typedDelta(value, axis = null) {
  return AXES[axis ?? 0].map((e) => (e ? value : 0));
}

/** Rotates every target by `degrees` about the line through `pivot` along `dir` (unit). */
export function rotate(start, pivot, dir, degrees) {
  const n = Math.hypot(dir[0], dir[1], dir[2]) || 1;
  const [ux, uy, uz] = dir.map((x) => x / n);
  const a = degrees * Math.PI / 180, c = Math.cos(a), s = Math.sin(a), k = 1 - c;
  // Rodrigues' rotation matrix.
  const R = [
    [c + ux * ux * k, ux * uy * k - uz * s, ux * uz * k + uy * s],
    [uy * ux * k + uz * s, c + uy * uy * k, uy * uz * k - ux * s],
    [uz * ux * k - uy * s, uz * uy * k + ux * s, c + uz * uz * k],
  ];
  return start.map((t) => {
    const v = [t[0] - pivot[0], t[1] - pivot[1], t[2] - pivot[2]];
    return [0, 1, 2].map((i) => pivot[i] + R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2]);
  });
}

/** The rotation axis of R: the constraint axis, else the view direction. */
export function rotationAxis(axis, viewDir) {
  return axis == null ? viewDir : AXES[axis];
}

/** Scales every target's offset from `pivot` by `factor`; with `axis`, only along that axis. */
export function scale(start, pivot, factor, axis = null) {
  return start.map((t) => [0, 1, 2].map((i) => {
    const f = axis == null || axis === i ? factor : 1;
    return pivot[i] + (t[i] - pivot[i]) * f;
  }));
}

/** The centroid of points ([x, y, z] each). */
export function centroid(points) {
  const c = [0, 0, 0];
  for (const p of points) for (let i = 0; i < 3; i++) c[i] += p[i] / points.length;
  return c;
}

/** The number a user typed during G / R / S ("", "-", "." give null). */
export function parseTyped(text) {
  if (!/^-?(\d+\.?\d*|\.\d+)$/.test(text)) return null;
  return Number(text);
}
