// Real or synthetic? (§2.7.2, §3.8; pipeline/studio/study.py). Each trial shows one of the
// library's exemplars beside a stroke synthesised along its spine, in random order; the
// pick is recorded by the server, which alone knows which side was real (no feedback:
// observers are not trained by the answers).

import { call } from "/common/http.js";

const $ = (id) => document.getElementById(id);
let trial = null;
let answered = 0;
document.body.dataset.ready = "0";
document.body.dataset.answered = "0";

function say(text, error = false) {
  $("status").textContent = text;
  $("status").classList.toggle("error", error);
}

async function next() {
  trial = null;
  delete document.body.dataset.trial;
  $("pair").hidden = true;
  say("painting the next pair…");
  try {
    const t = await call("POST", `/api/study/${encodeURIComponent($("library").value)}/trials`);
    await Promise.all(["left", "right"].map((side) => new Promise((resolve, reject) => {
      const img = $(`${side}-img`);
      img.onload = resolve;
      img.onerror = () => reject(new Error("a picture did not load"));
      img.src = t[side];
    })));
    trial = t;
    $("pair").hidden = false;
    say(`${t.library} ${t.version}: which one is real?`);
    document.body.dataset.trial = t.id;
  } catch (error) {
    say(error.message, true);
  }
}

async function pick(side) {
  if (!trial) return;
  const id = trial.id;
  trial = null;
  try {
    await call("POST", `/api/study/trials/${id}/answer`, { pick: side, observer: $("observer").value.trim() });
    answered += 1;
    document.body.dataset.answered = String(answered);
    $("count").textContent = `${answered} answered`;
  } catch (error) {
    say(error.message, true);
    return;
  }
  await next();
}

$("left").addEventListener("click", () => pick("left"));
$("right").addEventListener("click", () => pick("right"));
$("start").addEventListener("click", next);
document.addEventListener("keydown", (event) => {
  if (event.target.tagName === "INPUT") return;
  if (event.key === "ArrowLeft") pick("left");
  if (event.key === "ArrowRight") pick("right");
});

(async () => {
  const libraries = await call("GET", "/api/libraries");
  const strokes = libraries.filter((l) => l.kind === "shape" || l.kind === "decorative");
  $("library").replaceChildren(...strokes.map((l) => new Option(`${l.name} ${l.version}`, l.name)));
  const wanted = new URLSearchParams(location.search).get("library");
  if (wanted && strokes.some((l) => l.name === wanted)) $("library").value = wanted;
  document.body.dataset.ready = "1";
  say("pick a library and press Start");
})();
