// The undo history of the editable state (handles, region, mask, the selection). What a change
// of that state feeds (undo and redo included) is changes.js's.
import * as sel from './selection.js';
import { S } from './state.js';

export const history = new sel.History(
  () => ({
    handles: S.handles.map((h) => ({ face: h.face, bary: h.bary.slice(), target: h.target.slice() })),
    region: S.region.slice(),
    rigid: S.rigid.slice(),
    selected: S.selected,
    picked: [...S.picked],
  }),
  (st) => {
    S.handles = st.handles;
    S.region = st.region;
    S.rigid = st.rigid;
    S.selected = Math.min(st.selected, S.handles.length - 1);
    S.picked = new Set(st.picked.filter((i) => i < S.handles.length));
    if (S.selected >= 0) S.picked.add(S.selected);
  },
);
