// The painting studio (pipeline/studio/server.py). While a stroke is drawn its raw path
// shows at once on the ink layer; on pointer-up the server synthesises it from the chosen
// library, lays it on the painting and answers the changed window, which replaces the
// raw path. Strokes are sent one at a time, in the order they were drawn. Space + drag
// or the middle button pans, Ctrl + wheel zooms at the cursor (zoom.js).

import { request, call } from "/common/http.js";
import { Zoom } from "./zoom.js";

const $ = (id) => document.getElementById(id);
const picture = $("picture");
const ink = $("ink");
const status = $("status");
const KINDS = { brush: ["shape", "decorative"], glaze: ["shape", "decorative"],
  smear: ["shape", "decorative"], smudge: ["smudge"], eraser: ["shape", "decorative"],
  "refine-add": ["decorative"], "refine-erase": ["decorative"] };

let libraries = [];
let handChosen = false; // the user picked a hand (or the taper) themselves
let name = null;
let drawing = null; // {points, pressure, pointerType} while the pointer is down
let panning = null; // the last client point while the view is dragged
let spaceHeld = false;
let queue = Promise.resolve(); // the strokes and history calls, one after another
let pending = 0;
document.body.dataset.pending = "0";
const zoom = new Zoom($("stage"), $("sheet"), [picture, ink], (scale) => {
  $("zoom-value").textContent = `${Math.round(scale * 100)} %`;
  document.body.dataset.zoom = String(scale);
});

function say(text, error = false) {
  status.textContent = text;
  status.classList.toggle("error", error);
}

function tool() {
  return document.querySelector("input[name=tool]:checked").value;
}

function fill(select, items) {
  const keep = select.value;
  select.replaceChildren(...items.map((l) => new Option(`${l.name} ${l.version}`, l.name)));
  if (items.some((l) => l.name === keep)) select.value = keep;
}

function showTool() {
  const t = tool();
  fill($("library"), libraries.filter((l) => KINDS[t].includes(l.kind)));
  fill($("pigment"), libraries.filter((l) => l.kind === "pigment"));
  fill($("smear"), libraries.filter((l) => l.kind === "smear"));
  const hand = $("hand").value;
  $("hand").replaceChildren(new Option("taper", ""),
    ...libraries.filter((l) => l.kind === "pen").map((l) => new Option(`${l.name} ${l.version}`, l.name)));
  // By default a mouse or finger draws with the first pen library's hand, if there is one.
  const pens = [...$("hand").options].map((o) => o.value);
  $("hand").value = pens.includes(hand) && handChosen ? hand : (pens[1] || "");
  $("pigment-field").hidden = t !== "glaze";
  $("smear-field").hidden = t !== "smear";
}

async function drawPng(blob, x = 0, y = 0) {
  const bitmap = await createImageBitmap(blob);
  picture.getContext("2d").drawImage(bitmap, x, y);
  bitmap.close();
}

async function open(painting) {
  name = painting;
  const doc = await call("GET", `/api/paintings/${encodeURIComponent(name)}`);
  const [w, h] = doc.canvas;
  for (const c of [picture, ink]) { c.width = w; c.height = h; }
  zoom.reset(w, h);
  await drawPng(await call("GET", `/api/paintings/${encodeURIComponent(name)}/canvas.png`));
  $("export").href = `/api/paintings/${encodeURIComponent(name)}/canvas.png`;
  $("export").download = `${name}.png`;
  say(`${name}: ${doc.strokes.length} strokes, revision ${doc.revision}`);
  document.body.dataset.strokes = String(doc.strokes.length);
}

async function refreshPaintings(select) {
  const names = await call("GET", "/api/paintings");
  $("painting").replaceChildren(...names.map((n) => new Option(n, n)));
  if (select) $("painting").value = select;
  return names;
}

// A taper where the device gives no pressure (mouse, touch): full in the middle, thinner
// at both ends, over the stroke's arc length.
function taper(points) {
  const s = [0];
  for (let i = 1; i < points.length; i++) {
    s.push(s[i - 1] + Math.hypot(points[i][0] - points[i - 1][0], points[i][1] - points[i - 1][1]));
  }
  const total = s[s.length - 1] || 1;
  return s.map((d) => Math.round((0.35 + 0.65 * Math.sin(Math.PI * d / total) ** 0.6) * 1000) / 1000);
}

// A random id per stroke (crypto.randomUUID exists only on https or loopback pages; a
// studio bound to the network with a token is plain http).
function strokeId() {
  const bytes = crypto.getRandomValues(new Uint8Array(16));
  return Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
}

function position(event) {
  const box = ink.getBoundingClientRect();
  const x = (event.clientX - box.left) * (ink.width / box.width);
  const y = (event.clientY - box.top) * (ink.height / box.height);
  return [Math.round(x * 100) / 100, Math.round(y * 100) / 100];
}

function opacity() {
  return Number($("opacity").value) / 100;
}

function inkSegment(from, to, p) {
  const g = ink.getContext("2d");
  g.strokeStyle = $("colour").value;
  g.globalAlpha = 0.5 * opacity();
  g.lineCap = "round";
  g.lineWidth = Math.max(1, Number($("width").value) * p);
  g.beginPath();
  g.moveTo(...from);
  g.lineTo(...to);
  g.stroke();
}

// A pen's tilt and twist, recorded with the stroke (tilt widens the mark with "Tilt widens").
function pose(e) {
  const clamp = (v, lo, hi) => Math.min(Math.max(v || 0, lo), hi);
  return [clamp(e.tiltX, -90, 90), clamp(e.tiltY, -90, 90), clamp(e.twist, 0, 359.999)];
}

ink.addEventListener("pointerdown", (event) => {
  if (event.button === 1 || (spaceHeld && event.button === 0)) {
    event.preventDefault();
    ink.setPointerCapture(event.pointerId);
    panning = [event.clientX, event.clientY];
    return;
  }
  if (!name || event.button !== 0) return;
  ink.setPointerCapture(event.pointerId);
  drawing = { points: [position(event)], pressure: [event.pressure], pointerType: event.pointerType,
    pose: [pose(event)] };
});

ink.addEventListener("pointermove", (event) => {
  if (panning) {
    // Whole px only (a scroll offset is whole px): the rest waits for the next move.
    const dx = Math.round(event.clientX - panning[0]);
    const dy = Math.round(event.clientY - panning[1]);
    zoom.pan(dx, dy);
    panning = [panning[0] + dx, panning[1] + dy];
    return;
  }
  if (!drawing) return;
  const samples = event.getCoalescedEvents ? event.getCoalescedEvents() : [event];
  for (const e of samples.length ? samples : [event]) {
    const at = position(e);
    const last = drawing.points[drawing.points.length - 1];
    if (at[0] === last[0] && at[1] === last[1]) continue;
    inkSegment(last, at, drawing.pointerType === "pen" ? e.pressure : 0.8);
    drawing.points.push(at);
    drawing.pressure.push(e.pressure);
    drawing.pose.push(pose(e));
  }
});

function finish() {
  panning = null;
  if (!drawing) return;
  const { points, pressure, pointerType, pose: poses } = drawing;
  drawing = null;
  if (points.length < 2) {
    ink.getContext("2d").clearRect(0, 0, ink.width, ink.height);
    return;
  }
  const t = tool();
  if (t.startsWith("refine-")) {
    refine({ mode: t.slice("refine-".length), points, width: Math.min(Number($("width").value), 200) });
    return;
  }
  const stroke = {
    id: strokeId(),
    tool: t,
    library: $("library").value,
    points,
    width: Number($("width").value),
    color: $("colour").value,
    pointer: pointerType,
  };
  // A pen's own pressure; a mouse's or finger's from the chosen pen library's artist
  // (HelpingHand, synthesised on the server), else a taper.
  if (pointerType === "pen") {
    stroke.pressure = pressure.map((p) => Math.min(Math.max(p, 0), 1));
    [stroke.tilt_x, stroke.tilt_y, stroke.twist] = [0, 1, 2].map((k) => poses.map((q) => q[k]));
  }
  else if ($("hand").value) stroke.hand = $("hand").value;
  else stroke.pressure = taper(points);
  if (opacity() < 1) stroke.opacity = opacity();
  if ($("tilt-widens").checked && (stroke.tilt_x || stroke.hand)) stroke.tilt_widens = true;
  if (t === "glaze") { stroke.pigment = $("pigment").value; stroke.method = $("method").value; }
  if (t === "smear") stroke.smear = $("smear").value;
  send(stroke);
}

ink.addEventListener("pointerup", finish);
ink.addEventListener("pointercancel", finish);

function enqueue(work) {
  pending += 1;
  document.body.dataset.pending = String(pending);
  queue = queue.then(work).catch((error) => say(error.message, true)).finally(() => {
    pending -= 1;
    document.body.dataset.pending = String(pending);
  });
  return queue;
}

// POST to one of the painting's actions; the answer is the window that changed, drawn
// where X-Window says. The raw path on the ink layer goes either way.
async function post(painting, action, body) {
  try {
    const response = await request("POST", `/api/paintings/${encodeURIComponent(painting)}/${action}`, body);
    const [x0, y0] = response.headers.get("X-Window").split(",").map(Number);
    await drawPng(await response.blob(), x0, y0);
    return response;
  } finally {
    ink.getContext("2d").clearRect(0, 0, ink.width, ink.height);
  }
}

function send(stroke) {
  const painting = name;
  const started = performance.now();
  say("painting…");
  return enqueue(async () => {
    const response = await post(painting, "strokes", { stroke });
    const ms = Math.round(performance.now() - started);
    document.body.dataset.strokes = String(Number(document.body.dataset.strokes || 0) + 1);
    say(`${painting}: stroke laid in ${ms} ms, revision ${response.headers.get("X-Revision")}`);
  });
}

// A scribble that re-synthesises the last stroke, a decorative one, inside it (§4.5.5).
function refine(refinement) {
  const painting = name;
  say("refining…");
  return enqueue(async () => {
    const response = await post(painting, "refine", { refinement });
    document.body.dataset.refined = String(Number(document.body.dataset.refined || 0) + 1);
    say(`${painting}: refined, revision ${response.headers.get("X-Revision")}`);
  });
}

function history(action) {
  if (!name) return;
  const painting = name;
  enqueue(async () => {
    const response = await post(painting, action);
    document.body.dataset.strokes = response.headers.get("X-Strokes");
    say(`${painting}: ${action}, ${response.headers.get("X-Strokes")} strokes`);
  });
}

$("undo").addEventListener("click", () => history("undo"));
$("redo").addEventListener("click", () => history("redo"));
// Keys that act on the view, unless a field is being typed in.
const VIEW_KEYS = { "+": () => zoom.step(1), "=": () => zoom.step(1), "-": () => zoom.step(-1),
  "0": () => zoom.fit(), "1": () => zoom.set(1) };

function typing(event) {
  return event.target.matches("input:not([type=range]):not([type=radio]), select, textarea");
}

document.addEventListener("keydown", (event) => {
  if ((event.ctrlKey || event.metaKey) && event.key.toLowerCase() === "z") {
    event.preventDefault();
    history(event.shiftKey ? "redo" : "undo");
  } else if (event.key === " " && !typing(event)) {
    event.preventDefault(); // no page scroll: Space + drag pans
    spaceHeld = true;
    ink.classList.add("pan");
  } else if (VIEW_KEYS[event.key] && !event.ctrlKey && !event.metaKey && !typing(event)) {
    event.preventDefault();
    VIEW_KEYS[event.key]();
  }
});
document.addEventListener("keyup", (event) => {
  if (event.key !== " " || !spaceHeld) return;
  event.preventDefault(); // a focused button is not pressed by the Space that panned
  spaceHeld = false;
  ink.classList.remove("pan");
});
ink.addEventListener("mousedown", (event) => { if (event.button === 1) event.preventDefault(); });
$("stage").addEventListener("wheel", (event) => {
  if (!event.ctrlKey && !event.metaKey) return; // a plain wheel scrolls (pans)
  event.preventDefault();
  zoom.set(zoom.scale * Math.exp(-event.deltaY * 0.0015), [event.clientX, event.clientY]);
}, { passive: false });
$("zoom-in").addEventListener("click", () => zoom.step(1));
$("zoom-out").addEventListener("click", () => zoom.step(-1));
$("zoom-fit").addEventListener("click", () => zoom.fit());
$("opacity").addEventListener("input", () => {
  $("opacity-value").textContent = `${$("opacity").value} %`;
});
for (const radio of document.querySelectorAll("input[name=tool]")) {
  radio.addEventListener("change", showTool);
}
$("width").addEventListener("input", () => { $("width-value").textContent = $("width").value; });
$("painting").addEventListener("change", () => open($("painting").value).catch((e) => say(e.message, true)));
$("hand").addEventListener("change", () => { handChosen = true; });
$("create").addEventListener("click", async () => {
  const body = {
    name: $("new-name").value.trim(),
    canvas: [Number($("new-width").value), Number($("new-height").value)],
    paper: $("new-paper").value,
  };
  try {
    await call("POST", "/api/paintings", body);
    await refreshPaintings(body.name);
    await open(body.name);
  } catch (error) {
    say(error.message, true);
  }
});

async function start() {
  try {
    libraries = await call("GET", "/api/libraries");
    showTool();
    const names = await refreshPaintings();
    if (names.length) await open(names[0]);
    else say("no painting yet: name one and press New");
  } catch (error) {
    say(error.message, true);
  }
  document.body.dataset.ready = "1";
}

start();
