"""The examples in ``pipeline``'s docstrings run and say what they show."""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

PIPELINE = Path(__file__).resolve().parent.parent / "pipeline"
WITH_EXAMPLES = sorted(
    ".".join(p.relative_to(PIPELINE.parent).with_suffix("").parts).removesuffix(".__init__")
    for p in PIPELINE.rglob("*.py")
    if ">>>" in p.read_text()
)


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0, result
