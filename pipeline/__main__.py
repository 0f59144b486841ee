"""Entry point: ``python -m pipeline <command>``."""

import os
import sys

# Before numpy is imported: numpy asks for transparent huge pages on large arrays, and on a
# virtual machine (THP "madvise") first touching such memory is ~10x slower than with 4 KB
# pages; a simulated sheet took 15 s instead of 5 s. ./run exports the same.
os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
# One BLAS thread, always: stages use the cores through processes (pipeline/parallel.py),
# the numerics are many small solves that more threads than cores made 5x slower, and
# OpenBLAS's last bits depend on its thread count (a KM fit differed at 1e-10), so another
# count would change released bytes. ./run exports the same.
os.environ.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")

from pipeline.cli import main

sys.exit(main())
