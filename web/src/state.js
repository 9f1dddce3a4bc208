// The page's state in one object (the history records its editable part), and small helpers
// every module shares.

export const $ = (id) => document.getElementById(id);

export const S = {
  files: null,
  data: null,            // the decoded mesh
  view: null,            // MeshView of the edit
  arapView: null,        // MeshView of the ARAP result
  vf: null,              // vertex -> faces
  handles: [],           // {face, bary: [3], target: [3]}
  selected: -1,          // the active handle (the gizmo's)
  picked: new Set(),     // the selected handles (the active one among them)
  region: new Uint8Array(0),
  rigid: new Uint8Array(0),
  tool: 'handle',
  paintTarget: 'region',
  erase: false,
  xray: false,           // the brush paints through the mesh
  brushPx: 40,
  extra: {},             // fields of an opened spec that the page does not edit
  specPath: null,        // the spec opened from the server, if any
  job: null,             // {id, method, status, iteration, roi, es, handles, done}
  arap: null,            // the ARAP job, same shape
  framesReceived: 0,
  lastFrameTime: 0,
  lastProgress: null,
  jobsStarted: 0,
  targetPosts: 0,
  lastSaved: null,
  lastError: null,
  ready: false,
  loading: false,
  selectionStale: false, // region or mask changed since the running job started
  frameLog: [],          // the last frames: {t, iteration} (performance.now() ms)
  targetLog: [],         // the last target posts: {t, answered, iteration applied before}
  runLog: [],            // {t, id}: when each Run was clicked and the job it started
  progressLog: [],       // {t, iteration, max_handle_error_pct} of the progress events
  renderLog: [],         // when each render was drawn (performance.now() ms)
  metrics: null,         // GET /api/jobs/ID/metrics of the edit's last job that ended
  arapMetrics: null,     // the same for the ARAP job
  offline: false,        // the server did not answer: retrying
  dirty: false,          // edited since the last Save / Export
  modal: null,           // G / R / S in progress (input.js)
  unheldAreas: 0,         // painted areas of the region with no handle (changes.js keeps it)
  runAnyway: false,      // Run asked about an edit nothing holds in place: the next Run runs it
  resumeWanted: false,   // a target moved after the job ended: resume once the move is over
};

export function logPush(list, item, max = 2000) {
  list.push(item);
  if (list.length > max) list.splice(0, list.length - max);
}

/** The face set the paint tools change: the region or the rigidity mask. */
export function activeSet() {
  return S.paintTarget === 'rigid' ? S.rigid : S.region;
}

export function isRunning(j) {
  return j && !j.done;
}
