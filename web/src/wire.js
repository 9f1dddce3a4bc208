// Calls from a lower layer of the page to what a higher one does, filled in by main.js, so the
// modules import one way only (web/test/unit/layers_test.mjs has the layers): a tool that changed
// the state asks for what the change feeds (changes.js) without importing the jobs.
export const wire = {
  /** The editable state changed (changes.js afterStateChange). */
  stateChanged: (opts) => {},
  /** The root's files may have changed: refresh the menus (files.js loadFiles). */
  filesChanged: () => {},
  /** Something drawn changed outside any input event (a texture arrived): render (scene.js). */
  redraw: () => {},
};
