"""The fuzz targets under Hypothesis, bounded in time: every reader refuses a mutated or
made-up input with its documented error only (pipeline/fuzz/targets.py; the long runs are
``python -m pipeline fuzz TARGET --seconds N``)."""

from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.fuzz.targets import TARGETS

EXAMPLES = {
    "annotation": 1200,
    "manifest": 1000,
    "path": 1200,
    "painting": 1200,
    "paints": 1500,
    "images": 800,
    "pen": 1000,
}
"""Inputs per target: about 25 s for all five on one core (the suite's budget is 60 s)."""

JSON_TARGETS = ("annotation", "manifest", "path", "painting")

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=12,
)


@st.composite
def mutated(draw, seeds: list[bytes]) -> bytes:
    """A seed with a few bytes flipped, inserted, deleted, or cut short."""
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, 6))):
        operation = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "splat"]))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if operation == "flip" and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif operation == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif operation == "delete" and data:
            del data[at : at + draw(st.integers(1, 16))]
        elif operation == "truncate":
            del data[at:]
        elif operation == "splat" and data:
            data[at : at + 4] = draw(st.sampled_from([b"\xff\xff\xff\xff", b"\x00" * 4, b"9e99"]))
    return bytes(data)


@st.composite
def edited_json(draw, seeds: list[bytes]) -> bytes:
    """A seed's JSON with one field (at any depth) replaced by an arbitrary JSON value."""
    value = json.loads(draw(st.sampled_from(seeds)))
    node = value
    while isinstance(node, dict | list) and node and draw(st.booleans()):
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        key = draw(st.sampled_from(keys))
        if not isinstance(node[key], dict | list) or draw(st.booleans()):
            node[key] = draw(json_values)
            break
        node = node[key]
    else:
        value = draw(json_values) if draw(st.booleans()) else value
    return json.dumps(value).encode()


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_a_reader_refuses_bad_input_with_its_own_error_only(name):
    target = TARGETS[name]
    seeds = target.seeds()
    for seed in seeds:
        target.run(seed)  # a valid input is read without any error
    inputs = mutated(seeds)
    if name in JSON_TARGETS:
        inputs = inputs | edited_json(seeds)

    @settings(
        max_examples=EXAMPLES[name],
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(inputs)
    def refused_cleanly(data: bytes) -> None:
        target.one_input(data)

    refused_cleanly()
    print(f"\n{name}: {EXAMPLES[name]} inputs, each refused with its own error or read")
