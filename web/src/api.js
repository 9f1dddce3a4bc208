// The server's JSON API (docs/serve.md) and the base64 arrays it sends.

/** An error whose message is the server's one-line `error`, with the HTTP status. */
export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

async function answer(res) {
  const text = await res.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = null; }
  if (!res.ok) {
    const msg = body && body.error ? body.error : `${res.status} ${res.statusText}`;
    throw new ApiError(res.status, msg);
  }
  return body;
}

/** The message of a request that never reached the server (its status is 0). */
export const UNREACHABLE = 'the server is unreachable (is dragd3d serve still running?)';

/** The message of a request the server took but did not answer in time (frozen, or stuck). */
export const NO_ANSWER = 'the server does not answer (is dragd3d serve stopped or stuck?)';

/** fetch, with a request that gets no answer (server gone, network down) as an ApiError of
 *  status 0 and one plain message instead of the browser's "Failed to fetch"; `timeoutMs` > 0:
 *  no answer within that long is such an error too (NO_ANSWER). */
export async function request(url, init = {}, timeoutMs = 0) {
  const ctl = timeoutMs > 0 ? new AbortController() : null;
  const timer = ctl ? setTimeout(() => ctl.abort(), timeoutMs) : null;
  try {
    return await fetch(url, ctl ? { ...init, signal: ctl.signal } : init);
  } catch (e) {
    if (ctl && ctl.signal.aborted) throw new ApiError(0, NO_ANSWER);
    if (e && e.name === 'AbortError') throw e;
    throw new ApiError(0, UNREACHABLE);
  } finally {
    clearTimeout(timer);
  }
}

export async function getJSON(url, { timeoutMs = 0 } = {}) {
  return answer(await request(url, { cache: 'no-store' }, timeoutMs));
}

/** The header the server requires on every state-changing request: a page of another origin
 *  cannot send it without a CORS preflight, which the server never grants. */
export const CLIENT_HEADERS = { 'Content-Type': 'application/json', 'X-DragD3D': '1' };

export async function postJSON(url, body) {
  return answer(await request(url, {
    method: 'POST',
    headers: CLIENT_HEADERS,
    body: JSON.stringify(body ?? {}),
  }));
}

export async function getBinary(url) {
  const res = await request(url, { cache: 'no-store' });
  if (!res.ok) await answer(res);
  return res.arrayBuffer();
}

export function q(path) {
  return encodeURIComponent(path);
}

/** base64 -> bytes, in a fresh (so 4-byte aligned) buffer. */
export function b64Bytes(s) {
  if (typeof Uint8Array.fromBase64 === 'function') return Uint8Array.fromBase64(s);
  const bin = atob(s);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out;
}

export function b64Float32(s) {
  if (s == null) return null;
  const b = b64Bytes(s);
  return new Float32Array(b.buffer, b.byteOffset, b.byteLength >> 2);
}

export function b64Uint32(s) {
  if (s == null) return null;
  const b = b64Bytes(s);
  return new Uint32Array(b.buffer, b.byteOffset, b.byteLength >> 2);
}

export function b64Int32(s) {
  if (s == null) return null;
  const b = b64Bytes(s);
  return new Int32Array(b.buffer, b.byteOffset, b.byteLength >> 2);
}

export function dirname(p) {
  const i = p.lastIndexOf('/');
  return i < 0 ? '' : p.slice(0, i);
}

export function basename(p) {
  return p.slice(p.lastIndexOf('/') + 1);
}
