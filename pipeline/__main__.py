"""Entry point: ``python -m pipeline <command>``."""

import os
import sys

# Before numpy is imported: numpy asks for transparent huge pages on large arrays, and on a
# virtual machine (THP "madvise") first touching such memory is ~10x slower than with 4 KB
# pages; a simulated sheet took 15 s instead of 5 s. ./run exports the same.
os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")

from pipeline.cli import main

sys.exit(main())
