"""The annotation UI proposes the spine the vectorize stage would build for that library."""

from __future__ import annotations

import json

import cv2
import numpy as np

from pipeline.annotation.command import vectorize_values
from pipeline.annotation.spine_service import SpineService
from tests.vectorize.test_stage import _scroll_line


def _exemplar(folder, mask: np.ndarray) -> None:
    folder.mkdir(parents=True)
    cv2.imwrite(str(folder / "mask.png"), mask.astype(np.uint8) * 255)
    cv2.imwrite(str(folder / "alpha.png"), (mask * 65535).astype(np.uint16))
    cv2.imwrite(str(folder / "lightness.png"), np.where(mask, 13107, 65535).astype(np.uint16))
    (folder / "exemplar.json").write_text(json.dumps({"id": folder.name}))


def test_proposals_use_the_vectorize_values_of_the_exemplars_library(tmp_path):
    mask, junction = _scroll_line(curl=True)
    for library in ("scroll", "not_in_params"):
        _exemplar(tmp_path / library / "ex01", mask)
    service = SpineService(vectorize_values)
    assert service.params(tmp_path / "scroll" / "ex01")["curl_radius"] == 8
    assert service.params(tmp_path / "not_in_params" / "ex01")["curl_radius"] == 0
    gaps = {}
    for library in ("scroll", "not_in_params"):
        proposal = service.propose(tmp_path / library / "ex01", None)
        ends = np.array([proposal["start"], proposal["end"]])
        gaps[library] = float(np.linalg.norm(ends - junction, axis=1).min())
    print(f"\nproposed spine end from the spiral's start: {gaps}")
    assert gaps["scroll"] < 10.0  # the library's curl_radius: the spine stops at the spiral
    assert gaps["not_in_params"] > 15.0  # the section's values: it runs on into it
