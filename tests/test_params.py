"""A library's own values for a stage's params (params.yaml: libraries.NAME.mask)."""

from __future__ import annotations

import pytest

from pipeline.errors import InputError
from pipeline.params import library_params

PARAMS = """
mask: {closing_mm: 0.5, max_hole_mm2: 4.0}
libraries:
  brush: {session: s, captures: c}
  ink: {session: s, captures: d, mask: {closing_mm: 0.1}}
  typo: {session: s, captures: e, mask: {closing: 0.1}}
  odd: {session: s, captures: f, mask: 3}
"""


def test_a_library_overrides_only_its_own_keys(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(PARAMS)
    assert library_params("mask", None, path) == {"closing_mm": 0.5, "max_hole_mm2": 4.0}
    assert library_params("mask", "brush", path) == {"closing_mm": 0.5, "max_hole_mm2": 4.0}
    assert library_params("mask", "ink", path) == {"closing_mm": 0.1, "max_hole_mm2": 4.0}


@pytest.mark.parametrize(
    ("library", "says"),
    [("typo", "sets closing, which"), ("odd", "not a mapping"), ("nobody", "no library")],
)
def test_a_bad_override_is_a_clear_error(tmp_path, library, says):
    path = tmp_path / "params.yaml"
    path.write_text(PARAMS)
    with pytest.raises(InputError, match=says) as caught:
        library_params("mask", library, path)
    assert str(caught.value).startswith("params.yaml: ")
