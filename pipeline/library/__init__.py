"""Read a released exemplar library: ``pipeline.library.load(path) -> Library``.

The reader is what the runtime embeds, so it imports only the standard library and numpy
(no OpenCV, rawpy, OpenImageIO, pycolmap, scikit-image or DVC; a test checks it). It
refuses a library whose ``library.json`` has another schema version, and checks the sha256
of every payload file listed there (and that no listed file is missing) before anything is
used; arrays are then read lazily, per exemplar, on first access.
"""

from pipeline.library.reader import (
    SCHEMA_VERSION,
    Exemplar,
    Library,
    LibraryError,
    Samples,
    latest_release,
    load,
)

__all__ = [
    "SCHEMA_VERSION",
    "Exemplar",
    "Library",
    "LibraryError",
    "Samples",
    "latest_release",
    "load",
]
