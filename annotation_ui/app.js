// The annotation UI (docs/architecture.md §4): queue, canvas, tools, saves with conflicts.
// Names and comments are only ever set as text (textContent / value), never as HTML.

import { api, ApiError } from "./api.js";
import { History } from "./history.js";
import { View } from "./view.js";

const $ = (id) => document.getElementById(id);
const canvas = $("canvas");
const ctx = canvas.getContext("2d");
const AUTOSAVE_MS = 1500;
const HIT_PX = 9; // how close (screen px) a pointer must be to grab a vertex

const state = {
  library: null,
  queue: [],
  position: -1,
  exemplar: null, // {id, library, size_px}
  annotation: null, // the working copy (annotation schema)
  base: 0, // the revision the working copy is based on
  geometry: null, // spine / vertices / ribs / outline from the server
  proposal: false, // geometry is the automatic proposal, not yet the annotator's
  dirty: false,
  tool: "endpoints",
  overlays: { mask: true, outline: true, ribs: false, uv: false },
  selected: -1, // selected vertex
  pending: 0, // requests in flight (tests wait for 0)
  saving: null,
  conflict: null,
};
const view = new View();
const history = new History();
const images = { colour: null, mask: null, uv: null };
const maskCanvas = document.createElement("canvas");
let autosaveTimer = null;
let spineRequest = 0;
let drag = null;
let spaceHeld = false;
let hover = null; // image px under the pointer

// ---------------------------------------------------------------- helpers

function message(text, isError = false) {
  $("message").textContent = text;
  $("message").classList.toggle("error", isError);
}

// The server runs two solves per client at once and answers 429 beyond: ask again shortly.
async function whenFree(request) {
  for (;;) {
    try {
      return await request();
    } catch (error) {
      if (!(error instanceof ApiError) || error.status !== 429) throw error;
      await new Promise((resolve) => setTimeout(resolve, 150));
    }
  }
}

async function tracked(promise) {
  state.pending += 1;
  try {
    return await promise;
  } finally {
    state.pending -= 1;
  }
}

function annotationBody() {
  const a = structuredClone(state.annotation);
  a.revision = state.base;
  a.annotator = $("annotator").value.trim();
  a.comment = $("comment").value;
  return a;
}

function blobImage(blob) {
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = reject;
    img.src = URL.createObjectURL(blob);
  });
}

function distance(a, b) {
  return Math.hypot(a[0] - b[0], a[1] - b[1]);
}

function segmentDistance(p, a, b) {
  const dx = b[0] - a[0];
  const dy = b[1] - a[1];
  const t = Math.max(0, Math.min(1, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy || 1)));
  return distance(p, [a[0] + t * dx, a[1] + t * dy]);
}

// ---------------------------------------------------------------- queue

async function loadLibraries() {
  const libraries = await tracked(api.libraries());
  const select = $("library");
  select.replaceChildren(
    ...libraries.map((lib) => {
      const option = document.createElement("option");
      option.value = lib.name;
      option.textContent = `${lib.name} (${lib.total})`;
      return option;
    }),
  );
  const wanted = new URLSearchParams(location.search).get("library");
  if (wanted && libraries.some((l) => l.name === wanted)) select.value = wanted;
  if (select.value) await openLibrary(select.value);
}

async function openLibrary(name) {
  state.library = name;
  state.queue = await tracked(api.queue(name));
  renderQueue();
  const wanted = new URLSearchParams(location.search).get("exemplar");
  const at = state.queue.findIndex((e) => e.id === wanted);
  await openPosition(at >= 0 ? at : 0);
}

// The ids of a library share a long prefix; the queue shows what tells them apart.
function commonPrefix(ids) {
  if (ids.length < 2) return "";
  let prefix = ids[0];
  for (const id of ids) while (!id.startsWith(prefix)) prefix = prefix.slice(0, -1);
  return prefix.slice(0, prefix.lastIndexOf("-") + 1);
}

function renderQueue() {
  const list = $("queue");
  const cut = commonPrefix(state.queue.map((e) => e.id)).length;
  list.replaceChildren(
    ...state.queue.map((entry, k) => {
      const li = document.createElement("li");
      const button = document.createElement("button");
      const badge = document.createElement("span");
      badge.className = `badge ${entry.state}`;
      button.append(badge, document.createTextNode(cut ? `…${entry.id.slice(cut)}` : entry.id));
      button.title = `${entry.id}: ${entry.state}`;
      button.dataset.id = entry.id;
      button.dataset.state = entry.state;
      if (k === state.position) button.setAttribute("aria-current", "true");
      button.addEventListener("click", () => openPosition(k));
      li.append(button);
      return li;
    }),
  );
  const done = state.queue.filter((e) => e.state === "done" || e.state === "rejected").length;
  const flagged = state.queue.filter((e) => e.state === "flagged").length;
  $("progress").textContent =
    `${done} of ${state.queue.length} done` + (flagged ? ` · ${flagged} flagged` : "");
}

async function openPosition(k) {
  if (k < 0 || k >= state.queue.length) return;
  if (state.dirty) await save();
  if (state.conflict) return; // resolve the conflict first
  state.position = k;
  const entry = state.queue[k];
  const [exemplar, colour, mask] = await tracked(
    Promise.all([
      api.exemplar(state.library, entry.id),
      api.image(state.library, entry.id, "colour").then(blobImage),
      api.image(state.library, entry.id, "mask").then(blobImage),
    ]),
  );
  images.colour = colour;
  images.mask = mask;
  images.uv = null;
  state.exemplar = exemplar;
  adopt(exemplar.annotation);
  history.clear();
  const [w, h] = exemplar.size_px;
  resize();
  view.fit(w, h, canvas.clientWidth, canvas.clientHeight);
  renderQueue();
  $("exemplar-name").textContent = `${exemplar.library} / ${exemplar.id} (${w}×${h})`;
  const url = new URL(location.href);
  url.searchParams.set("library", state.library);
  url.searchParams.set("exemplar", entry.id);
  window.history.replaceState(null, "", url);
  if (exemplar.problem) message(`broken annotation file, not saved over: ${exemplar.problem}`, true);
  await refreshSpine();
}

// Take a server annotation as the working copy.
function adopt(annotation) {
  state.annotation = structuredClone(annotation);
  state.base = annotation.revision;
  state.dirty = false;
  state.selected = -1;
  $("comment").value = annotation.comment || "";
  if (annotation.annotator && !$("annotator").value) $("annotator").value = annotation.annotator;
  $("last-by").textContent = annotation.revision
    ? `last saved by ${annotation.annotator || "someone"}`
    : "not saved yet";
  renderPanel();
  rebuildMask();
}

function renderPanel() {
  const a = state.annotation;
  $("state").textContent = a.status === "accepted" ? "done" : a.status;
  $("revision").textContent = String(state.base);
  for (const radio of document.querySelectorAll('input[name="foreground"]')) {
    radio.checked = radio.value === (a.foreground || "");
  }
  const saveState = $("save-state");
  saveState.className = state.conflict ? "conflict" : state.dirty ? "dirty" : "";
  saveState.textContent = state.conflict
    ? "conflict: choose reload or keep"
    : state.dirty
      ? "unsaved changes"
      : state.base
        ? `saved (revision ${state.base})`
        : "";
  for (const button of document.querySelectorAll("[data-tool]")) {
    button.setAttribute("aria-pressed", String(button.dataset.tool === state.tool));
  }
}

// ---------------------------------------------------------------- edits

// Apply `change` to the working annotation, remembering the previous one for undo.
function edit(change, { respine = true } = {}) {
  history.push(state.annotation);
  change(state.annotation);
  touched(respine);
}

function touched(respine) {
  state.dirty = true;
  renderPanel();
  scheduleAutosave();
  if (respine) refreshSpine();
  draw();
}

function undo() {
  const previous = history.undo(state.annotation);
  if (previous) restore(previous);
}

function redo() {
  const next = history.redo(state.annotation);
  if (next) restore(next);
}

function restore(annotation) {
  state.annotation = annotation;
  state.selected = -1;
  rebuildMask();
  touched(true);
}

function vertices() {
  const a = state.annotation;
  if (a.mode === "spine" && a.spine) return a.spine;
  return state.geometry && !state.proposal ? state.geometry.vertices : [];
}

async function refreshSpine() {
  const a = state.annotation;
  const ready = a.mode === "spine" ? a.spine && a.spine.length >= 2 : a.start && a.end;
  const ticket = ++spineRequest;
  const { library, id } = state.exemplar;
  try {
    const geometry = await tracked(
      whenFree(() => (ready ? api.spine(library, id, annotationBody()) : api.proposal(library, id))),
    );
    if (ticket !== spineRequest) return; // a newer edit has asked again
    state.geometry = geometry;
    state.proposal = !ready;
    showSpineError("");
    message(ready ? `spine: ${geometry.solver.method}, ${geometry.seconds} s` : "automatic proposal: accept (a) or click the ends");
    if (state.overlays.uv) await refreshUv();
  } catch (error) {
    if (ticket !== spineRequest) return;
    state.geometry = null;
    showSpineError(error.message);
  }
  draw();
}

// A problem with the spine (points off the stroke, a mask in pieces) stays on screen.
function showSpineError(text) {
  state.spineError = text;
  $("spine-error").textContent = text;
  $("spine-error").hidden = !text;
}

async function refreshUv() {
  const a = state.annotation;
  const ready = a.mode === "spine" ? a.spine && a.spine.length >= 2 : a.start && a.end;
  const body = ready ? annotationBody() : { ...annotationBody(), start: state.geometry?.start, end: state.geometry?.end };
  try {
    images.uv = await tracked(
      whenFree(() => api.uv(state.exemplar.library, state.exemplar.id, body)).then(blobImage),
    );
  } catch (error) {
    images.uv = null;
    message(error.message, true);
  }
  draw();
}

function setStatus(status) {
  const a = state.annotation;
  if (status === "accepted" && state.proposal && state.geometry && !(a.start && a.end) && a.mode !== "spine") {
    // Accepting the automatic proposal takes its end points.
    edit((x) => {
      x.start = state.geometry.start;
      x.end = state.geometry.end;
      x.status = status;
    });
  } else {
    edit((x) => {
      x.status = status;
    }, { respine: false });
  }
}

function cycleForeground() {
  const order = [null, "a", "b"];
  edit((a) => {
    a.foreground = order[(order.indexOf(a.foreground ?? null) + 1) % order.length];
  }, { respine: false });
}

// ---------------------------------------------------------------- saving

function scheduleAutosave() {
  clearTimeout(autosaveTimer);
  autosaveTimer = setTimeout(() => {
    if (state.dirty && !state.conflict) save();
  }, AUTOSAVE_MS);
}

async function save() {
  clearTimeout(autosaveTimer);
  if (state.saving) await state.saving;
  if (!state.dirty || state.conflict) return;
  const { library, id } = state.exemplar;
  const body = annotationBody();
  state.saving = tracked(api.save(library, id, body))
    .then((result) => {
      const changedSince = JSON.stringify(stripVolatile(annotationBody())) !== JSON.stringify(stripVolatile(body));
      state.base = result.annotation.revision;
      state.annotation.revision = state.base;
      state.dirty = changedSince;
      const entry = state.queue.find((e) => e.id === id);
      if (entry) {
        entry.state = result.state;
        entry.revision = state.base;
      }
      $("last-by").textContent = `last saved by ${result.annotation.annotator || "someone"}`;
      message(`saved revision ${state.base}`);
      renderQueue();
      if (changedSince) scheduleAutosave();
    })
    .catch((error) => {
      if (error instanceof ApiError && error.status === 409) {
        state.conflict = error.body.current;
        const theirs = state.conflict;
        $("conflict-text").textContent = theirs
          ? `Revision ${theirs.revision} by ${theirs.annotator || "someone"} (state ${theirs.status}) was saved after the revision ${body.revision} you started from.`
          : `The saved annotation was removed after revision ${body.revision}.`;
        $("conflict").hidden = false;
        $("conflict-reload").focus();
        message("conflict: someone else saved this exemplar", true);
      } else {
        message(`not saved: ${error.message}`, true);
      }
    })
    .finally(() => {
      state.saving = null;
      renderPanel();
    });
  await state.saving;
}

function stripVolatile(a) {
  const { revision, ...rest } = a;
  return rest;
}

function resolveConflict(keepMine) {
  const theirs = state.conflict;
  state.conflict = null;
  $("conflict").hidden = true;
  if (keepMine) {
    state.base = theirs ? theirs.revision : 0;
    state.dirty = true;
    save();
  } else {
    history.push(state.annotation); // their version can still be undone back to mine
    adopt(theirs);
    refreshSpine();
  }
  canvas.focus();
}

// ---------------------------------------------------------------- drawing

function resize() {
  const ratio = window.devicePixelRatio || 1;
  canvas.width = Math.round(canvas.clientWidth * ratio);
  canvas.height = Math.round(canvas.clientHeight * ratio);
}

function rebuildMask() {
  if (!images.mask) return;
  const [w, h] = [images.mask.naturalWidth, images.mask.naturalHeight];
  maskCanvas.width = w;
  maskCanvas.height = h;
  const m = maskCanvas.getContext("2d");
  m.drawImage(images.mask, 0, 0);
  const data = m.getImageData(0, 0, w, h);
  for (let k = 0; k < data.data.length; k += 4) {
    data.data[k + 3] = data.data[k];
    data.data[k] = 20;
    data.data[k + 1] = 120;
    data.data[k + 2] = 255;
  }
  m.putImageData(data, 0, 0);
  for (const e of state.annotation?.mask_edits || []) {
    m.globalCompositeOperation = e.op === "add" ? "source-over" : "destination-out";
    m.strokeStyle = m.fillStyle = "rgb(20,120,255)";
    m.lineWidth = 2 * e.radius_px;
    m.lineCap = m.lineJoin = "round";
    m.beginPath();
    e.points.forEach(([x, y], k) => (k ? m.lineTo(x, y) : m.moveTo(x, y)));
    if (e.points.length === 1) m.arc(e.points[0][0], e.points[0][1], e.radius_px, 0, 2 * Math.PI);
    e.points.length === 1 ? m.fill() : m.stroke();
  }
  m.globalCompositeOperation = "source-over";
}

function polyline(points, colour, width, closed = false, dash = []) {
  if (!points || points.length < 2) return;
  ctx.beginPath();
  points.forEach((p, k) => {
    const [x, y] = view.toCanvas(p);
    k ? ctx.lineTo(x, y) : ctx.moveTo(x, y);
  });
  if (closed) ctx.closePath();
  ctx.setLineDash(dash);
  ctx.strokeStyle = colour;
  ctx.lineWidth = width;
  ctx.stroke();
  ctx.setLineDash([]);
}

function dot(p, colour, radius) {
  const [x, y] = view.toCanvas(p);
  ctx.beginPath();
  ctx.arc(x, y, radius, 0, 2 * Math.PI);
  ctx.fillStyle = colour;
  ctx.fill();
  ctx.strokeStyle = "#000";
  ctx.lineWidth = 1;
  ctx.stroke();
}

function draw() {
  const ratio = window.devicePixelRatio || 1;
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  if (!images.colour) return;
  const [w, h] = state.exemplar.size_px;
  const [x0, y0] = view.toCanvas([0, 0]);
  ctx.imageSmoothingEnabled = view.scale < 2;
  ctx.drawImage(images.colour, x0, y0, w * view.scale, h * view.scale);
  if (state.overlays.mask) {
    ctx.globalAlpha = 0.35;
    ctx.drawImage(maskCanvas, x0, y0, w * view.scale, h * view.scale);
    ctx.globalAlpha = 1;
  }
  if (state.overlays.uv && images.uv) {
    ctx.globalAlpha = 0.7;
    ctx.drawImage(images.uv, x0, y0, w * view.scale, h * view.scale);
    ctx.globalAlpha = 1;
  }
  const g = state.geometry;
  if (g) {
    if (state.overlays.outline) polyline(g.outline, "#1faa3a", 1.5, true);
    if (state.overlays.ribs) {
      g.spine.forEach((p, k) => {
        polyline([p, g.ribs.left[k]], "#e6c800", 1);
        polyline([p, g.ribs.right[k]], "#d000d0", 1);
      });
    }
    polyline(g.spine, "#e01010", 2.5, false, state.proposal ? [6, 4] : []);
  }
  const a = state.annotation;
  const handles = vertices();
  if (a.mode === "spine") polyline(handles, "#ffffffaa", 1, false, [3, 3]);
  handles.forEach((p, k) => dot(p, k === state.selected ? "#ff8c00" : "#fff", 5));
  const start = a.mode === "spine" ? handles[0] : a.start || (state.proposal && g?.start);
  const end = a.mode === "spine" ? handles.at(-1) : a.end || (state.proposal && g?.end);
  if (start) dot(start, "#14b814", 6);
  if (end) dot(end, "#1450e0", 6);
  if (state.tool.startsWith("mask") && hover) {
    const [cx, cy] = view.toCanvas(hover);
    ctx.beginPath();
    ctx.arc(cx, cy, Number($("radius").value) * view.scale, 0, 2 * Math.PI);
    ctx.strokeStyle = state.tool === "mask-add" ? "#1478ff" : "#ff3030";
    ctx.lineWidth = 1;
    ctx.stroke();
  }
}

// ---------------------------------------------------------------- pointer

function eventPoint(event) {
  const rect = canvas.getBoundingClientRect();
  return [event.clientX - rect.left, event.clientY - rect.top];
}

function hitVertex(screen) {
  const handles = vertices();
  for (let k = handles.length - 1; k >= 0; k--) {
    if (distance(view.toCanvas(handles[k]), screen) <= HIT_PX) return k;
  }
  return -1;
}

function hitSegment(screen) {
  const handles = vertices().map((p) => view.toCanvas(p));
  for (let k = 0; k + 1 < handles.length; k++) {
    if (segmentDistance(screen, handles[k], handles[k + 1]) <= HIT_PX) return k;
  }
  return -1;
}

function roundPoint([x, y]) {
  return [Math.round(x * 100) / 100, Math.round(y * 100) / 100];
}

canvas.addEventListener("pointerdown", (event) => {
  if (!state.exemplar) return;
  canvas.focus();
  canvas.setPointerCapture(event.pointerId);
  const screen = eventPoint(event);
  if (event.button === 1 || spaceHeld) {
    drag = { kind: "pan", last: screen };
    return;
  }
  if (event.button !== 0) return;
  const image = roundPoint(view.toImage(screen));
  if (state.tool.startsWith("mask")) {
    history.push(state.annotation);
    const editRecord = {
      op: state.tool === "mask-add" ? "add" : "erase",
      radius_px: Number($("radius").value) || 6,
      points: [image],
    };
    state.annotation.mask_edits = [...(state.annotation.mask_edits || []), editRecord];
    drag = { kind: "mask", edit: editRecord };
    rebuildMask();
    draw();
    return;
  }
  const hit = hitVertex(screen);
  if (hit >= 0) {
    state.selected = hit;
    drag = {
      kind: "vertex",
      index: hit,
      before: structuredClone(state.annotation),
      from: vertices().map((p) => [...p]),
      moved: false,
    };
    draw();
    return;
  }
  // A click on the spine itself is kept for double-click insertion, not a new point.
  drag = hitSegment(screen) >= 0 ? { kind: "segment" } : { kind: "click", at: image };
});

canvas.addEventListener("pointermove", (event) => {
  const screen = eventPoint(event);
  hover = roundPoint(view.toImage(screen));
  if (!drag) {
    if (state.tool.startsWith("mask")) draw();
    return;
  }
  if (drag.kind === "pan") {
    view.pan(screen[0] - drag.last[0], screen[1] - drag.last[1]);
    drag.last = screen;
    draw();
  } else if (drag.kind === "vertex") {
    const points = drag.from.map((p) => [...p]);
    points[drag.index] = roundPoint(view.toImage(screen));
    drag.moved = true;
    drag.current = points;
    state.annotation = { ...state.annotation, mode: "spine", spine: points };
    draw();
  } else if (drag.kind === "mask") {
    const last = drag.edit.points.at(-1);
    if (distance(hover, last) >= Math.max(1, drag.edit.radius_px / 3)) drag.edit.points.push(hover);
    rebuildMask();
    draw();
  }
});

canvas.addEventListener("pointerup", () => {
  const d = drag;
  drag = null;
  if (!d) return;
  if (d.kind === "vertex") {
    if (!d.moved) return;
    // The drag changed the working copy live; undo goes back to before it.
    history.push(d.before);
    touched(true);
  } else if (d.kind === "mask") {
    touched(true);
  } else if (d.kind === "click") {
    click(d.at);
  }
});

canvas.addEventListener("dblclick", (event) => {
  const screen = eventPoint(event);
  const k = hitSegment(screen);
  if (k < 0 || hitVertex(screen) >= 0) return;
  const points = vertices().map((p) => [...p]);
  points.splice(k + 1, 0, roundPoint(view.toImage(screen)));
  edit((a) => {
    a.mode = "spine";
    a.spine = points;
  });
  state.selected = k + 1;
});

canvas.addEventListener("contextmenu", (event) => {
  event.preventDefault();
  const k = hitVertex(eventPoint(event));
  if (k >= 0) deleteVertex(k);
});

canvas.addEventListener(
  "wheel",
  (event) => {
    event.preventDefault();
    view.zoomAt(eventPoint(event), Math.exp(-event.deltaY * 0.0015));
    draw();
  },
  { passive: false },
);

function click(point) {
  const a = state.annotation;
  const [w, h] = state.exemplar.size_px;
  if (point[0] < 0 || point[1] < 0 || point[0] >= w || point[1] >= h) {
    message("that click is outside the exemplar", true);
    return;
  }
  if (state.tool === "spine") {
    const points = a.mode === "spine" && a.spine ? a.spine.map((p) => [...p]) : [];
    points.push(point);
    edit((x) => {
      x.mode = "spine";
      x.spine = points;
      x.start = x.end = null;
    }, { respine: points.length >= 2 });
    state.proposal = false;
    if (points.length < 2) state.geometry = null;
    draw();
    return;
  }
  // DecoBrush: start, then end; a third click starts over.
  const starting = a.mode === "spine" || !a.start || (a.start && a.end);
  edit((x) => {
    x.mode = "endpoints";
    x.spine = null;
    if (starting) {
      x.start = point;
      x.end = null;
    } else {
      x.end = point;
    }
  }, { respine: !starting });
  if (starting) {
    state.geometry = null;
    message("now click the end of the stroke");
  }
  draw();
}

function deleteVertex(k) {
  const points = vertices().map((p) => [...p]);
  if (points.length <= 2) {
    message("a spine needs two vertices", true);
    return;
  }
  points.splice(k, 1);
  edit((a) => {
    a.mode = "spine";
    a.spine = points;
  });
  state.selected = -1;
}

// ---------------------------------------------------------------- keyboard

function setTool(tool) {
  state.tool = tool;
  renderPanel();
  draw();
}

function toggleOverlay(name) {
  state.overlays[name] = !state.overlays[name];
  document.querySelector(`[data-overlay="${name}"]`).checked = state.overlays[name];
  if (name === "uv" && state.overlays.uv) refreshUv();
  draw();
}

function toggleHelp(show) {
  $("help").hidden = show === undefined ? !$("help").hidden : !show;
  if (!$("help").hidden) $("help-close").focus();
  else canvas.focus();
}

document.addEventListener("keydown", (event) => {
  const typing = ["INPUT", "TEXTAREA", "SELECT"].includes(event.target.tagName) && event.target.type !== "checkbox" && event.target.type !== "radio";
  const ctrl = event.ctrlKey || event.metaKey;
  const key = event.key;
  if (ctrl && key.toLowerCase() === "s") {
    event.preventDefault();
    state.dirty = true;
    save();
    return;
  }
  if (key === "Escape") {
    if (!$("help").hidden) toggleHelp(false);
    else if (typing) event.target.blur();
    else if (state.annotation?.start && !state.annotation.end) {
      edit((a) => {
        a.start = null;
      }, { respine: true });
    }
    return;
  }
  if (typing || !state.exemplar) return;
  if (ctrl && key.toLowerCase() === "z") {
    event.preventDefault();
    event.shiftKey ? redo() : undo();
    return;
  }
  if (ctrl && key.toLowerCase() === "y") {
    event.preventDefault();
    redo();
    return;
  }
  if (ctrl || event.altKey || state.conflict) return;
  const actions = {
    n: () => openPosition(state.position + 1),
    p: () => openPosition(state.position - 1),
    a: () => (setStatus("accepted"), save()),
    r: () => (setStatus("rejected"), save()),
    f: () => (setStatus("flagged"), $("comment").focus()),
    "?": () => toggleHelp(),
    1: () => setTool("endpoints"),
    2: () => setTool("spine"),
    3: () => setTool("mask-add"),
    4: () => setTool("mask-erase"),
    m: () => toggleOverlay("mask"),
    o: () => toggleOverlay("outline"),
    i: () => toggleOverlay("ribs"),
    u: () => toggleOverlay("uv"),
    b: () => cycleForeground(),
    "+": () => (view.zoomAt([canvas.clientWidth / 2, canvas.clientHeight / 2], 1.25), draw()),
    "=": () => (view.zoomAt([canvas.clientWidth / 2, canvas.clientHeight / 2], 1.25), draw()),
    "-": () => (view.zoomAt([canvas.clientWidth / 2, canvas.clientHeight / 2], 0.8), draw()),
    0: () => fit(),
    "[": () => ($("radius").value = Math.max(1, Number($("radius").value) - 1)),
    "]": () => ($("radius").value = Math.min(200, Number($("radius").value) + 1)),
    Delete: () => state.selected >= 0 && deleteVertex(state.selected),
    Backspace: () => state.selected >= 0 && deleteVertex(state.selected),
  };
  if (key === " ") {
    spaceHeld = true;
    event.preventDefault();
    return;
  }
  if (actions[key]) {
    event.preventDefault();
    actions[key]();
  }
});

document.addEventListener("keyup", (event) => {
  if (event.key === " ") spaceHeld = false;
});

function fit() {
  if (!state.exemplar) return;
  view.fit(...state.exemplar.size_px, canvas.clientWidth, canvas.clientHeight);
  draw();
}

// ---------------------------------------------------------------- wiring

$("library").addEventListener("change", (event) => openLibrary(event.target.value));
for (const button of document.querySelectorAll("[data-tool]")) {
  button.addEventListener("click", () => setTool(button.dataset.tool));
}
for (const box of document.querySelectorAll("[data-overlay]")) {
  box.addEventListener("change", () => toggleOverlay(box.dataset.overlay));
}
for (const radio of document.querySelectorAll('input[name="foreground"]')) {
  radio.addEventListener("change", () =>
    edit((a) => {
      a.foreground = radio.value || null;
    }, { respine: false }),
  );
}
$("comment").addEventListener("input", () => touched(false));
$("annotator").addEventListener("change", () => localStorage.setItem("annotator", $("annotator").value));
$("accept").addEventListener("click", () => (setStatus("accepted"), save()));
$("reject").addEventListener("click", () => (setStatus("rejected"), save()));
$("flag").addEventListener("click", () => (setStatus("flagged"), $("comment").focus()));
$("save").addEventListener("click", () => ((state.dirty = true), save()));
$("undo").addEventListener("click", undo);
$("redo").addEventListener("click", redo);
$("fit").addEventListener("click", fit);
$("help-button").addEventListener("click", () => toggleHelp());
$("help-close").addEventListener("click", () => toggleHelp(false));
$("conflict-reload").addEventListener("click", () => resolveConflict(false));
$("conflict-keep").addEventListener("click", () => resolveConflict(true));
window.addEventListener("resize", () => {
  resize();
  draw();
});
window.addEventListener("beforeunload", (event) => {
  if (state.dirty) event.preventDefault();
});

$("annotator").value =
  new URLSearchParams(location.search).get("annotator") || localStorage.getItem("annotator") || "";

// For tests and scripting: the state, and image px -> page px.
window.ui = {
  state,
  view,
  toPage(point) {
    const rect = canvas.getBoundingClientRect();
    const [x, y] = view.toCanvas(point);
    return [rect.left + x, rect.top + y];
  },
  get idle() {
    return state.pending === 0 && !state.saving;
  },
  ready: loadLibraries().catch((error) => message(error.message, true)),
};
