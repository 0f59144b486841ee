"""Fuzzing the readers of what users and strangers hand the pipeline (docs/errors.md).

:mod:`pipeline.fuzz.targets` holds one target per reader: seed inputs and a function that
feeds it one input and lets through only the reader's documented error. Anything else it
raises is a finding. ``python -m pipeline fuzz TARGET --seconds N`` runs a target under
atheris (coverage-guided); the suite runs the same targets under Hypothesis.
"""
