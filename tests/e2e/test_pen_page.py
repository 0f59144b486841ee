"""The pen page (HelpingHand capture, §2.3) in real headless Chromium against the real
annotation server on loopback: pen input with pose injected through the DevTools protocol."""

from __future__ import annotations

import json

import httpx
import numpy as np
import pytest

from pipeline.formats.pen import parse_recording
from tests.conftest import ServerProcess
from tests.e2e.test_annotation_ui import ARGS, CHROMIUM, SHOTS
from tests.e2e.test_studio import _open

pytestmark = pytest.mark.e2e


@pytest.fixture
def served(tmp_path):
    # No mask folder: an artist may record pen pages before anything is built.
    server = ServerProcess(tmp_path / "masks", tmp_path / "annotations", "--pen", tmp_path / "pen")
    yield server, tmp_path / "pen"
    server.stop()


def _inject(page, points, pointer: str, poses=None) -> None:
    """One stroke as a device gives it (Input.dispatchMouseEvent): press, moves, release."""
    cdp = page.context.new_cdp_session(page)
    inside = "e => { const r = e.getBoundingClientRect(); return [r.left + e.clientLeft, r.top + e.clientTop]; }"  # noqa: E501
    left, top = page.eval_on_selector("#surface", inside)
    kinds = ["mousePressed"] + ["mouseMoved"] * (len(points) - 1) + ["mouseReleased"]
    for k, kind in enumerate(kinds):
        x, y = points[min(k, len(points) - 1)]
        event = {
            "type": kind, "x": left + x, "y": top + y, "button": "left",
            "buttons": 0 if kind == "mouseReleased" else 1, "clickCount": 1,
            "pointerType": pointer,
        }  # fmt: skip
        if poses is not None:
            event.update(poses[min(k, len(points) - 1)])
        cdp.send("Input.dispatchMouseEvent", event)
    cdp.detach()


def test_pen_samples_are_saved_with_their_pose_mouse_without(served):
    if not CHROMIUM.is_file():
        pytest.fail("/usr/bin/chromium is missing: ./run test installs Debian's chromium")
    from playwright.sync_api import sync_playwright

    server, pen_root = served
    n = 40
    t = np.linspace(0, 1, n)
    pen_points = np.stack([100 + 600 * t, 200 + 80 * np.sin(2 * np.pi * t)], axis=1).round()
    poses = [
        {"force": round(0.1 + 0.85 * v, 4), "tiltX": int(-40 + 60 * v), "tiltY": int(30 - 20 * v),
         "twist": int(10 + 300 * v)}
        for v in t
    ]  # fmt: skip
    mouse_points = np.stack([100 + 500 * t, 450 + 0 * t], axis=1).round()
    SHOTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        page, errors = _open(browser, f"{server.url}/pen/?artist=kim&page=quiz")
        _inject(page, pen_points, "pen", poses)
        _inject(page, mouse_points, "mouse")
        _inject(page, mouse_points[::-1] + np.array([0, 100]), "mouse")
        page.wait_for_function("() => document.body.dataset.strokes === '3'")
        page.click("#undo")
        page.wait_for_function("() => document.body.dataset.strokes === '2'")
        page.click("#save")
        page.wait_for_function("() => document.body.dataset.saved === '1'")
        page.screenshot(path=str(SHOTS / "pen_page.png"))
        file = pen_root / "kim" / "quiz.json"
        saved = parse_recording(json.loads(file.read_text()), str(file))
        assert saved.revision == 1 and saved.source == "browser" and len(saved.strokes) == 2
        pen, mouse = saved.strokes
        # Every injected sample, with its pose; canvas px = page px (the canvas is not scaled).
        assert pen.pointer_type == "pen" and len(pen.x) == n
        assert np.abs(np.stack([pen.x, pen.y], 1) - pen_points).max() < 1e-6
        forces = np.array([q["force"] for q in poses])
        assert np.abs(pen.pose["pressure"] - forces).max() < 1e-3
        for key, field in (("tilt_x", "tiltX"), ("tilt_y", "tiltY"), ("twist", "twist")):
            assert np.abs(pen.pose[key] - [q[field] for q in poses]).max() < 1e-6, key
        assert np.all(np.diff(pen.t) >= 0)
        assert mouse.pointer_type == "mouse" and len(mouse.x) == n
        assert all(mouse.pose[k] is None for k in mouse.pose)  # no invented pose
        print(
            f"\npen stroke: {len(pen.x)} samples saved of {n} injected; pressure "
            f"{pen.pose['pressure'].min():.2f}-{pen.pose['pressure'].max():.2f}, tilt_x "
            f"{pen.pose['tilt_x'].min():.0f}-{pen.pose['tilt_x'].max():.0f}°"
        )
        # Someone else saves revision 2; this page's save (based on 1) is refused.
        other = {**saved.to_json(), "strokes": saved.to_json()["strokes"][:1]}
        stale = httpx.put(f"{server.url}/api/pen/kim/quiz", json={**other, "revision": 0})
        assert stale.status_code == 409 and stale.json()["current"]["revision"] == 1
        fresh = httpx.put(f"{server.url}/api/pen/kim/quiz", json={**other, "revision": 1})
        assert fresh.status_code == 200 and fresh.json()["revision"] == 2
        _inject(page, pen_points + np.array([0, 250]), "pen", poses)
        page.wait_for_function("() => document.body.dataset.strokes === '3'")
        page.click("#save")
        page.wait_for_function("() => document.body.dataset.conflict === '409'")
        assert "not saved" in page.inner_text("#status")
        on_disk = parse_recording(json.loads(file.read_text()), str(file))
        assert on_disk.revision == 2 and len(on_disk.strokes) == 1  # the other save stands
        # Bad bodies: another page's name, a mouse stroke with pressure, a path as a name.
        body = {**other, "revision": 2}
        assert httpx.put(f"{server.url}/api/pen/kim/other", json=body).status_code == 422
        bad = json.loads(json.dumps(body))
        bad["strokes"][0]["pointer_type"] = "mouse"
        assert httpx.put(f"{server.url}/api/pen/kim/quiz", json=bad).status_code == 422
        assert httpx.get(f"{server.url}/api/pen/kim/..%2Fx").status_code == 404
        assert not errors, errors
        browser.close()
