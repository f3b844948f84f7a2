"""Per-point loops compiled with numba, where numpy's one-array-at-a-time steps cost more than
the arithmetic (each step a pass over memory and a temporary array).

The rule every kernel here keeps: the same floating-point operations, in the same order, as the
numpy expressions it replaces, so that the numbers are the same to the bit (numba neither
reorders nor fuses operations unless asked: no ``fastmath``, hence no fused multiply-add; the
transcendental functions are the C library's, as numpy's are here). Where numpy's number comes
from BLAS, which sums in an order of its own, the kernel's docstring says what may differ (the
robust plane tries' distances, in the last bit; apply's shift, ``trajectory.plain_shift``, its
3 x 3 products summed in the order of the axes; the local frame's polynomial, ``polynomial``, its
twenty terms in four partial sums; a patch's sums, ``regions.finish_regions``, point by point; a
plane's normal equations, ``normals``, over each point's nonzeros); so do the two kernels that compute another way
on purpose, the swath separation's (``eigen``: Jacobi rotations for LAPACK's eigen-solver;
``swath``: its dot products in the order of the axes), whose last bits differ; ``likelihood`` calls SciPy's own ``log_ndtr``, the function its ufunc
calls. The readable numpy forms of the loops that are more than one numpy expression live
beside the kernels, in :mod:`mmsqa.compiled.numpy_forms` (region growing and patch finishing,
the robust plane tries, the world-to-body vectors, the control's grid, the box pairs, the
swath separation's pairs, the simulator's ray cast); the tests hold each kernel to its numpy
form, to the bit where the rule holds. Compiled on first use into the package's ``__pycache__`` (``cache``:
once per machine, not per process; ``NUMBA_CACHE_DIR`` moves it), with numpy's arithmetic
errors (a division by zero gives inf or nan, as in numpy, instead of raising) and without the
GIL (threads may run them side by side). numba's cache knows a kernel by its own file only, and
a kernel that calls another module's (``normals`` and ``overlap`` call ``regions``' plane
kernels) carries the callee's code in its own: so a kernel's cached code here is keyed to the
sources of every module in this folder too (:func:`stamp_directory`), and a change to any of
them compiles every kernel of the folder anew.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numba
from numba.core import caching

__all__ = ["kernel", "load_runtime", "check_rows", "stamp_directory"]

F = TypeVar("F", bound=Callable[..., Any])


#: folders whose kernels' cache entries are keyed to the hash of all their modules' sources
_STAMPS: dict[Path, str] = {}


def stamp_directory(folder: str | Path) -> None:
    """Key the cached code of every kernel in ``folder``'s modules to the sources of all of
    them (this package's own folder is keyed so from its import on)."""
    folder = Path(folder).resolve()
    digest = hashlib.sha256()
    for source in sorted(folder.glob("*.py")):
        digest.update(source.name.encode() + b"\0" + source.read_bytes())
    _STAMPS[folder] = digest.hexdigest()


def _stamped(base: type) -> type:
    """numba's cache locator ``base``, its source stamp joined with the folder's hash."""

    class Stamped(base):
        def get_source_stamp(self) -> object:
            return (super().get_source_stamp(), _STAMPS[Path(self._py_file).resolve().parent])

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if Path(py_file).resolve().parent not in _STAMPS:
                return None
            return super().from_function(py_func, py_file)

    Stamped.__name__ = f"Stamped{base.__name__}"
    return Stamped


def _install_locators() -> None:
    """Ahead of numba's own locators (its cache directory, or ``__pycache__`` beside the file),
    the same two with the folder's hash in their stamp."""
    impl = vars(caching).get("CacheImpl") or vars(caching)["_CacheImpl"]  # older numba: _CacheImpl
    names = ("UserProvidedCacheLocator", "InTreeCacheLocator")
    bases = [getattr(caching, n, None) or getattr(caching, f"_{n}") for n in names]
    if not any(getattr(c, "__name__", "").startswith("Stamped") for c in impl._locator_classes):
        impl._locator_classes[:0] = [_stamped(b) for b in bases]


_install_locators()
stamp_directory(Path(__file__).parent)


def kernel(fn: F) -> F:
    """``fn`` compiled as this package's kernels are (module docstring)."""
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)  # type: ignore[return-value]


def check_rows(n: int, **arrays: Any) -> None:
    """Before a kernel that walks ``n`` points through several arrays: each has ``n`` rows.
    numba checks no bounds (``NUMBA_BOUNDSCHECK=1`` makes it, as CI's second run does), so an
    array one row short would be read past its end, silently."""
    for name, a in arrays.items():
        if len(a) != n:
            raise ValueError(f"{name} has {len(a)} rows for {n} points")


@kernel
def _first(x: float) -> float:
    return x


def load_runtime() -> None:
    """Set numba's code generator up in this process: the first kernel a process loads (from
    the cache) costs a third of a second, each one after it a few milliseconds. A process that
    forks workers does it once for all of them (:mod:`mmsqa.runtime.parallel`)."""
    _first(0.0)
