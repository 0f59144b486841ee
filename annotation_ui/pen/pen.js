// The pen page (HelpingHand capture, §2.3; pipeline/annotation/server.py add_pen_routes).
// Every sample the browser has (PointerEvent.getCoalescedEvents) is kept with its pose:
// pressure, tiltX, tiltY, twist, altitudeAngle, azimuthAngle. Mouse and touch strokes are
// recorded without pose (docs/formats/pen.md). Saves carry the revision they were based
// on; a stale one is refused (409) and nothing is lost.

import { call } from "/common/http.js";

const $ = (id) => document.getElementById(id);
const surface = $("surface");
const ctx = surface.getContext("2d");
const status = $("status");
const POSE = ["pressure", "tilt_x", "tilt_y", "twist", "altitude", "azimuth"];

let page = null; // the recording being drawn (docs/formats/pen.md)
let drawing = null; // the stroke under the pointer
let t0 = performance.now();
let dirty = false;
document.body.dataset.ready = "0";

function say(text, error = false) {
  status.textContent = text;
  status.classList.toggle("error", error);
}

function prompt() {
  return $("prompt-text").value.trim() || $("prompt").value;
}

function showPrompt() {
  $("shown-prompt").textContent = prompt();
}

function width(stroke, k) {
  return stroke.pressure ? 0.5 + 4 * stroke.pressure[k] : 1.5;
}

function segment(stroke, k) {
  ctx.strokeStyle = stroke.pointer_type === "pen" ? "#1e1e1e" : "#555";
  ctx.lineCap = "round";
  ctx.lineWidth = width(stroke, k);
  ctx.beginPath();
  ctx.moveTo(stroke.x[k - 1], stroke.y[k - 1]);
  ctx.lineTo(stroke.x[k], stroke.y[k]);
  ctx.stroke();
}

function redraw() {
  ctx.clearRect(0, 0, surface.width, surface.height);
  for (const stroke of page.strokes) {
    for (let k = 1; k < stroke.x.length; k++) segment(stroke, k);
  }
  document.body.dataset.strokes = String(page.strokes.length);
}

function clamp(v, lo, hi) {
  return Math.min(Math.max(v, lo), hi);
}

function add(stroke, e) {
  // Canvas px from the event: inside the border, scaled as the canvas is displayed.
  const r = surface.getBoundingClientRect();
  const x = (e.clientX - r.left - surface.clientLeft) * (surface.width / surface.clientWidth);
  const y = (e.clientY - r.top - surface.clientTop) * (surface.height / surface.clientHeight);
  const n = stroke.x.length;
  if (n && stroke.x[n - 1] === x && stroke.y[n - 1] === y) return false;
  stroke.t.push(Math.max(e.timeStamp - t0, n ? stroke.t[n - 1] : 0));
  stroke.x.push(x);
  stroke.y.push(y);
  if (stroke.pointer_type === "pen") {
    stroke.pressure.push(clamp(e.pressure, 0, 1));
    stroke.tilt_x.push(clamp(e.tiltX || 0, -90, 90));
    stroke.tilt_y.push(clamp(e.tiltY || 0, -90, 90));
    stroke.twist.push(clamp(e.twist || 0, 0, 359.999));
    stroke.altitude.push(clamp(e.altitudeAngle ?? Math.PI / 2, 0, Math.PI / 2));
    stroke.azimuth.push(clamp(e.azimuthAngle ?? 0, 0, 2 * Math.PI));
  }
  return true;
}

function begin(event) {
  if (!page || event.button !== 0) return;
  surface.setPointerCapture(event.pointerId);
  const type = ["pen", "mouse", "touch"].includes(event.pointerType) ? event.pointerType : "mouse";
  drawing = { pointer_type: type, t: [], x: [], y: [] };
  for (const key of POSE) drawing[key] = type === "pen" ? [] : null;
  add(drawing, event);
  $("device").textContent = type === "pen" ? "pen: pressure, tilt and twist recorded"
    : `${type}: recorded without pose`;
}

function move(event) {
  if (!drawing) return;
  const samples = event.getCoalescedEvents ? event.getCoalescedEvents() : [];
  for (const e of samples.length ? samples : [event]) {
    if (add(drawing, e) && drawing.x.length > 1) segment(drawing, drawing.x.length - 1);
  }
}

function end() {
  if (!drawing) return;
  const stroke = drawing;
  drawing = null;
  if (stroke.x.length < 2) return; // a tap is no stroke
  page.strokes.push(stroke);
  dirty = true;
  document.body.dataset.strokes = String(page.strokes.length);
  say(`${page.strokes.length} strokes, not saved`);
}

async function open() {
  const artist = $("artist").value.trim();
  const name = $("page").value.trim();
  try {
    page = await call("GET", `/api/pen/${encodeURIComponent(artist)}/${encodeURIComponent(name)}`);
  } catch (error) {
    say(String(error.message), true);
    return;
  }
  if (page.prompt) $("prompt-text").value = page.prompt;
  showPrompt();
  t0 = performance.now() - Math.max(0, ...page.strokes.map((s) => s.t[s.t.length - 1] + 500));
  dirty = false;
  redraw();
  say(`${artist}/${name}: ${page.strokes.length} strokes, revision ${page.revision}`);
}

async function save() {
  if (!page) return;
  const body = { ...page, prompt: prompt(), source: "browser",
    surface: [surface.width, surface.height] };
  try {
    const saved = await call("PUT",
      `/api/pen/${encodeURIComponent(page.artist)}/${encodeURIComponent(page.page)}`, body);
    page.revision = saved.revision;
    dirty = false;
    say(`saved revision ${saved.revision}: ${saved.strokes.length} strokes`);
    document.body.dataset.saved = String(saved.revision);
  } catch (error) {
    const current = error.body && error.body.current;
    say(error.status === 409
      ? `not saved: ${error.message} (revision ${current ? current.revision : "?"} on disk)`
      : `not saved: ${error.message}`, true);
    document.body.dataset.conflict = String(error.status);
  }
}

function undo() {
  if (!page || !page.strokes.length) return;
  page.strokes.pop();
  dirty = true;
  redraw();
  say(`${page.strokes.length} strokes, not saved`);
}

surface.addEventListener("pointerdown", begin);
surface.addEventListener("pointermove", move);
surface.addEventListener("pointerup", end);
surface.addEventListener("pointercancel", end);
$("open").addEventListener("click", open);
$("save").addEventListener("click", save);
$("undo").addEventListener("click", undo);
$("prompt").addEventListener("change", showPrompt);
$("prompt-text").addEventListener("input", showPrompt);
document.addEventListener("keydown", (event) => {
  if ((event.ctrlKey || event.metaKey) && event.key === "z") { event.preventDefault(); undo(); }
  if ((event.ctrlKey || event.metaKey) && event.key === "s") { event.preventDefault(); save(); }
});
window.addEventListener("beforeunload", (event) => {
  if (dirty) event.preventDefault();
});

const wanted = new URLSearchParams(location.search);
if (wanted.get("artist")) $("artist").value = wanted.get("artist");
if (wanted.get("page")) $("page").value = wanted.get("page");
open().then(() => { document.body.dataset.ready = "1"; });
