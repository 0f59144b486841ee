"""The painting file: what it holds is checked, written back unchanged, and a replay
refuses a release that is not the one painted with."""

from __future__ import annotations

import json

import pytest

from pipeline.runtime.painting import PaintingError, open_libraries, parse_painting

REF = {"name": "ink", "version": "0.1.0", "manifest_sha256": "a" * 64}
STROKE = {"tool": "brush", "library": "ink", "points": [[10, 10], [200, 120]], "width": 20}


def _painting(**changes) -> dict:
    return {
        "schema": 1,
        "canvas": [400, 300],
        "libraries": {"ink": REF},
        "strokes": [STROKE],
    } | changes


def test_a_painting_is_written_back_as_it_was_read():
    obj = _painting(
        strokes=[
            {**STROKE, "pressure": [0.2, 0.9], "pointer": "pen", "id": "s-1",
             "tilt_x": [-20, -21.5], "tilt_y": [30, 31], "twist": [10, 12]},
            {**STROKE, "opacity": 0.35, "tilt_widens": True}, {**STROKE, "opacity": 1,
             "tilt_widens": False},
        ]
    )  # fmt: skip
    painting = parse_painting(obj, "p.json")
    again = parse_painting(json.loads(json.dumps(painting.to_json())), "again")
    assert again.to_json() == painting.to_json()
    assert painting.to_json()["strokes"][0]["pressure"] == [0.2, 0.9]
    assert painting.to_json()["strokes"][0]["tilt_x"] == [-20, -21.5]
    compact = json.dumps(painting.to_json(), sort_keys=True, separators=(",", ":"))
    assert painting.dumps() == compact and painting.dumps() == compact  # cached: the same
    painting.strokes.pop()
    painting.revision += 1
    assert painting.dumps() == json.dumps(painting.to_json(), sort_keys=True, separators=(",", ":"))
    painting = parse_painting(obj, "p.json")
    written = painting.to_json()["strokes"]
    assert written[1]["opacity"] == 0.35 and "opacity" not in written[0] | written[2]
    assert written[1]["tilt_widens"] is True and "tilt_widens" not in written[0] | written[2]


@pytest.mark.parametrize(
    ("change", "said"),
    [
        ({"schema": 2}, "not a painting"),
        ({"canvas": [0, 300]}, "canvas must be"),
        ({"canvas": [400.5, 300]}, "canvas must be"),
        ({"paper": "#12345"}, "paper"),
        ({"libraries": {"ink": {**REF, "version": "1.0"}}}, "library 'ink' must be"),
        ({"libraries": {"x": REF}}, "library 'x' must be"),
        ({"strokes": [{**STROKE, "tool": ["brush"]}]}, "tool must be one of"),
        ({"strokes": [{**STROKE, "library": "other"}]}, "library must name one of"),
        ({"strokes": [{**STROKE, "tool": "glaze"}]}, "pigment must name one of"),
        ({"strokes": [{**STROKE, "points": [[1, 1]]}]}, "at least two distinct points"),
        ({"strokes": [{**STROKE, "pressure": [0.5, 1.5]}]}, "pressure values"),
        ({"strokes": [{**STROKE, "color": ["lab", float("nan"), 0, 0]}]}, "CIELAB needs"),
        ({"strokes": [{**STROKE, "tool": "smudge", "width": None}]}, "smudge needs a width"),
        ({"strokes": [{**STROKE, "id": "../x"}]}, "id must be"),
        ({"strokes": [{**STROKE, "hand": "nobody"}]}, "hand must name one of"),
        ({"strokes": [{**STROKE, "tilt_x": [0, 10]}]}, "tilt_x must be a pen stroke's"),
        ({"strokes": [{**STROKE, "pointer": "pen", "twist": [0, 400]}]}, "twist must be"),
        ({"strokes": [{**STROKE, "pointer": "pen", "tilt_y": [0]}]}, "tilt_y must be"),
        ({"strokes": [{**STROKE, "hand": "ink", "pressure": [0.2, 0.4]}]}, "not both"),
        ({"strokes": [{**STROKE, "opacity": 0}]}, "opacity must be"),
        ({"strokes": [{**STROKE, "opacity": "0.5"}]}, "opacity must be"),
        ({"strokes": [{**STROKE, "opacity": True}]}, "opacity must be"),
        ({"strokes": [{**STROKE, "tilt_widens": "yes"}]}, "tilt_widens must be"),
    ],
)
def test_what_a_painting_may_not_hold_is_named(change, said):
    with pytest.raises(PaintingError, match=r"^p\.json") as caught:
        parse_painting(_painting(**change), "p.json")
    assert said in str(caught.value)


def test_a_release_that_is_not_there_is_named(tmp_path):
    painting = parse_painting(_painting(), "p.json")
    with pytest.raises(PaintingError, match=r"ink 0\.1\.0 is not released here"):
        open_libraries(painting, tmp_path)
