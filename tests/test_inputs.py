"""The content hash that lets a stage keep an unchanged exemplar covers inputs, params, code."""

from __future__ import annotations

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


def test_the_code_hash_reads_the_package_source():
    assert len(code_sha256()) == 64 and code_sha256() == code_sha256()
