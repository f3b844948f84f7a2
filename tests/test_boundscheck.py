"""numba checks no array bounds: an index out of range reads or writes another array's memory,
silently. CI runs the kernels' tests a second time with ``NUMBA_BOUNDSCHECK=1`` (and a fresh
``NUMBA_CACHE_DIR``: the cache's key leaves the flag out, so a cached unchecked kernel would
load silently); this shows that the flag then turns such an index into an IndexError."""

from __future__ import annotations

import os
import subprocess
import sys

_OUT_OF_RANGE = """
import numpy as np
from mmsqa.compiled.cells import binned_sums
inv = np.array([0, 1, 5], dtype=np.int64)  # cell 5 of a grid of 2
try:
    binned_sums(inv, 2, np.zeros((3, 3)), np.zeros(3))
except IndexError as exc:
    print("IndexError:", exc)
"""


def test_an_index_out_of_range_raises_with_bounds_checking_on(tmp_path):
    env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(tmp_path))
    done = subprocess.run(
        [sys.executable, "-c", _OUT_OF_RANGE], env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("IndexError: index is out of bounds"), done.stdout
