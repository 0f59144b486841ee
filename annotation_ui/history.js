// Undo and redo of annotation edits: snapshots of the working annotation.

export class History {
  constructor(limit = 200) {
    this.limit = limit;
    this.clear();
  }

  clear() {
    this.past = [];
    this.future = [];
  }

  // Remember `state` (the annotation before an edit).
  push(state) {
    this.past.push(structuredClone(state));
    if (this.past.length > this.limit) this.past.shift();
    this.future = [];
  }

  undo(current) {
    if (!this.past.length) return null;
    this.future.push(structuredClone(current));
    return this.past.pop();
  }

  redo(current) {
    if (!this.future.length) return null;
    this.past.push(structuredClone(current));
    return this.future.pop();
  }
}
