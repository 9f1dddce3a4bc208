// Face sets (the region of influence and the rigidity mask) and the undo history of the
// editable state (handles, region, mask).

/** Vertex -> incident faces, CSR. */
export function vertexFaces(faces, vertexCount) {
  const F = faces.length / 3;
  const start = new Uint32Array(vertexCount + 1);
  for (let i = 0; i < faces.length; i++) start[faces[i] + 1]++;
  for (let v = 0; v < vertexCount; v++) start[v + 1] += start[v];
  const fill = start.slice(0, vertexCount);
  const list = new Uint32Array(faces.length);
  for (let f = 0; f < F; f++) {
    for (let k = 0; k < 3; k++) list[fill[faces[3 * f + k]]++] = f;
  }
  return { start, list };
}

/** Faces that share a vertex with a face of `set` (the one-ring dilation), as a new set. */
export function grow(set, faces, vf) {
  const out = set.slice();
  for (let f = 0; f < set.length; f++) {
    if (!set[f]) continue;
    for (let k = 0; k < 3; k++) {
      const v = faces[3 * f + k];
      for (let j = vf.start[v]; j < vf.start[v + 1]; j++) out[vf.list[j]] = 1;
    }
  }
  return out;
}

/** The one-ring erosion: drops every face that shares a vertex with a face outside `set`. */
export function shrink(set, faces, vf) {
  const inv = invert(set);
  return invert(grow(inv, faces, vf));
}

export function invert(set) {
  const out = new Uint8Array(set.length);
  for (let f = 0; f < set.length; f++) out[f] = set[f] ? 0 : 1;
  return out;
}

/** Faces with a corner within `radius` of `center` (the specification's sphere rule). */
export function sphereFaces(positions, faces, center, radius) {
  const F = faces.length / 3;
  const r2 = radius * radius;
  const out = [];
  for (let f = 0; f < F; f++) {
    for (let k = 0; k < 3; k++) {
      const v = faces[3 * f + k];
      const dx = positions[3 * v] - center[0];
      const dy = positions[3 * v + 1] - center[1];
      const dz = positions[3 * v + 2] - center[2];
      if (dx * dx + dy * dy + dz * dz <= r2) { out.push(f); break; }
    }
  }
  return out;
}

export function count(set) {
  let n = 0;
  for (let f = 0; f < set.length; f++) n += set[f] ? 1 : 0;
  return n;
}

export function toList(set) {
  const out = [];
  for (let f = 0; f < set.length; f++) if (set[f]) out.push(f);
  return out;
}

export function fromList(list, faceCount) {
  const out = new Uint8Array(faceCount);
  for (const f of list) if (f >= 0 && f < faceCount) out[f] = 1;
  return out;
}

/**
 * Snapshot undo/redo. `take()` returns the current state (deep-copied); `put(state)` restores
 * one. `push()` is called before each edit; a gizmo drag or a brush stroke is one edit.
 */
export class History {
  constructor(take, put, limit = 200) {
    this.take = take;
    this.put = put;
    this.limit = limit;
    this.undoStack = [];
    this.redoStack = [];
  }

  push() {
    this.undoStack.push(this.take());
    if (this.undoStack.length > this.limit) this.undoStack.shift();
    this.redoStack.length = 0;
  }

  /** Drops the last push when the edit turned out to change nothing. */
  cancelLast() {
    this.undoStack.pop();
  }

  undo() {
    if (!this.undoStack.length) return false;
    this.redoStack.push(this.take());
    this.put(this.undoStack.pop());
    return true;
  }

  redo() {
    if (!this.redoStack.length) return false;
    this.undoStack.push(this.take());
    this.put(this.redoStack.pop());
    return true;
  }

  clear() {
    this.undoStack.length = 0;
    this.redoStack.length = 0;
  }
}

/** A face set as runs [start, length, start, length, …] (what local storage keeps: a painted
 *  region of a million faces is a few runs, not a million indices). */
export function toRuns(set) {
  const out = [];
  for (let f = 0; f < set.length;) {
    if (!set[f]) { f++; continue; }
    const s = f;
    while (f < set.length && set[f]) f++;
    out.push(s, f - s);
  }
  return out;
}

/** The set of `faceCount` faces that runs (toRuns) describe; runs beyond it are cut off. */
export function fromRuns(runs, faceCount) {
  const out = new Uint8Array(faceCount);
  for (let i = 0; i + 1 < runs.length; i += 2) {
    const s = Math.max(0, runs[i] | 0), e = Math.min(faceCount, s + (runs[i + 1] | 0));
    for (let f = s; f < e; f++) out[f] = 1;
  }
  return out;
}

/** Same handles (faces and barycentric weights; the targets may differ). */
export function sameHandles(a, b) {
  if (!a || a.length !== b.length) return false;
  return a.every((h, i) => h.face === b[i].face && h.bary.every((w, k) => w === b[i].bary[k]));
}

/** Same face set. */
export function sameSet(a, b) {
  if (!a || a.length !== b.length) return false;
  for (let i = 0; i < a.length; i++) if (a[i] !== b[i]) return false;
  return true;
}

/** The handles (by index) whose face is outside `region`, a painted face set; none when nothing
 *  is painted (the region is then the whole mesh). The server refuses such handles. */
export function outsideRegion(handles, region) {
  if (!count(region)) return [];
  return handles.map((h, i) => (region[h.face] ? -1 : i)).filter((i) => i >= 0);
}

/** The painted areas of `set` (faces joined through a shared vertex) that hold none of the
 *  faces `handleFaces`: how many. Nothing painted: 0 (the region is then the whole mesh). */
export function areasWithoutHandle(set, faces, vf, handleFaces) {
  const label = new Int32Array(set.length).fill(-1);
  const held = [];
  const stack = [];
  for (let s = 0; s < set.length; s++) {
    if (!set[s] || label[s] >= 0) continue;
    const id = held.length;
    held.push(false);
    label[s] = id;
    stack.push(s);
    while (stack.length) {
      const f = stack.pop();
      for (let k = 0; k < 3; k++) {
        const v = faces[3 * f + k];
        for (let j = vf.start[v]; j < vf.start[v + 1]; j++) {
          const g = vf.list[j];
          if (set[g] && label[g] < 0) { label[g] = id; stack.push(g); }
        }
      }
    }
  }
  for (const f of handleFaces) if (label[f] >= 0) held[label[f]] = true;
  return held.filter((h) => !h).length;
}
