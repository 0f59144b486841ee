"""The painting studio: a real server on loopback, the page in real headless Chromium."""

from __future__ import annotations

import io
import json
import math
import shutil
import threading
import time
import uuid
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image

from tests.conftest import PipelineServer, run_pipeline
from tests.e2e.test_annotation_ui import ARGS, CHROMIUM, SHOTS

pytestmark = [pytest.mark.e2e, pytest.mark.xdist_group("builds")]


@pytest.fixture(scope="module")
def libraries(sample_builds, tmp_path_factory) -> Path:
    """A copy of the releases of a fresh-clone build (one can be tampered with)."""
    root = tmp_path_factory.mktemp("studio") / "libraries"
    shutil.copytree(sample_builds["a"][0] / "processed" / "libraries", root)
    return root


@pytest.fixture
def studio(libraries, tmp_path):
    paintings, study = tmp_path / "paintings", tmp_path / "study"
    server = PipelineServer(
        "studio", "--libraries", libraries, "--paintings", paintings, "--study", study
    )
    server.paintings, server.study = paintings, study
    yield server
    server.stop()


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    SHOTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()


def _open(browser, url: str):
    page = browser.new_context(viewport={"width": 1300, "height": 900}).new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("() => document.body.dataset.ready === '1'")
    return page, errors


def _new_painting(page, name: str, width: int, height: int) -> None:
    """A new painting made with the page's own fields, open and empty."""
    page.fill("#new-name", name)
    page.fill("#new-width", str(width))
    page.fill("#new-height", str(height))
    page.click("#create")
    _painted(page, 0)


def _draw(page, points, forces, pointer: str, tilts=None) -> None:
    """A stroke as the browser sees a device's (DevTools' Input.dispatchMouseEvent);
    ``tilts``: a pen's (tiltX, tiltY, twist) per point."""
    cdp = page.context.new_cdp_session(page)
    box = "e => { const r = e.getBoundingClientRect(); return [r.left, r.top]; }"
    left, top = page.eval_on_selector("#ink", box)
    events = ["mousePressed"] + ["mouseMoved"] * (len(points) - 2) + ["mouseReleased"]
    for k, (kind, (x, y), force) in enumerate(zip(events, points, forces, strict=True)):
        event = {
            "type": kind, "x": left + x, "y": top + y, "button": "left",
            "buttons": 0 if kind == "mouseReleased" else 1, "clickCount": 1,
            "pointerType": pointer, "force": force,
        }  # fmt: skip
        if tilts is not None:
            event.update(zip(("tiltX", "tiltY", "twist"), tilts[k], strict=True))
        cdp.send("Input.dispatchMouseEvent", event)
    cdp.detach()


def _painted(page, strokes: int) -> None:
    page.wait_for_function(
        f"() => document.body.dataset.pending === '0' && document.body.dataset.strokes === '{strokes}'",  # noqa: E501
        timeout=60000,
    )


def _canvas(url: str, name: str) -> bytes:
    response = httpx.get(f"{url}/api/paintings/{name}/canvas.png", timeout=60)
    assert response.status_code == 200, response.text
    return response.content


def _grey(png: bytes) -> np.ndarray:
    with Image.open(io.BytesIO(png)) as image:
        return np.asarray(image.convert("L"))


def _ink(png: bytes) -> np.ndarray:
    return _grey(png) < 200


def test_pen_and_mouse_strokes_undo_reload_and_export(browser, studio, libraries, tmp_path):
    """A pen stroke whose force rises is thin where it starts and thick where it ends; a
    mouse stroke tapers at both ends; undo takes exactly the last stroke off; a reload
    shows the saved painting; the exported PNG is what ``render --painting`` writes."""
    page, errors = _open(browser, studio.url)
    _new_painting(page, "first", 900, 500)
    n = 80
    pen = [(60 + 10 * i, 130 + 30 * math.sin(i / 12)) for i in range(n)]
    tilts = [(-30 + i // 2, 20, (7 * i) % 360) for i in range(n)]
    _draw(page, pen, [0.15 + 0.85 * i / (n - 1) for i in range(n)], "pen", tilts)
    _painted(page, 1)
    after_pen = _canvas(studio.url, "first")
    mouse = [(60 + 10 * i, 360.0) for i in range(n)]
    _draw(page, mouse, [0.5] * n, "mouse")
    _painted(page, 2)
    ink = _ink(_canvas(studio.url, "first"))
    top, bottom = ink[:250], ink[250:]
    thick_start, thick_end = top[:, 90:130].sum(0).mean(), top[:, 780:820].sum(0).mean()
    print(f"\npen stroke thickness, force 0.2 vs 0.95: {thick_start:.1f} vs {thick_end:.1f} px")
    assert thick_end > 2.5 * thick_start > 0
    start, middle = bottom[:, 60:80].sum(0).mean(), bottom[:, 430:470].sum(0).mean()
    print(f"mouse stroke (pen_ada's pressure): first 20 px {start:.1f}, middle {middle:.1f} px")
    assert middle > 1.4 * start > 0  # the artist's pen touches down lightly

    page.click("#undo")
    _painted(page, 1)
    assert _canvas(studio.url, "first") == after_pen  # exactly the last stroke is gone
    page.click("#redo")
    _painted(page, 2)

    page.reload()
    page.wait_for_function("() => document.body.dataset.ready === '1'")
    _painted(page, 2)
    shown = page.evaluate(
        "() => { const c = document.getElementById('picture');"
        " return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data); }"
    )
    exported = _canvas(studio.url, "first")
    with Image.open(io.BytesIO(exported)) as image:
        expected = np.asarray(image.convert("RGBA")).ravel()
    assert np.array_equal(np.asarray(shown, np.uint8), expected)  # the page shows the painting

    out = tmp_path / "replayed.png"
    painting = studio.paintings / "first.json"
    result = run_pipeline("render", "--painting", painting, "--libraries", libraries, "--out", out)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes() == exported
    record = json.loads(painting.read_text())
    assert [s["pointer"] for s in record["strokes"]] == ["pen", "mouse"]
    assert record["libraries"]["charcoal"]["version"] == "0.1.0"
    # The mouse stroke's pressure is the pen library's artist's (HelpingHand), replayed
    # from the release the painting names; the pen stroke keeps its own.
    assert record["strokes"][1]["hand"] == "pen_ada" and "pressure" not in record["strokes"][1]
    pen_stroke = record["strokes"][0]
    assert "hand" not in pen_stroke and len(pen_stroke["pressure"]) == len(pen_stroke["points"])
    # The pen's tilt and twist are recorded with it, one value per point as injected.
    assert len(pen_stroke["tilt_x"]) == len(pen_stroke["points"])
    assert set(pen_stroke["tilt_y"]) == {20} and min(pen_stroke["tilt_x"]) == -30
    assert max(pen_stroke["tilt_x"]) == -30 + (n - 1) // 2 and max(pen_stroke["twist"]) > 300
    assert "tilt_x" not in record["strokes"][1]  # a mouse has none
    assert record["libraries"]["pen_ada"]["version"] == "0.1.0"
    page.screenshot(path=str(SHOTS / "studio-pen-and-mouse.png"))
    page.select_option("#hand", "")  # the taper instead
    _draw(page, [(60 + 10 * i, 470.0) for i in range(n)], [0.5] * n, "mouse")
    _painted(page, 3)
    tapered = json.loads(painting.read_text())["strokes"][2]
    assert "hand" not in tapered and min(tapered["pressure"]) < 0.5 < max(tapered["pressure"])
    taper = _ink(_canvas(studio.url, "first"))[420:]
    ends, middle = taper[:, 70:100].sum(0).mean(), taper[:, 430:470].sum(0).mean()
    print(f"mouse stroke (taper) thickness, ends vs middle: {ends:.1f} vs {middle:.1f} px")
    assert middle > 1.3 * ends > 0
    assert errors == []


def test_a_pen_leaning_across_the_stroke_lays_a_wider_mark(browser, studio):
    """With *Tilt widens*: three horizontal pen strokes at one force, upright, leaning 60°
    down the screen (across the motion) and 60° to the right (along it): the leaning-across
    one is twice as thick (1 / sin 30°), the leaning-along one as thick as the upright."""
    page, errors = _open(browser, studio.url)
    _new_painting(page, "tilt", 900, 600)
    page.check("#tilt-widens")
    n = 60
    for k, tilt in enumerate(((0, 0, 0), (0, 60, 0), (60, 0, 0))):
        line = [(100 + 12 * i, 120.0 + 180 * k) for i in range(n)]
        _draw(page, line, [0.5] * n, "pen", [tilt] * n)
        _painted(page, k + 1)
    ink = _ink(_canvas(studio.url, "tilt"))
    upright, across, along = (ink[180 * k : 180 * (k + 1), 300:600].sum(0).mean() for k in range(3))
    print(f"\nthickness upright {upright:.1f}, leaning across {across:.1f}, along {along:.1f} px")
    assert 1.7 <= across / upright <= 2.3 and 0.85 <= along / upright <= 1.15
    strokes = json.loads((studio.paintings / "tilt.json").read_text())["strokes"]
    assert all(s["tilt_widens"] for s in strokes)
    page.screenshot(path=str(SHOTS / "studio-tilt.png"))
    assert errors == []


def _create(url: str, name: str, width: int, height: int) -> None:
    response = httpx.post(f"{url}/api/paintings", json={"name": name, "canvas": [width, height]})
    assert response.status_code == 200, response.text


def _post(url: str, name: str, stroke: dict) -> httpx.Response:
    return httpx.post(f"{url}/api/paintings/{name}/strokes", json={"stroke": stroke}, timeout=120)


def _wave(x0: float, y: float, n: int = 40, length: float = 700.0) -> list[list[float]]:
    return [[x0 + length * i / (n - 1), y + 25 * math.sin(i / 5)] for i in range(n)]


def test_every_tool_on_one_painting(browser, studio):
    """Shape strokes in two colours (the suite's clone has one shape medium), a decorative
    stroke, a glaze, a smear, a smudge and an eraser: each changes the canvas where it
    goes; the page shows them all (a picture for the eye)."""
    _create(studio.url, "tools", 900, 700)
    strokes = [
        {
            "tool": "brush",
            "library": "charcoal",
            "points": _wave(100, 120),
            "width": 60,
            "color": "#1c3d8c",
        },
        {
            "tool": "brush",
            "library": "vine",
            "points": _wave(100, 240),
            "width": 50,
            "color": "#2e6b34",
        },
        {
            "tool": "brush",
            "library": "charcoal",
            "points": _wave(100, 360),
            "width": 70,
            "color": "#a3261d",
        },
        {
            "tool": "glaze",
            "library": "charcoal",
            "pigment": "acrylic_thin",
            "method": "km",
            "points": [[450, 60], [470, 400], [450, 660]],
            "width": 120,
            "color": "#d8b020",
        },
        {
            "tool": "smear",
            "library": "charcoal",
            "smear": "smear",
            "points": [[200, 60], [240, 300], [260, 480]],
            "width": 50,
            "color": "#b3202a",
        },
        {
            "tool": "smudge",
            "library": "smudge",
            "points": [[700, 90], [720, 260], [730, 420]],
            "width": 60,
        },
        {
            "tool": "eraser",
            "library": "charcoal",
            "points": [[560, 90], [640, 100], [680, 140]],
            "width": 90,
        },
    ]
    before = _grey(_canvas(studio.url, "tools"))
    for stroke in strokes:
        start = time.perf_counter()
        response = _post(studio.url, "tools", stroke)
        assert response.status_code == 200, response.text
        x0, y0, x1, y1 = map(int, response.headers["X-Window"].split(","))
        print(f"\n{stroke['tool']} with {stroke['library']}: {time.perf_counter() - start:.2f} s")
        after = _grey(_canvas(studio.url, "tools"))
        changed = np.abs(after.astype(int) - before) > 2
        assert changed.any() and not changed[:y0].any() and not changed[y1:].any()
        assert not changed[:, :x0].any() and not changed[:, x1:].any()  # inside its window
        before = after
    # The eraser gave the first wave's paint back to the paper along its middle.
    paper = _grey(_canvas(studio.url, "tools"))[100:108, 636:644]
    print(f"erased: grey {paper.mean():.1f} (paper {_grey(_canvas(studio.url, 'tools'))[690, 10]})")
    assert np.abs(paper.astype(int) - int(_grey(_canvas(studio.url, "tools"))[690, 10])).max() <= 3
    page, errors = _open(browser, studio.url)
    _painted(page, len(strokes))
    page.screenshot(path=str(SHOTS / "studio-every-tool.png"))
    assert errors == []


def _view(page) -> dict:
    """The ink layer's box on screen, the stage's scroll and the zoom."""
    return page.evaluate(
        """() => {
          const r = document.getElementById('ink').getBoundingClientRect();
          const s = document.getElementById('stage');
          return {left: r.left, top: r.top, width: r.width,
                  zoom: Number(document.body.dataset.zoom), scroll: [s.scrollLeft, s.scrollTop],
                  stage: s.getBoundingClientRect().toJSON()};
        }"""
    )


def _drag(page, start, end, button: str, steps: int = 8, modifiers: int = 0) -> None:
    """A drag in client px with one mouse button held."""
    cdp = page.context.new_cdp_session(page)
    held = {"left": 1, "middle": 4}[button]
    for k in range(steps + 1):
        x, y = (a + (b - a) * k / steps for a, b in zip(start, end, strict=True))
        kind = "mousePressed" if k == 0 else "mouseMoved"
        cdp.send("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": button,
                 "buttons": held, "clickCount": 1, "modifiers": modifiers})  # fmt: skip
    cdp.send("Input.dispatchMouseEvent", {"type": "mouseReleased", "x": end[0], "y": end[1],
             "button": button, "buttons": 0, "clickCount": 1})  # fmt: skip
    cdp.detach()


def _set_opacity(page, percent: int) -> None:
    page.eval_on_selector(
        "#opacity", f"e => {{ e.value = {percent}; e.dispatchEvent(new Event('input')); }}"
    )


def _darkness(png: bytes, rows: slice) -> float:
    """Σ (paper L* − L*) over a band of rows: how much paint lies there."""
    from pipeline.colorimetry.colour_science import colour

    with Image.open(io.BytesIO(png)) as image:
        rgb = np.asarray(image.convert("RGB"), np.float64)[rows] / 255
    L = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(rgb))[..., 0]
    return float((np.median(L) - L).clip(0).sum())


def test_zoom_pan_and_opacity_keep_strokes_where_they_are_drawn(browser, studio):
    """A painting larger than the window opens fitted; a stroke drawn at any zoom and
    scroll lands on the painting's pixels under the cursor; Ctrl + wheel zooms about the
    cursor; the middle button and Space + drag pan without painting; a stroke at opacity
    40 % lays about 40 % of the paint of the same stroke at 100 %."""
    _create(studio.url, "big", 1800, 1400)
    page, errors = _open(browser, studio.url)
    _painted(page, 0)
    view = _view(page)
    z = view["zoom"]
    print(f"\n1800 × 1400 opened at zoom {z:.3f}, shown {view['width']:.0f} CSS px wide")
    assert z < 1 and abs(view["width"] - 1800 * z) < 1
    n = 40
    for row, percent in ((300, 100), (900, 40)):
        _set_opacity(page, percent)
        line = [((300 + 600 * i / (n - 1)) * z, row * z) for i in range(n)]
        _draw(page, line, [0.5] * n, "mouse")
        _painted(page, 1 + (row == 900))
    strokes = json.loads((studio.paintings / "big.json").read_text())["strokes"]
    last = 300 + 600 * (n - 2) / (n - 1)  # the pointer's last move (its release adds none)
    for stroke, row in zip(strokes, (300, 900), strict=True):
        xy = np.asarray(stroke["points"])
        assert np.abs(xy[[0, -1]] - [[300, row], [last, row]]).max() < 1.5 / z
    assert "opacity" not in strokes[0] and strokes[1]["opacity"] == 0.4
    png = _canvas(studio.url, "big")
    full, light = _darkness(png, slice(200, 400)), _darkness(png, slice(800, 1000))
    print(f"paint laid at opacity 40 % ÷ 100 %: {light / full:.3f}")
    assert 0.3 <= light / full <= 0.5
    page.screenshot(path=str(SHOTS / "studio-fitted-opacity.png"))
    _set_opacity(page, 100)

    page.keyboard.press("1")
    page.click("#zoom-in")
    page.click("#zoom-in")
    view = _view(page)
    assert view["zoom"] == 2 and abs(view["width"] - 3600) < 1  # 100 % → 150 % → 200 %
    stage = view["stage"]
    at = (stage["x"] + stage["width"] / 2, stage["y"] + stage["height"] / 2)
    under = [(at[0] - view["left"]) / 2, (at[1] - view["top"]) / 2]
    cdp = page.context.new_cdp_session(page)
    cdp.send(
        "Input.dispatchMouseEvent",
        {"type": "mouseWheel", "x": at[0], "y": at[1], "deltaX": 0, "deltaY": -200, "modifiers": 2},
    )  # fmt: skip  (2: Ctrl)
    cdp.detach()
    page.wait_for_function("() => Number(document.body.dataset.zoom) > 2")
    view = _view(page)
    z = view["zoom"]
    still = [(at[0] - view["left"]) / z, (at[1] - view["top"]) / z]
    moved = np.subtract(still, under)
    print(f"Ctrl + wheel: zoom 2 → {z:.3f}, the point under the cursor moved {moved} px")
    assert abs(z - 2 * math.exp(0.3)) < 1e-6 and np.abs(moved).max() < 1.0

    scroll = view["scroll"]
    _drag(page, at, (at[0] - 200, at[1] - 120), "middle")
    assert np.allclose(np.subtract(_view(page)["scroll"], scroll), [200, 120], atol=1)
    page.keyboard.down(" ")
    _drag(page, at, (at[0] + 100, at[1] + 50), "left")
    page.keyboard.up(" ")
    view = _view(page)
    assert np.allclose(np.subtract(view["scroll"], scroll), [100, 70], atol=1)
    assert page.evaluate("() => document.body.dataset.strokes") == "2"  # panning paints nothing

    # A short stroke where the view now is: it lands on the pixels under the cursor.
    start = [(at[0] - view["left"]) / z, (at[1] - view["top"]) / z]
    line = [((start[0] + 120 * i / (n - 1)) * z, start[1] * z) for i in range(n)]
    _draw(page, line, [0.5] * n, "mouse")
    _painted(page, 3)
    xy = np.asarray(json.loads((studio.paintings / "big.json").read_text())["strokes"][2]["points"])
    assert np.abs(xy[0] - start).max() < 1.5 / z
    ink = _ink(_canvas(studio.url, "big"))
    y, x = round(start[1]), round(start[0])
    print(f"stroke at zoom {z:.2f} after panning: drawn from canvas ({x}, {y})")
    assert ink[y - 4 : y + 5, x + 20 : x + 100].mean() > 0.5  # ink under the cursor's path
    assert not ink[y + 60 : y + 120, x + 20 : x + 100].any()
    page.screenshot(path=str(SHOTS / "studio-zoomed.png"))
    assert errors == []


def test_undo_puts_back_the_pixels_the_stroke_changed(libraries, tmp_path, monkeypatch):
    """Every tool, then undo after undo: each leaves the canvas exactly (every layer, every
    bit) as the replay of the log without the undone strokes; within the kept depth no
    undo replays the log and its window is only what the stroke changed; further back an
    undo replays; redo, then undo again, is exact too."""
    from pipeline.runtime import painting as painting_module
    from pipeline.runtime.canvas import LAYERS
    from pipeline.studio import store

    replays = []

    def counted(*args):
        replays.append(1)
        return painting_module.replay(*args)

    monkeypatch.setattr(store, "UNDO_DEPTH", 5)
    monkeypatch.setattr(store, "replay", counted)
    studio = store.Studio(tmp_path / "paintings", libraries)
    studio.create("undo", 900, 700, "#fbfaf6")
    strokes = [
        {"tool": "brush", "library": "charcoal", "points": _wave(100, 120, 30, 400), "width": 60},
        {"tool": "brush", "library": "charcoal", "points": _wave(100, 300, 30, 400), "width": 50},
        {"tool": "glaze", "library": "charcoal", "pigment": "acrylic_thin", "method": "alpha",
         "points": [[450, 60], [470, 400]], "width": 120, "color": "#d8b020", "opacity": 0.7},
        {"tool": "smear", "library": "charcoal", "smear": "smear",
         "points": [[200, 60], [240, 300], [260, 480]], "width": 50, "color": "#b3202a"},
        {"tool": "smudge", "library": "smudge", "points": [[330, 60], [350, 360]], "width": 60},
        {"tool": "eraser", "library": "charcoal", "points": [[150, 100], [350, 140]], "width": 40},
    ]  # fmt: skip
    for stroke in strokes:
        studio.add_stroke("undo", stroke)
    opened = studio.open("undo")
    assert len(replays) == 1 and len(opened.patches) == 5  # opening replayed the empty log
    replays.clear()
    off = {"tool": "brush", "library": "charcoal", "points": [[1000, 1000], [1200, 1100]]}
    with pytest.raises(painting_module.PaintingError, match="off the 900×700 canvas"):
        studio.add_stroke("undo", off)  # refused before anything is laid: nothing to put back
    assert len(opened.patches) == 5 and len(opened.painting.strokes) == len(strokes)

    def replayed() -> painting_module.Canvas:
        return painting_module.replay(opened.painting, opened.painter.libraries)

    def same(canvas) -> bool:
        return all(np.array_equal(getattr(opened.canvas, k), getattr(canvas, k)) for k in LAYERS)

    sizes = []
    for k in range(len(strokes)):
        _, (x0, y0, x1, y1) = studio.undo("undo")
        assert same(replayed()), f"undo {k + 1}"
        sizes.append((x1 - x0) * (y1 - y0))
    print(f"\nundo windows (px): {sizes}; replays: {len(replays)}")
    assert len(replays) == 1  # the sixth undo, past the five kept
    assert max(sizes[:5]) < 0.25 * 900 * 700 and sizes[5] == 900 * 700
    for _ in strokes:
        studio.redo("undo")
    assert same(replayed()) and len(opened.painting.strokes) == len(strokes)
    studio.undo("undo")
    assert same(replayed()) and len(replays) == 1
    monkeypatch.setattr(store, "UNDO_BYTES", 1)  # the last stroke's patch only
    studio.add_stroke("undo", strokes[0])
    assert len(opened.patches) == 1
    studio.undo("undo")
    assert same(replayed()) and len(replays) == 1


def _refine(url: str, name: str, refinement: dict) -> httpx.Response:
    return httpx.post(
        f"{url}/api/paintings/{name}/refine", json={"refinement": refinement}, timeout=120
    )


def test_refining_a_decorative_stroke_changes_it_inside_the_scribble_only(
    browser, studio, libraries, tmp_path
):
    """§4.5.5 in the studio: an *add* scribble beside a vine's stem gains ink under it and
    leaves every pixel farther than the synthesis reaches exactly as it was; undo takes the
    refinement back bit for bit, redo lays it again, `render --painting` replays it; a
    shape stroke cannot be refined (422, nothing changed); an *Ink −* scribble drawn on the
    page across the stem takes the ink under it away, nothing beyond its reach."""
    from scipy import ndimage

    from pipeline.runtime.deco import scribble_mask

    url = studio.url
    _create(url, "deco", 900, 400)
    vine = {"tool": "brush", "library": "vine", "points": _wave(100, 200), "width": 60}
    assert _post(url, "deco", {**vine, "color": "#2e6b34"}).status_code == 200
    before = _canvas(url, "deco")

    def reach(points, width) -> tuple[np.ndarray, np.ndarray]:
        """A scribble's pixels, and those farther from it than the synthesis reaches."""
        mask = scribble_mask(np.asarray(points, float), width, (0, 0), (400, 900))
        return mask, ndimage.distance_transform_edt(~mask) > 24

    def beside_the_stem(x: float) -> dict:
        return {"mode": "add", "points": [[x, 142], [x + 30, 138], [x + 60, 140]], "width": 30}

    # Where the painted vine left the most paper beside its stem (its leaves fall where
    # the library's exemplars put them), of a few places along it.
    add = min(
        (beside_the_stem(x) for x in range(360, 561, 20)),
        key=lambda s: _ink(before)[reach(s["points"], 30)[0]].mean(),
    )
    response = _refine(url, "deco", add)
    assert response.status_code == 200, response.text
    after = _canvas(url, "deco")
    scribble, far = reach(add["points"], 30)
    inked = (_ink(before)[scribble].mean(), _ink(after)[scribble].mean())
    changed = _grey(before) != _grey(after)
    print(f"\nink under the add scribble {inked[0]:.2f} → {inked[1]:.2f}; pixels changed "
          f"{changed.sum()}, farther than 24 px from it {(changed & far).sum()}")  # fmt: skip
    assert inked[1] > inked[0] + 0.3 and not (changed & far).any()
    assert httpx.post(f"{url}/api/paintings/deco/undo").status_code == 200
    assert _canvas(url, "deco") == before
    assert httpx.post(f"{url}/api/paintings/deco/redo").status_code == 200
    assert _canvas(url, "deco") == after
    out = tmp_path / "refined.png"
    painting = studio.paintings / "deco.json"
    result = run_pipeline("render", "--painting", painting, "--libraries", libraries, "--out", out)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes() == after

    line = {"tool": "brush", "library": "charcoal", "points": [[60, 40], [840, 50]], "width": 30}
    assert _post(url, "deco", line).status_code == 200
    saved, canvas = painting.read_bytes(), _canvas(url, "deco")
    refused = _refine(url, "deco", add)
    assert refused.status_code == 422 and "cannot be refined" in refused.json()["error"]
    assert painting.read_bytes() == saved and _canvas(url, "deco") == canvas
    # Undo peels the line, then the vine's refinement, not the vine; redo lays both again.
    for action, expected in (("undo", after), ("undo", before), ("redo", after)):
        assert httpx.post(f"{url}/api/paintings/deco/{action}").status_code == 200
        assert _canvas(url, "deco") == expected, action
    assert httpx.post(f"{url}/api/paintings/deco/redo").status_code == 200
    strokes = json.loads(painting.read_text())["strokes"]
    assert strokes == json.loads(saved)["strokes"] and _canvas(url, "deco") == canvas

    page, errors = _open(browser, url)
    _painted(page, 2)
    page.click("#undo")  # the charcoal line off: the vine is the last stroke again
    _painted(page, 1)
    page.check("input[value=refine-erase]")
    page.fill("#width", "20")
    scrawl = [(660 + 6 * i, 205.0 + 3 * (i % 2)) for i in range(12)]
    _draw(page, scrawl, [0.5] * len(scrawl), "mouse")
    page.wait_for_function("() => document.body.dataset.refined === '1'", timeout=60000)
    page.wait_for_function("() => document.body.dataset.pending === '0'")
    refinements = json.loads(painting.read_text())["strokes"][-1]["refine"]
    assert [r["mode"] for r in refinements] == ["add", "erase"] and refinements[1]["width"] == 20
    scrawled, far = reach(refinements[1]["points"], 20)
    now = _canvas(url, "deco")
    erased = _grey(now) != _grey(after)
    inked = (_ink(after)[scrawled].mean(), _ink(now)[scrawled].mean())
    print(f"ink under the Ink − scribble {inked[0]:.2f} → {inked[1]:.2f}; pixels changed "
          f"{erased.sum()}, farther than 24 px {(erased & far).sum()}")  # fmt: skip
    assert inked[0] > 0.5 and inked[1] < 0.1 * inked[0] and not (erased & far).any()
    page.screenshot(path=str(SHOTS / "studio-refine.png"))
    assert errors == []


def test_bad_input_leaves_the_painting_as_it_was(studio, libraries, tmp_path):
    """A malformed stroke, a 10 MB path, a library that is not released, a tampered
    library: a clear error, and the painting file and canvas unchanged."""
    url = studio.url
    _create(url, "kept", 400, 300)
    good = {"tool": "brush", "library": "charcoal", "points": [[40, 150], [360, 150]], "width": 40}
    assert _post(url, "kept", good).status_code == 200
    file = studio.paintings / "kept.json"
    saved, canvas = file.read_bytes(), _canvas(url, "kept")
    bad = [
        ({**good, "points": [[40, 150], [float("nan"), 1]]}, 422),
        ({**good, "points": "a line"}, 422),
        ({**good, "tool": "spray"}, 422),
        ({**good, "library": "nosuch"}, 404),
        ({**good, "width": -3}, 422),
        ({**good, "points": [[0, 0]] * 600_000}, 413),  # ≈ 10 MB of JSON
    ]
    for stroke, status in bad:
        response = httpx.post(
            f"{url}/api/paintings/kept/strokes",
            content=json.dumps({"stroke": stroke}),
            headers={"Content-Type": "application/json"},
            timeout=60,
        )
        assert response.status_code == status, (stroke.get("tool"), response.text[:200])
        assert response.json()["error"]
    assert file.read_bytes() == saved and _canvas(url, "kept") == canvas

    # A painting naming a release that is not there, and one whose library was tampered.
    record = json.loads(saved)
    record["libraries"]["charcoal"]["version"] = "9.9.9"
    (studio.paintings / "moved.json").write_text(json.dumps(record))
    response = httpx.get(f"{url}/api/paintings/moved")
    assert response.status_code == 422 and "9.9.9 is not released" in response.json()["error"]
    out = tmp_path / "out.png"
    result = run_pipeline(
        "render", "--painting", studio.paintings / "moved.json", "--libraries", libraries,
        "--out", out,
    )  # fmt: skip
    assert result.returncode == 2 and not out.exists()
    assert result.stderr.startswith("error: ") and len(result.stderr.strip().splitlines()) == 1
    tampered = libraries / "vine" / "0.1.0"
    target = next(tampered.glob("exemplars/*.npz"))
    original = target.read_bytes()
    try:
        target.write_bytes(original[:-1] + bytes([original[-1] ^ 1]))
        record = json.loads(saved)
        manifest = json.loads((tampered / "library.json").read_text())
        record["libraries"]["vine"] = {
            "name": "vine", "version": "0.1.0",
            "manifest_sha256": manifest["manifest_sha256"],
        }  # fmt: skip
        (studio.paintings / "tampered.json").write_text(json.dumps(record))
        response = httpx.get(f"{url}/api/paintings/tampered")
        assert response.status_code == 422 and "tampered" in response.json()["error"]
    finally:
        target.write_bytes(original)
    assert file.read_bytes() == saved


def test_four_clients_painting_at_once_lose_and_repeat_nothing(studio, libraries, tmp_path):
    """4 clients × 6 strokes on one painting, every request sent twice (a retry): each
    stroke is laid exactly once, and the canvas is the log's replay."""
    url = studio.url
    _create(url, "shared", 800, 800)
    sent: list[str] = []
    failures: list[str] = []

    def client(c: int) -> None:
        for k in range(6):
            stroke = {
                "id": uuid.uuid4().hex, "tool": "brush", "library": "charcoal",
                "points": _wave(50, 60 + 120 * c + 15 * k, n=12, length=600), "width": 20,
            }  # fmt: skip
            for _ in range(2):
                response = _post(url, "shared", stroke)
                if response.status_code != 200:
                    failures.append(response.text)
            sent.append(stroke["id"])

    threads = [threading.Thread(target=client, args=(c,)) for c in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert failures == []
    record = json.loads((studio.paintings / "shared.json").read_text())
    ids = [s["id"] for s in record["strokes"]]
    assert sorted(ids) == sorted(sent) and len(set(ids)) == len(ids) == 24
    out = tmp_path / "shared.png"
    result = run_pipeline(
        "render", "--painting", studio.paintings / "shared.json", "--libraries", libraries,
        "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert out.read_bytes() == _canvas(url, "shared")


def test_real_or_synthetic_study_records_picks_and_reports_them(browser, studio):
    """§3.8's study: pairs of a real exemplar and a synthesised stroke along its spine;
    the page records the observer's picks, ``study report`` counts them."""
    page, errors = _open(browser, f"{studio.url}/study/?library=charcoal")
    page.fill("#observer", "kim")
    page.click("#start")
    for k in range(8):
        page.wait_for_function(
            f"() => document.body.dataset.trial && document.body.dataset.answered === '{k}'"
        )
        page.click("#left" if k % 2 else "#right")
    page.wait_for_function("() => document.body.dataset.answered === '8'")
    page.wait_for_function("() => document.body.dataset.trial")
    page.screenshot(path=str(SHOTS / "study.png"))
    record = json.loads((studio.study / "charcoal.json").read_text())
    answers = record["answers"]
    assert len(answers) == 8 and {a["observer"] for a in answers} == {"kim"}
    assert [a["pick"] for a in answers] == ["right", "left"] * 4
    assert all(a["correct"] == (a["pick"] == a["real"]) for a in answers)
    assert {a["version"] for a in answers} == {"0.1.0"}
    # The two pictures of a trial: one is the exemplar as captured, one painted.
    trial = httpx.post(f"{studio.url}/api/study/charcoal/trials", timeout=60).json()
    pictures = [httpx.get(f"{studio.url}{trial[side]}").content for side in ("left", "right")]
    assert pictures[0] != pictures[1] and all(p.startswith(b"\x89PNG") for p in pictures)
    first = httpx.post(
        f"{studio.url}/api/study/trials/{trial['id']}/answer",
        json={"pick": "up", "observer": "kim"},
    )
    assert first.status_code == 422
    once = httpx.post(
        f"{studio.url}/api/study/trials/{trial['id']}/answer",
        json={"pick": "left", "observer": "kim"},
    )
    again = httpx.post(
        f"{studio.url}/api/study/trials/{trial['id']}/answer",
        json={"pick": "left", "observer": "kim"},
    )
    assert once.status_code == 200 and again.status_code == 409
    result = run_pipeline("study", "report", "--study", studio.study, "--json")
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)
    assert sum(r["answers"] for r in rows) == 9 and {r["library"] for r in rows} == {"charcoal"}
    for r in rows:
        lo, hi = r["ci95"]
        assert lo <= r["share"] <= hi and r["correct"] == round(r["share"] * r["answers"])
    print("\n" + run_pipeline("study", "report", "--study", studio.study).stdout)
    assert errors == []
