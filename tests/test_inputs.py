"""The content hash that lets a stage keep an unchanged exemplar covers inputs, params, code."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline import inputs
from pipeline.inputs import code_sha256, inputs_sha256


def test_the_hash_changes_with_inputs_params_and_code(tmp_path, monkeypatch):
    source = tmp_path / "mask.png"
    source.write_bytes(b"one")
    first = inputs_sha256([source], {"w_d": 40.0})
    assert inputs_sha256([source], {"w_d": 40.0}) == first
    assert inputs_sha256([source], {"w_d": 10.0}) != first
    source.write_bytes(b"two")
    assert inputs_sha256([source], {"w_d": 40.0}) != first
    source.write_bytes(b"one")
    monkeypatch.setattr(inputs, "code_sha256", lambda: "another version of the code")
    assert inputs_sha256([source], {"w_d": 40.0}) != first


def test_the_code_hash_follows_the_package_source(tmp_path, monkeypatch):
    package = Path(inputs.__file__).parent
    copy = tmp_path / "pipeline"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__", "data"))
    monkeypatch.setattr(inputs, "__file__", str(copy / "inputs.py"))
    same = code_sha256.__wrapped__()
    assert same == code_sha256()  # the copy holds the same source
    (copy / "geometry.py").write_text((copy / "geometry.py").read_text() + "\n# an edit\n")
    assert code_sha256.__wrapped__() != same


def test_stage_inputs_skip_temporaries_and_refuse_an_empty_folder(tmp_path):
    """A folder's inputs never include dot-files (a killed writer's ``.stem.tmpPID-TID.exr``
    made every later ``mask`` fail), and a folder with none is one clear error."""
    from pipeline.errors import InputError
    from pipeline.inputs import expand_inputs

    (tmp_path / "a.exr").write_bytes(b"")
    (tmp_path / ".a.tmp123-456.exr").write_bytes(b"")
    assert expand_inputs([str(tmp_path)], ".exr") == [tmp_path / "a.exr"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match=r"holds no \.exr files"):
        expand_inputs([str(empty)], ".exr")
