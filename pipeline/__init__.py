"""Exemplar library pipeline for data-driven painting."""

__version__ = "0.1.0"
