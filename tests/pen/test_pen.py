"""HelpingHand (§2): recordings, importers, the pen stage, pen libraries and ``Hand``,
measured against simulated artists whose pose is known by construction."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.atomic import dumps_json
from pipeline.formats.pen import RecordingError, parse_recording
from pipeline.library import LibraryError, load
from pipeline.library.pen_features import resample, shape_context_features, velocity_features
from pipeline.pen.importers import read_svc
from pipeline.pen.stage import run_pen_stage
from pipeline.pen.strokes import library_strokes, remove_positional
from pipeline.release.pen import assemble_pen_library
from pipeline.runtime.hand import Hand
from pipeline.simulate.pen import altitude_azimuth, draw_page, pen_artist
from tests.conftest import run_pipeline

SPACING = 2.0
STAGE = {"spacing_px": SPACING, "min_samples": 8, "positional": []}


@pytest.fixture(scope="module")
def pages() -> dict[str, dict]:
    artist = pen_artist("ada", 31, 0)
    return {page: draw_page(artist, page, 32 + k) for k, page in enumerate(("pangram", "drawing"))}


@pytest.fixture(scope="module")
def released(pages, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("pen")
    for page, recording in pages.items():
        (root / "ada").mkdir(exist_ok=True)
        (root / "ada" / f"{page}.json").write_text(dumps_json(recording))
    run_pen_stage(root / "ada", root / "stage", STAGE)
    return assemble_pen_library("pen_ada", "0.1.0", root / "stage", {"pen": STAGE}, root / "libs")


def _corrupt(recording: dict, change) -> dict:
    obj = json.loads(json.dumps(recording))
    change(obj)
    return obj


def test_a_recording_is_refused_where_it_breaks_the_format(pages):
    good = {**pages["pangram"], "strokes": pages["pangram"]["strokes"][:3]}
    assert len(parse_recording(good, "page.json").strokes) == 3
    breaks = {
        "schema": lambda o: o.update(schema=2),
        "artist": lambda o: o.update(artist="../etc"),
        "pointer_type": lambda o: o["strokes"][0].update(pointer_type="stylus"),
        "y has": lambda o: o["strokes"][0]["y"].pop(),
        "finite": lambda o: o["strokes"][0]["x"].__setitem__(0, float("nan")),
        "pressure must lie": lambda o: o["strokes"][0]["pressure"].__setitem__(0, 1.5),
        "t must not decrease": lambda o: o["strokes"][0]["t"].__setitem__(1, -5.0),
        "has no pressure": lambda o: o["strokes"][0].update(pointer_type="mouse"),
        "surface": lambda o: o.update(surface=[0, 10]),
    }
    for expected, change in breaks.items():
        with pytest.raises(RecordingError) as caught:
            parse_recording(_corrupt(good, change), "raw/pen/ada/page.json")
        assert "raw/pen/ada/page.json" in str(caught.value) and expected in str(caught.value)


def test_mouse_strokes_are_recorded_without_pose_and_left_out_of_a_library(pages):
    pen_stroke = pages["pangram"]["strokes"][0]
    mouse = {k: (None if k in ("pressure", "tilt_x", "tilt_y", "twist", "altitude", "azimuth")
                 else v) for k, v in pen_stroke.items()}  # fmt: skip
    mouse["pointer_type"] = "mouse"
    recording = parse_recording({**pages["pangram"], "strokes": [pen_stroke, mouse]}, "p.json")
    assert not recording.strokes[1].has_pose
    strokes = library_strokes([recording], SPACING)
    assert strokes.skipped["no_pose"] == 1 and len(strokes.offsets) == 2
    with pytest.raises(ValueError, match="no pen stroke with pose"):
        library_strokes([parse_recording({**pages["pangram"], "strokes": [mouse]}, "p.json")], 2)


def test_strokes_are_resampled_evenly_and_keep_the_recorded_pose(pages):
    recording = parse_recording(pages["pangram"], "p.json")
    strokes = library_strokes([recording], SPACING)
    stroke = recording.strokes[0]
    a, b = strokes.offsets[:2]
    positions, pressure = strokes.positions[a:b], strokes.pose[a:b, 0]
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    # Uniform in arc length along the recorded polyline: chords a hair shorter in turns.
    assert np.all(steps <= SPACING * 1.05) and np.median(steps) > SPACING * 0.99
    points = np.stack([stroke.x, stroke.y], axis=1)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    at = np.linspace(0, s[-1], len(positions))
    back = np.interp(s, at, pressure)  # the resampled pressure read at the recorded samples
    error = np.abs(back - stroke.pose["pressure"])
    print(f"\npressure after resampling: max error {error.max():.4f} (0-1 scale)")
    assert error.max() < 0.03


def test_the_positional_component_is_removed_by_the_quadratic_fit():
    rng = np.random.default_rng(1)
    positions = rng.uniform(0, 1000, (4000, 2))
    local = 10 * np.sin(np.linspace(0, 60, 4000))
    u = positions / 1000 - 0.5
    rotation = 120 + 40 * u[:, 0] ** 2 - 25 * u[:, 1] + 15 * u[:, 0] * u[:, 1] + local
    cleaned, coefficients = remove_positional(positions, rotation, np.array([1000.0, 1000.0]))
    r = np.corrcoef(cleaned, local)[0, 1]
    print(f"\nrotation range {np.ptp(rotation):.1f}° → {np.ptp(cleaned):.1f}°, r {r:.4f}")
    assert r > 0.999 and abs(cleaned.mean() - rotation.mean()) < 1e-9
    assert np.allclose(coefficients[[2, 3, 4]], [-25, 40, 15], atol=1.5)


def test_features_tell_directions_apart_and_not_places():
    t = np.linspace(0, 1, 120)
    stroke = np.stack([300 * t, 40 * np.sin(2 * np.pi * t)], axis=1)
    positions, _ = resample(stroke, SPACING)
    contexts = shape_context_features(positions, SPACING)
    reverse = shape_context_features(positions[::-1], SPACING)[::-1]
    half = (contexts.shape[1] - 2) // 2
    # Drawn backwards, history and future swap (and so do x⁻ and x⁺): the split matters.
    assert np.allclose(reverse[:, 2 : 2 + half], contexts[:, 2 + half :])
    assert np.allclose(reverse[:, [1, 0]], contexts[:, [0, 1]])
    assert np.abs(reverse - contexts).max() > 0.5
    velocity = velocity_features(positions, SPACING)
    assert velocity.shape == (len(positions), 32) and contexts.shape[1] == 62
    assert np.allclose(velocity_features(positions + np.array([500.0, -200.0]), SPACING), velocity)
    turned = positions @ np.array([[0.0, -1.0], [1.0, 0.0]])  # drawn downwards instead
    assert np.abs(velocity_features(turned, SPACING) - velocity).max() > 0.2


def _cyn(stroke: dict, surface: tuple[float, float]) -> str:
    tx, ty = np.tan(np.deg2rad(stroke["tilt_x"])), np.tan(np.deg2rad(stroke["tilt_y"]))
    cz = 1 / np.sqrt(1 + tx**2 + ty**2)
    rows = zip(
        stroke["t"], stroke["x"], stroke["y"], stroke["pressure"], stroke["twist"],
        tx * cz, ty * cz, strict=True,
    )  # fmt: skip
    return "".join(
        f"1 {t:.3f} {x / surface[0]:.7f} {y / surface[1]:.7f} {p:.6f} {w:.4f} {a:.7f} {b:.7f}\n"
        for t, x, y, p, w, a, b in rows
    )


def _svc(stroke: dict) -> str:
    altitude, azimuth = altitude_azimuth(np.array(stroke["tilt_x"]), np.array(stroke["tilt_y"]))
    lines = [f"{len(stroke['x'])}"]
    for k in range(len(stroke["x"])):
        lines.append(
            f"{round(stroke['x'][k] * 10)} {round((1000 - stroke['y'][k]) * 10)} "
            f"{round(stroke['t'][k])} 1 {np.rad2deg(azimuth[k]):.3f} "
            f"{np.rad2deg(altitude[k]):.3f} {round(stroke['pressure'][k] * 1023)}"
        )
    return "\n".join(lines) + "\n"


def test_cyn_and_svc_recordings_import_with_their_pose(pages, tmp_path):
    stroke = pages["pangram"]["strokes"][5]
    header = "# stroke time x y pressure rotation tiltX tiltY\n"
    (tmp_path / "quiz.cyn").write_text(header + _cyn(stroke, (1600.0, 1000.0)))
    (tmp_path / "quiz_tablet.svc").write_text(_svc(stroke))
    (tmp_path / "broken.svc").write_text("2\n1 2 3 1 40 50 300\n1 2 x 1 40 50 300\n")
    files = [tmp_path / n for n in ("quiz.cyn", "broken.svc", "quiz_tablet.svc")]
    result = run_pipeline(
        "pen", "import", *map(str, files), "--artist", "kim", "--surface", "1600", "1000",
        "--out", str(tmp_path / "raw"),
    )  # fmt: skip
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert result.returncode == 2 and len(errors) == 1 and "broken.svc:3" in errors[0]
    assert "Traceback" not in result.stderr and not (tmp_path / "raw/kim/broken.json").exists()
    c, v = (
        parse_recording(json.loads((tmp_path / f"raw/kim/{page}.json").read_text()), page).strokes[
            0
        ]
        for page in ("quiz", "quiz_tablet")
    )
    truth = {k: np.array(stroke[k]) for k in ("x", "y", "pressure", "tilt_x", "tilt_y", "twist")}
    assert np.abs(c.x - truth["x"]).max() < 0.01 and np.abs(c.y - truth["y"]).max() < 0.01
    assert np.abs(c.pose["pressure"] - truth["pressure"]).max() < 1e-5
    assert np.abs(c.pose["twist"] - truth["twist"]).max() < 1e-3
    for key in ("tilt_x", "tilt_y"):
        assert np.abs(c.pose[key] - truth[key]).max() < 1e-3, key
        assert np.abs(v.pose[key] - truth[key]).max() < 0.05, key
    assert np.abs(v.pose["pressure"] - truth["pressure"]).max() <= 0.5 / 1023 + 1e-9
    assert v.pose["twist"] is None  # an .svc records no rotation
    # .svc: tablet units (0.1 px each) to px, y flipped to point down.
    assert np.abs(np.diff(v.x) - np.diff(truth["x"])).max() < 0.11
    assert np.abs(np.diff(v.y) - np.diff(truth["y"])).max() < 0.11


@pytest.mark.parametrize("count", ["\x1f3", "\u0663", "\uff13"])
def test_an_svc_count_line_that_is_no_plain_number_is_refused_as_a_line(count):
    """Found by the fuzz target: a count line with a separator character or a non-ASCII
    digit is a line of the wrong format (its number named), never a ValueError."""
    samples = "1000 2000 0 1 40 50 300\n1010 2004 7 1 41 50 400\n1020 2010 14 0 41 50 0\n"
    with pytest.raises(RecordingError, match=r"page\.svc:1: "):
        read_svc(f"{count}\n{samples}", "page.svc", 0.1)
    strokes, _ = read_svc(f" 3\t\n{samples}", "page.svc", 0.1)
    assert len(strokes) == 1 and len(strokes[0]["x"]) == 2


def test_the_pen_stage_refuses_a_bad_page_whole(pages, tmp_path):
    folder = tmp_path / "rec"
    folder.mkdir()
    (folder / "a.json").write_text(dumps_json(pages["pangram"]))
    (folder / "b.json").write_text(dumps_json({**pages["drawing"], "schema": 9}))
    result = run_pipeline("pen", "strokes", str(folder), "--out", str(tmp_path / "out"))
    assert result.returncode == 2 and result.stderr.startswith("error: ")
    assert "b.json" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "out").exists()


def test_a_pen_release_reads_back_verified(released, tmp_path):
    library = load(released)
    strokes = library.pen_strokes()
    manifest = library.manifest["pen"]
    assert library.kind == "pen" and manifest["stroke_count"] == len(strokes.offsets) - 1
    assert set(strokes.features) == {"velocity", "shape_context"}
    assert manifest["stroke_count"] > 150
    copy = tmp_path / "copy"
    shutil.copytree(released, copy)
    data = bytearray((copy / "pen/strokes.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (copy / "pen/strokes.npz").write_bytes(bytes(data))
    with pytest.raises(LibraryError, match=r"strokes\.npz"):
        load(copy).pen_strokes()


def test_a_hand_gives_a_library_stroke_back_its_own_pose(released):
    hand = Hand(load(released))
    strokes = hand.strokes
    lengths = np.diff(strokes.offsets)
    for k in np.flatnonzero(lengths >= 80)[:5]:
        a, b = strokes.offsets[k], strokes.offsets[k + 1]
        pose = hand.sample_pose(strokes.positions[a:b], "optimal")
        for column in range(4):
            r = np.corrcoef(pose[:, column], strokes.pose[a:b, column])[0, 1]
            assert r > 0.95, (k, column, r)
    with pytest.raises(ValueError, match="points"):
        hand.pose(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="method"):
        hand.pose([[0, 0], [10, 0]], "best")


@pytest.mark.slow
def test_pose_follows_the_artist_and_stylisation_the_library():
    """§2.3.1 and §2.7.1 on the sample artists (python -m pipeline eval pen, fewer queries)."""
    from pipeline.evaluation.pen_eval import evaluate_pen, pen_report
    from pipeline.params import load_params

    result = evaluate_pen(load_params("sample_pen"), load_params("pen"), max_queries=15)
    print("\n" + pen_report(result))
    names = list(result["artists"])
    for name, artist in result["artists"].items():
        assert artist["library_similar_r"] > artist["library_random_r"] + 0.5, name
        row = [result["matrix"][name][b] for b in names if b != name]
        column = [result["matrix"][a][name] for a in names if a != name]
        assert result["matrix"][name][name] > max(row + column), name
    for pair, e in result["synthesis"].items():
        library = result["artists"][pair.split("<-")[0]]["library_similar_r"]
        optimal = e["synthesised_vs_library_r_optimal"]
        assert optimal >= 0.9 * library, pair
        assert optimal >= e["synthesised_vs_library_r_closest"], pair
        assert optimal >= e["synthesised_vs_library_r_average"] - 0.005, pair
        assert e["synthesised_vs_query_truth_r_optimal"] < optimal - 0.3, pair
        assert e["end_pressure_optimal"] < 0.15, pair
    for pair, e in result["stylisation"].items():
        assert e["anchor_max_px"] <= 1.0 + 1e-6, pair
        assert e["distance_output_to_library"] < e["distance_query_to_library"] / 3, pair
