"""What numba does not check, checked: array bounds (CI runs the kernels' tests a second time
with ``NUMBA_BOUNDSCHECK=1`` and a fresh ``NUMBA_CACHE_DIR``, since the cache's key leaves the
flag out: an unchecked kernel would load silently; the flag then turns an index out of range
into an IndexError), and a cached kernel whose callee in another module changed."""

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


_CALLEE = "from mmsqa.compiled import kernel\n\n\n@kernel\ndef f(x):\n    return x + {step}\n"
_CALLER = (
    "from mmsqa.compiled import kernel\n\nfrom .callee import f\n\n\n"
    "@kernel\ndef g(x):\n    return 2.0 * f(x)\n"
)
_CALL = """
import sys
sys.path.insert(0, sys.argv[1])
import mmsqa.compiled as compiled
if sys.argv[2] == "stamped":
    compiled.stamp_directory(sys.argv[1] + "/pkg")
from pkg.caller import g
print(g(1.0))
"""


def _call(root, how):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(root / "cache"))
    done = subprocess.run(
        [sys.executable, "-c", _CALL, str(root), how],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return float(done.stdout)


def test_a_kernel_whose_callee_changed_is_compiled_anew(tmp_path):
    """numba's cache knows a kernel by its own file: a caller keeps the code of a callee in
    another module after the callee changed, silently. Keyed to the folder's sources
    (mmsqa.compiled.stamp_directory, as the package's own folder is), the caller follows."""
    for how in ("plain", "stamped"):
        root = tmp_path / how
        (root / "pkg").mkdir(parents=True)
        (root / "pkg" / "__init__.py").write_text("")
        (root / "pkg" / "caller.py").write_text(_CALLER)
        (root / "pkg" / "callee.py").write_text(_CALLEE.format(step="1.0"))
        assert _call(root, how) == 4.0
        (root / "pkg" / "callee.py").write_text(_CALLEE.format(step="2.0"))
        want = 4.0 if how == "plain" else 6.0  # plain: the stale caller numba's cache keeps
        assert _call(root, how) == want, how
