// One mesh on screen: a non-indexed BufferGeometry (three corners per face, faces grouped by
// material), its live vertex positions, the region/mask tint, and a face-id pass for the brush.
import * as THREE from 'three';
import { wire } from './wire.js';
import { b64Float32, b64Uint32, b64Int32 } from './api.js';

const REGION_TINT = [0.16, 0.46, 1.0];
const RIGID_TINT = [1.0, 0.42, 0.08];
const TINT = 0.5;
// Flipped faces of a result (its metrics): painted over, not tinted, so they stand out anywhere.
export const FLIPPED_COLOR = [1.0, 0.0, 0.85];

const ID_VERTEX = `
attribute vec3 fid;
varying vec3 vFid;
void main() {
  vFid = fid;
  gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
}`;
const ID_FRAGMENT = `
varying vec3 vFid;
void main() { gl_FragColor = vec4(vFid, 1.0); }`;

/** Decodes GET /api/mesh's answer into typed arrays (shared by every view of the mesh). */
export function decodeMesh(payload) {
  return {
    path: payload.path,
    V: payload.vertex_count,
    F: payload.face_count,
    rest: b64Float32(payload.positions),
    faces: b64Uint32(payload.faces),
    uvs: b64Float32(payload.uvs),
    colors: b64Float32(payload.colors),
    faceMaterial: b64Int32(payload.face_material),
    materials: payload.materials || [],
    bboxMin: payload.bbox_min,
    bboxMax: payload.bbox_max,
    diagonal: payload.diagonal,
  };
}

/** The textures loaded so far, by URL (shared by every MeshView of the page). */
export const textures = new Map();

export class MeshView {
  /** `data` from decodeMesh; `textures` a cache url -> THREE.Texture shared between views. */
  constructor(data, textures) {
    this.data = data;
    const { F, faces, faceMaterial } = data;
    this.current = data.rest.slice();
    this.showRest = false;

    // Faces sorted by material so each material is one draw group.
    const nMat = Math.max(1, data.materials.length);
    const mat = (f) => {
      const m = faceMaterial ? faceMaterial[f] : 0;
      return m >= 0 && m < nMat ? m : 0;
    };
    const counts = new Uint32Array(nMat + 1);
    for (let f = 0; f < F; f++) counts[mat(f) + 1]++;
    for (let m = 0; m < nMat; m++) counts[m + 1] += counts[m];
    this.slotFace = new Uint32Array(F);
    this.faceSlot = new Uint32Array(F);
    const fill = counts.slice(0, nMat);
    for (let f = 0; f < F; f++) {
      const s = fill[mat(f)]++;
      this.slotFace[s] = f;
      this.faceSlot[f] = s;
    }

    const g = new THREE.BufferGeometry();
    this.posAttr = new THREE.BufferAttribute(new Float32Array(F * 9), 3);
    this.posAttr.setUsage(THREE.DynamicDrawUsage);
    this.nrmAttr = new THREE.BufferAttribute(new Float32Array(F * 9), 3);
    this.nrmAttr.setUsage(THREE.DynamicDrawUsage);
    this.colAttr = new THREE.BufferAttribute(new Float32Array(F * 9), 3);
    g.setAttribute('position', this.posAttr);
    g.setAttribute('normal', this.nrmAttr);
    g.setAttribute('color', this.colAttr);
    if (data.uvs) {
      const uv = new Float32Array(F * 6);
      for (let f = 0; f < F; f++) uv.set(data.uvs.subarray(6 * f, 6 * f + 6), 6 * this.faceSlot[f]);
      g.setAttribute('uv', new THREE.BufferAttribute(uv, 2));
    }
    const fid = new Uint8Array(F * 9);
    for (let s = 0; s < F; s++) {
      const id = this.slotFace[s] + 1;
      for (let k = 0; k < 3; k++) {
        fid[9 * s + 3 * k] = id & 255;
        fid[9 * s + 3 * k + 1] = (id >> 8) & 255;
        fid[9 * s + 3 * k + 2] = (id >> 16) & 255;
      }
    }
    g.setAttribute('fid', new THREE.BufferAttribute(fid, 3, true));
    for (let m = 0; m < nMat; m++) g.addGroup(3 * counts[m], 3 * (counts[m + 1] - counts[m]), m);
    this.geometry = g;

    // Base colour per vertex (vertex colours are sRGB in the file).
    this.baseColor = new Float32Array(data.V * 3).fill(1);
    if (data.colors) {
      const c = new THREE.Color();
      for (let v = 0; v < data.V; v++) {
        c.setRGB(data.colors[3 * v], data.colors[3 * v + 1], data.colors[3 * v + 2], THREE.SRGBColorSpace);
        this.baseColor[3 * v] = c.r; this.baseColor[3 * v + 1] = c.g; this.baseColor[3 * v + 2] = c.b;
      }
    }

    this.materials = [];
    for (let m = 0; m < nMat; m++) {
      const info = data.materials[m] || { color: [0.78, 0.78, 0.76], texture: null };
      const material = new THREE.MeshStandardMaterial({
        vertexColors: true, side: THREE.DoubleSide, roughness: 0.85, metalness: 0.0,
      });
      if (info.texture) {
        let tex = textures.get(info.texture);
        if (!tex) {
          // Drawn when it arrives, not at the next unrelated input event (issue 37, 7).
          tex = new THREE.TextureLoader().load(info.texture, () => wire.redraw());
          tex.colorSpace = THREE.SRGBColorSpace;
          tex.wrapS = tex.wrapT = THREE.RepeatWrapping;
          textures.set(info.texture, tex);
        }
        material.map = tex;
      } else if (info.color) {
        material.color.setRGB(info.color[0], info.color[1], info.color[2]);
      }
      this.materials.push(material);
    }
    this.mesh = new THREE.Mesh(g, this.materials);
    this.idMaterial = new THREE.ShaderMaterial({
      vertexShader: ID_VERTEX, fragmentShader: ID_FRAGMENT, side: THREE.DoubleSide,
    });
    this.idMesh = new THREE.Mesh(g, this.idMaterial);
    this.idMesh.matrixAutoUpdate = false;

    this.vertexNormals = new Float32Array(data.V * 3);
    this.refresh();
    this.setTint(null, null);
  }

  /** The positions on screen: the rest pose or the current result. */
  get shown() {
    return this.showRest ? this.data.rest : this.current;
  }

  setFlat(flat) {
    for (const m of this.materials) { m.flatShading = flat; m.needsUpdate = true; }
  }

  /** Writes the shown positions into the geometry (corners, smooth normals, bounds). */
  refresh() {
    const P = this.shown;
    const { F, V, faces } = this.data;
    const pos = this.posAttr.array;
    const vn = this.vertexNormals;
    vn.fill(0);
    for (let f = 0; f < F; f++) {
      const a = 3 * faces[3 * f], b = 3 * faces[3 * f + 1], c = 3 * faces[3 * f + 2];
      const e1x = P[b] - P[a], e1y = P[b + 1] - P[a + 1], e1z = P[b + 2] - P[a + 2];
      const e2x = P[c] - P[a], e2y = P[c + 1] - P[a + 1], e2z = P[c + 2] - P[a + 2];
      const nx = e1y * e2z - e1z * e2y, ny = e1z * e2x - e1x * e2z, nz = e1x * e2y - e1y * e2x;
      for (const i of [a, b, c]) { vn[i] += nx; vn[i + 1] += ny; vn[i + 2] += nz; }
      const o = 9 * this.faceSlot[f];
      pos[o] = P[a]; pos[o + 1] = P[a + 1]; pos[o + 2] = P[a + 2];
      pos[o + 3] = P[b]; pos[o + 4] = P[b + 1]; pos[o + 5] = P[b + 2];
      pos[o + 6] = P[c]; pos[o + 7] = P[c + 1]; pos[o + 8] = P[c + 2];
    }
    for (let v = 0; v < V; v++) {
      const l = Math.hypot(vn[3 * v], vn[3 * v + 1], vn[3 * v + 2]) || 1;
      vn[3 * v] /= l; vn[3 * v + 1] /= l; vn[3 * v + 2] /= l;
    }
    const nrm = this.nrmAttr.array;
    for (let f = 0; f < F; f++) {
      const o = 9 * this.faceSlot[f];
      for (let k = 0; k < 3; k++) {
        const i = 3 * faces[3 * f + k];
        nrm[o + 3 * k] = vn[i]; nrm[o + 3 * k + 1] = vn[i + 1]; nrm[o + 3 * k + 2] = vn[i + 2];
      }
    }
    this.posAttr.needsUpdate = true;
    this.nrmAttr.needsUpdate = true;
    this.geometry.computeBoundingSphere();
    this.geometry.computeBoundingBox();
  }

  /** Writes ROI positions (#ROI×3, ROI order) into the current pose. */
  setRoiPositions(roi, positions) {
    const cur = this.current;
    const n = Math.min(roi.length, positions.length / 3);
    for (let i = 0; i < n; i++) {
      const v = 3 * roi[i];
      cur[v] = positions[3 * i]; cur[v + 1] = positions[3 * i + 1]; cur[v + 2] = positions[3 * i + 2];
    }
  }

  /** Tints faces of the region (blue) and of the rigidity mask (orange), and paints the
   *  `flipped` ones magenta (FLIPPED_COLOR); each a per-face 0/1 array, or null = none. */
  setTint(region, rigid, flipped = null) {
    const { F, faces } = this.data;
    const col = this.colAttr.array;
    const base = this.baseColor;
    for (let f = 0; f < F; f++) {
      const r = region && region[f], m = rigid && rigid[f];
      const o = 9 * this.faceSlot[f];
      for (let k = 0; k < 3; k++) {
        const i = 3 * faces[3 * f + k];
        let cr = base[i], cg = base[i + 1], cb = base[i + 2];
        if (r) {
          cr += (REGION_TINT[0] - cr) * TINT; cg += (REGION_TINT[1] - cg) * TINT; cb += (REGION_TINT[2] - cb) * TINT;
        }
        if (m) {
          cr += (RIGID_TINT[0] - cr) * TINT; cg += (RIGID_TINT[1] - cg) * TINT; cb += (RIGID_TINT[2] - cb) * TINT;
        }
        if (flipped && flipped[f]) [cr, cg, cb] = FLIPPED_COLOR;
        col[o + 3 * k] = cr; col[o + 3 * k + 1] = cg; col[o + 3 * k + 2] = cb;
      }
    }
    this.colAttr.needsUpdate = true;
  }

  /** Face index (input order) of a raycast hit on this.mesh. */
  hitFace(hit) {
    return this.slotFace[hit.faceIndex];
  }

  /** Barycentric weights of point p on face f (its corner order) in positions P. */
  barycentric(f, p, P = this.shown) {
    const { faces } = this.data;
    const a = 3 * faces[3 * f], b = 3 * faces[3 * f + 1], c = 3 * faces[3 * f + 2];
    const v0 = [P[b] - P[a], P[b + 1] - P[a + 1], P[b + 2] - P[a + 2]];
    const v1 = [P[c] - P[a], P[c + 1] - P[a + 1], P[c + 2] - P[a + 2]];
    const v2 = [p[0] - P[a], p[1] - P[a + 1], p[2] - P[a + 2]];
    const dot = (x, y) => x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    const d00 = dot(v0, v0), d01 = dot(v0, v1), d11 = dot(v1, v1), d20 = dot(v2, v0), d21 = dot(v2, v1);
    const den = d00 * d11 - d01 * d01;
    let beta = den ? (d11 * d20 - d01 * d21) / den : 1 / 3;
    let gamma = den ? (d00 * d21 - d01 * d20) / den : 1 / 3;
    beta = Math.min(Math.max(beta, 0), 1);
    gamma = Math.min(Math.max(gamma, 0), 1 - beta);
    return [1 - beta - gamma, beta, gamma];
  }

  /** The surface point face f, barycentric w, in positions P (default: shown). */
  pointOn(f, w, P = this.shown) {
    const { faces } = this.data;
    const out = [0, 0, 0];
    for (let k = 0; k < 3; k++) {
      const v = 3 * faces[3 * f + k];
      out[0] += w[k] * P[v]; out[1] += w[k] * P[v + 1]; out[2] += w[k] * P[v + 2];
    }
    return out;
  }

  dispose() {
    this.geometry.dispose();
    for (const m of this.materials) m.dispose();
    this.idMaterial.dispose();
  }
}
