"""Entry point: ``python -m pipeline <command>``."""

import ctypes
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

# Freed large arrays stay in the heap for the next ones. Above glibc's mmap threshold
# (at most 32 MB by default) every large temporary is new memory from the kernel, zeroed
# one 4 KB page fault at a time, and a fault costs ~1.5 us on a virtual machine: the sample
# simulation spent 4.8 s of its 16 s in the kernel. The environment carries the values to
# the processes a stage starts (glibc reads them at start-up); mallopt sets this one.
# ./run exports the same.
MALLOC = {"MALLOC_MMAP_THRESHOLD_": (-3, 1 << 30), "MALLOC_TRIM_THRESHOLD_": (-1, 1 << 31)}
"""glibc's variable → its mallopt parameter (M_MMAP_THRESHOLD, M_TRIM_THRESHOLD) and our
value, bytes."""
for name, (_, value) in MALLOC.items():
    os.environ.setdefault(name, str(value))
try:
    libc = ctypes.CDLL("libc.so.6")
except OSError:  # not glibc: its allocator keeps its own defaults
    libc = None
if libc is not None:
    for name, (parameter, _) in MALLOC.items():
        if os.environ[name].isdigit():
            libc.mallopt(parameter, int(os.environ[name]))

from pipeline.cli import main  # noqa: E402 (after the environment above is set)

sys.exit(main())
