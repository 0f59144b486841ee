"""The annotation UI in real headless Chromium (Debian's /usr/bin/chromium) via Playwright.

Against the real server on loopback, over simulated exemplars whose true spines are known.
Screenshots go to processed/ui-screenshots/.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.evaluation.spine_eval import spine_distance
from pipeline.formats.annotation import load_annotation
from tests.conftest import REPO, ServerProcess

# Runs in one test worker with the other users of its session fixture (./run test).
pytestmark = pytest.mark.xdist_group("matrix")

CHROMIUM = Path("/usr/bin/chromium")
SHOTS = REPO / "processed" / "ui-screenshots"
ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
IDLE = "() => window.ui && window.ui.idle"


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.is_file():
        pytest.fail("/usr/bin/chromium is missing: ./run test installs Debian's chromium")
    from playwright.sync_api import sync_playwright

    SHOTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()


@pytest.fixture
def served(annotation_data, tmp_path):
    annotations = tmp_path / "annotations"
    server = ServerProcess(annotation_data["masks"], annotations)
    yield server, annotations / "dry_brush", annotation_data
    server.stop()


def _page(browser, url: str):
    context = browser.new_context(viewport={"width": 1400, "height": 850})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("() => window.ui && window.ui.state.geometry && window.ui.idle")
    return page, errors


def _wait(page):
    page.wait_for_function(IDLE)


def _click_image(page, point) -> None:
    x, y = page.evaluate("p => window.ui.toPage(p)", [float(point[0]), float(point[1])])
    page.mouse.click(x, y)


def _current(page) -> dict:
    return page.evaluate("() => window.ui.state.annotation")


def test_annotate_by_end_points_drag_undo_redo_save_reload(browser, served):
    """Three exemplars by clicking their true ends; then a vertex drag, undo, redo, reload."""
    server, folder, data = served
    ids = sorted(data["truth"])
    page, errors = _page(browser, f"{server.url}/?library=dry_brush&annotator=kim")
    rows = []
    for k in range(3):
        exemplar_id = page.evaluate("() => window.ui.state.exemplar.id")
        assert exemplar_id == ids[k]
        truth = data["truth"][exemplar_id]
        size = np.array(page.evaluate("() => window.ui.state.exemplar.size_px")) - 1
        start, end = (np.clip(p, 0, size) for p in (truth[0], truth[-1]))
        _click_image(page, start)
        _click_image(page, end)
        _wait(page)
        state = page.evaluate("() => window.ui.state")
        assert not state["proposal"], "the clicked ends should replace the proposal"
        spine = np.array(state["geometry"]["spine"])
        mean, worst = spine_distance(spine, truth)
        clicked = np.array([state["annotation"]["start"], state["annotation"]["end"]])
        rows.append((exemplar_id, mean, worst, np.abs(clicked - [start, end]).max()))
        assert mean <= 3.0, (exemplar_id, mean)
        page.screenshot(path=SHOTS / f"endpoints-{k + 1}.png")
        page.keyboard.press("a")  # accept (saves)
        _wait(page)
        saved = load_annotation(folder / f"{exemplar_id}.json")
        assert saved.status == "accepted" and saved.annotator == "kim"
        assert np.allclose([saved.start, saved.end], clicked, atol=0.01)
        if k < 2:
            page.keyboard.press("n")
            page.wait_for_function(
                "id => window.ui.state.exemplar.id === id && window.ui.idle", arg=ids[k + 1]
            )
    print("\nclicked end points → spine vs truth (px):")
    for exemplar_id, mean, worst, click_error in rows:
        print(f"  {exemplar_id}: mean {mean:.2f}, max {worst:.2f} (click error {click_error:.2f})")

    # Drag one of the spine's vertices 20 screen px sideways.
    vertices = page.evaluate("() => window.ui.state.geometry.vertices")
    chosen = vertices[len(vertices) // 2]
    scale = page.evaluate("() => window.ui.view.scale")
    x, y = page.evaluate("p => window.ui.toPage(p)", chosen)
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 10, y + 6, steps=3)
    page.mouse.move(x + 20, y + 12, steps=3)
    page.mouse.up()
    _wait(page)
    dragged = _current(page)
    assert dragged["mode"] == "spine"
    moved = np.array(dragged["spine"][len(vertices) // 2])
    assert np.allclose(moved, np.array(chosen) + np.array([20, 12]) / scale, atol=0.6)
    page.screenshot(path=SHOTS / "vertex-dragged.png")
    page.keyboard.press("Control+z")
    _wait(page)
    undone = _current(page)
    assert undone["mode"] == "endpoints" and undone["spine"] is None
    page.keyboard.press("Control+Shift+z")
    _wait(page)
    assert _current(page)["spine"] == dragged["spine"]
    page.keyboard.press("Control+s")
    _wait(page)
    on_disk = load_annotation(folder / f"{ids[2]}.json")
    # Accepting saved revision 1; an autosave may land between the drag and Ctrl+S when a
    # step outlasts the 1.5 s autosave delay, so only "saved after the accept" is certain.
    assert on_disk.mode == "spine" and on_disk.revision >= 2
    assert np.allclose(on_disk.spine[len(vertices) // 2], moved)

    page.reload()
    page.wait_for_function("() => window.ui && window.ui.state.geometry && window.ui.idle")
    state = page.evaluate("() => window.ui.state")
    assert state["exemplar"]["id"] == ids[2]
    assert state["base"] == on_disk.revision and state["annotation"]["mode"] == "spine"
    assert np.allclose(state["annotation"]["spine"][len(vertices) // 2], moved)
    assert page.locator("#progress").text_content().startswith("3 of 16 done")
    assert page.locator("#state").text_content() == "done"
    page.screenshot(path=SHOTS / "after-reload.png")

    # The mask brush: one stroke of paint added where there is none, saved with the rest.
    page.keyboard.press("3")
    x0, y0 = page.evaluate("p => window.ui.toPage(p)", [2.0, 2.0])
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move(x0 + 60, y0, steps=8)
    page.mouse.up()
    page.keyboard.press("Control+s")
    _wait(page)
    on_disk = load_annotation(folder / f"{ids[2]}.json")
    assert [e.op for e in on_disk.mask_edits] == ["add"] and len(on_disk.mask_edits[0].points) > 2
    # The painted corner is a second piece: the proposal says so instead of guessing.
    assert "2 pieces" in page.locator("#spine-error").text_content()
    page.screenshot(path=SHOTS / "mask-brush.png")
    assert not errors, errors


def test_conflict_between_two_annotators(browser, served):
    """A stale save shows the conflict; reload takes theirs, keep saves mine over it."""
    server, folder, data = served
    exemplar_id = sorted(data["truth"])[5]
    hostile = '<img src=x onerror="window.__pwned=1">kim'
    url = f"{server.url}/?library=dry_brush&exemplar={exemplar_id}"
    page_a, errors_a = _page(browser, f"{url}&annotator={hostile}")
    page_b, errors_b = _page(browser, f"{url}&annotator=lee")

    page_a.keyboard.press("a")  # A accepts the proposal: revision 1
    _wait(page_a)
    assert load_annotation(folder / f"{exemplar_id}.json").annotator == hostile

    page_b.keyboard.press("r")  # B, still on revision 0, rejects
    page_b.wait_for_selector("#conflict:not([hidden])")
    _wait(page_b)
    text = page_b.locator("#conflict-text").text_content()
    assert hostile in text and "Revision 1" in text
    assert page_b.locator("#conflict-text img").count() == 0
    assert page_b.evaluate("() => window.__pwned === undefined")
    page_b.screenshot(path=SHOTS / "conflict.png")
    on_disk = load_annotation(folder / f"{exemplar_id}.json")
    assert on_disk.status == "accepted" and on_disk.revision == 1  # nothing overwritten

    page_b.click("#conflict-reload")
    _wait(page_b)
    assert (
        _current(page_b)["status"] == "accepted"
        and page_b.evaluate("() => window.ui.state.base") == 1
    )

    page_a.keyboard.press("f")  # A flags it: revision 2
    page_a.locator("#comment").fill("ends look off")
    page_a.keyboard.press("Control+s")
    _wait(page_a)
    page_b.keyboard.press("r")  # B is on revision 1 now: conflict again
    page_b.wait_for_selector("#conflict:not([hidden])")
    page_b.click("#conflict-keep")
    _wait(page_b)
    on_disk = load_annotation(folder / f"{exemplar_id}.json")
    assert (on_disk.status, on_disk.revision, on_disk.annotator) == ("rejected", 3, "lee")
    assert page_b.locator("#save-state").text_content() == "saved (revision 3)"
    assert not errors_a and not errors_b, errors_a + errors_b


def test_keyboard_only(browser, served):
    """Next, previous, accept, reject, flag, help and tools without the mouse."""
    server, folder, data = served
    ids = sorted(data["truth"])
    page, errors = _page(browser, f"{server.url}/?library=dry_brush&annotator=kb")
    keys = page.keyboard
    keys.press("n")
    page.wait_for_function("id => window.ui.state.exemplar.id === id && window.ui.idle", arg=ids[1])
    proposal = page.evaluate("() => window.ui.state.geometry")
    keys.press("a")
    _wait(page)
    keys.press("n")
    page.wait_for_function("id => window.ui.state.exemplar.id === id && window.ui.idle", arg=ids[2])
    keys.press("r")
    _wait(page)
    keys.press("n")
    page.wait_for_function("id => window.ui.state.exemplar.id === id && window.ui.idle", arg=ids[3])
    keys.press("f")
    page.keyboard.type("two strokes touch")
    keys.press("Escape")  # leave the comment box
    keys.press("Control+s")
    _wait(page)
    keys.press("?")
    assert page.locator("#help").is_visible()
    page.screenshot(path=SHOTS / "help.png")
    keys.press("Escape")
    assert not page.locator("#help").is_visible()
    keys.press("2")
    assert page.evaluate("() => window.ui.state.tool") == "spine"
    keys.press("i")
    assert page.evaluate("() => window.ui.state.overlays.ribs")
    keys.press("p")
    page.wait_for_function("id => window.ui.state.exemplar.id === id && window.ui.idle", arg=ids[2])

    accepted = load_annotation(folder / f"{ids[1]}.json")
    assert accepted.status == "accepted" and accepted.mode == "endpoints"
    assert np.allclose([accepted.start, accepted.end], [proposal["start"], proposal["end"]])
    assert load_annotation(folder / f"{ids[2]}.json").status == "rejected"
    flagged = load_annotation(folder / f"{ids[3]}.json")
    assert (flagged.status, flagged.comment) == ("flagged", "two strokes touch")
    progress = page.locator("#progress").text_content()
    assert progress == "2 of 16 done · 1 flagged", progress
    badges = page.eval_on_selector_all("#queue button", "bs => bs.map(b => b.dataset.state)")
    assert badges[1:4] == ["done", "rejected", "flagged"]
    page.screenshot(path=SHOTS / "keyboard.png")
    assert not errors, errors


def test_realbrush_rough_spine_insert_delete_foreground_autosave(browser, served):
    """A rough spine by clicks, a vertex inserted and one removed, the pair's foreground
    marked — saved by autosave alone."""
    server, folder, data = served
    exemplar_id = sorted(data["truth"])[7]
    page, errors = _page(browser, f"{server.url}/?library=dry_brush&exemplar={exemplar_id}")
    truth = data["truth"][exemplar_id]
    clicks = truth[np.linspace(0, len(truth) - 1, 4).round().astype(int)]
    page.keyboard.press("2")  # RealBrush
    for point in clicks:
        _click_image(page, point)
    _wait(page)
    state = page.evaluate("() => window.ui.state")
    assert state["annotation"]["mode"] == "spine" and len(state["annotation"]["spine"]) == 4
    assert state["geometry"]["solver"]["method"] == "hand_drawn"
    # Double-click the middle of the second segment: a vertex appears there.
    middle = (clicks[1] + clicks[2]) / 2
    x, y = page.evaluate("p => window.ui.toPage(p)", middle.tolist())
    page.mouse.dblclick(x, y)
    _wait(page)
    spine = _current(page)["spine"]
    assert len(spine) == 5 and np.allclose(spine[2], middle, atol=1.0)
    # Right-click the first vertex: it goes.
    x, y = page.evaluate("p => window.ui.toPage(p)", spine[0])
    page.mouse.click(x, y, button="right")
    _wait(page)
    assert len(_current(page)["spine"]) == 4
    page.keyboard.press("b")  # foreground: none -> a
    page.wait_for_timeout(2500)  # autosave after 1.5 s of quiet
    _wait(page)
    saved = load_annotation(folder / f"{exemplar_id}.json")
    assert saved.mode == "spine" and len(saved.spine) == 4 and saved.foreground == "a"
    assert np.allclose(saved.spine[1], middle, atol=1.0)
    page.screenshot(path=SHOTS / "realbrush.png")
    assert not errors, errors
