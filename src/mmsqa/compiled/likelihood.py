"""The likelihood of a target's centre over candidate centres (:func:`mmsqa.planes.targets._disc_centre`,
:func:`mmsqa.planes.targets._square_centre`), compiled: every point's term ``log_ndtr(margin / sigma)``
added to every candidate's sum, point after point, as the numpy steps add the rows of their
(points x candidates) arrays; the same numbers to the bit, without those arrays.

``log_ndtr`` is SciPy's own, called through the function pointer SciPy exports for Cython
(``scipy.special.cython_special``): the same C function the ufunc calls, so the same bits.

Most terms are those of points far from a candidate's edge, 1e-16 or less, and cannot change
the sum they are added to; they are not worked out. A term of ``x >= 8`` is at most
``1.01 phi(x) / x`` (Mills' ratio, ``ndtr(-x) < phi(x) / x``; the factor covers the rounding),
and below ``|sum| * 2**-54``, less than half the sum's unit in the last place, it leaves the sum
as it is (round to nearest; every term is at most 0, so the sum only grows in size, and a bound
worked out for an earlier, smaller sum holds for the later ones). For each candidate the
argument beyond which this holds is worked out as its sum grows; for a disc it is turned into
a squared distance, so that a far point costs two products and a comparison (with a margin of
1e-12 of the distance, far above the rounding of ``hypot``).
"""

from __future__ import annotations

import ctypes
import math
from functools import cache
from typing import Any

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from . import kernel

__all__ = ["log_ndtr_address", "disc_loglik", "square_loglik"]

#: the exported double-precision ``log_ndtr`` (Cython's name for the fused function's variant)
_EXPORT = "__pyx_fuse_1log_ndtr"
#: its C signature: ``double log_ndtr(double x, int skip_dispatch)``
_SIGNATURE = b"double (double, int __pyx_skip_dispatch)"
#: a term of a smaller argument may matter: ``ndtr(-8) = 6e-16``
_FAR = 8.0
_SQRT_2PI = math.sqrt(2.0 * math.pi)
#: 2**-54: a term below ``|sum| * 2**-54`` is below half the sum's unit in the last place
_HALF_ULP = 2.0**-54
#: sums smaller than this are never skipped past (their scaled size would be subnormal)
_TINY = 1e-280
#: the margins on the argument (relative and absolute) and on the distance (relative) that
#: cover the rounding of the bound and of the distance
_ARG_MARGIN = 1e-9
_DIST_MARGIN = 1e-12


@cache
def log_ndtr_address() -> int:
    """The address of SciPy's exported ``log_ndtr(double, int)``, checked to give the ufunc's
    numbers; 0 where it is not there or does not."""
    try:
        from scipy.special import cython_special, log_ndtr

        capsule = cython_special.__pyx_capi__[_EXPORT]
        # prototypes of its own: setting ``ctypes.pythonapi``'s would change them for everyone
        api = ctypes.pythonapi
        name = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(("PyCapsule_GetName", api))
        if name(capsule) != _SIGNATURE:
            return 0
        pointer = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object, ctypes.c_char_p)(
            ("PyCapsule_GetPointer", api)
        )
        address = int(pointer(capsule, _SIGNATURE) or 0)
    except (ImportError, AttributeError, KeyError, ValueError, TypeError):
        return 0
    if address == 0:
        return 0
    probe = np.array([-60.0, -21.0, -3.3, -1.0, -0.2, 0.0, 0.7, 5.9, 8.0, 12.5, 37.9, 41.0])
    if not np.array_equal(_each(address, probe).view(np.int64), log_ndtr(probe).view(np.int64)):
        return 0
    return address


def _log_ndtr_at(typingctx: Any, address: Any, x: Any) -> Any:
    """``log_ndtr(x)`` through the function at ``address`` (an integer: a pointer, passed in
    rather than baked in, keeps the kernels cacheable)."""
    sig = types.float64(types.intp, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType(), ir.IntType(32)])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(fn, [args[1], ir.Constant(ir.IntType(32), 0)])

    return sig, codegen


_call: Any = intrinsic(_log_ndtr_at)


@kernel
def _each(address: int, x: Any) -> Any:
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = _call(address, x[i])
    return out


@kernel
def _far_from(total: float) -> float:
    """The argument beyond which a term cannot change ``total``: above ``_FAR``, with
    ``1.01 exp(-x^2 / 2) / (_FAR sqrt(2 pi)) < |total| 2**-54`` (inf: none)."""
    a = abs(total)
    if a <= _TINY:
        return np.inf
    level = a * _HALF_ULP * _FAR * _SQRT_2PI / 1.01
    x = _FAR if level >= 1.0 else max(_FAR, math.sqrt(-2.0 * math.log(level)))
    return x * (1.0 + _ARG_MARGIN) + _ARG_MARGIN


@kernel
def disc_loglik(
    address: int, bright: Any, dark: Any, cells: Any, radius: float, sigma: float
) -> Any:
    """For every candidate centre ``cells`` (M, 2): the sum over the ``bright`` points (P, 2) of
    ``log_ndtr((radius - d) / sigma)`` and then over the ``dark`` ones of
    ``log_ndtr((d - radius) / sigma)``, ``d`` the point's distance from the candidate
    (``np.hypot``), the points in their order."""
    m = cells.shape[0]
    total = np.zeros(m)
    size = np.zeros(m)  # the sum's size when its far argument was worked out
    inner = np.full(m, -1.0)  # bright points closer than this (squared) are far inside
    outer = np.full(m, np.inf)  # dark points further than this (squared) are far outside
    for rows, sign in ((bright, 1.0), (dark, -1.0)):
        for p in range(rows.shape[0]):
            for j in range(m):
                dx, dy = rows[p, 0] - cells[j, 0], rows[p, 1] - cells[j, 1]
                d2 = dx * dx + dy * dy
                if (d2 < inner[j]) if sign > 0 else (d2 > outer[j]):
                    continue
                d = np.hypot(dx, dy)
                x = (radius - d) / sigma if sign > 0 else (d - radius) / sigma
                total[j] += _call(address, x)
                if abs(total[j]) >= 2.0 * size[j] and abs(total[j]) > _TINY:
                    size[j] = abs(total[j])
                    far = _far_from(total[j])
                    near = radius - sigma * far
                    inner[j] = (near * (1.0 - _DIST_MARGIN)) ** 2 if near > 0 else -1.0
                    outer[j] = ((radius + sigma * far) * (1.0 + _DIST_MARGIN)) ** 2
    return total


@kernel
def _margin(px: float, py: float, cx: float, cy: float, half: float, ca: float, sa: float) -> float:
    """How far inside a square of half side ``half`` turned by (cos, sin) ``ca``, ``sa`` centred
    at (cx, cy) the point (px, py) lies (negative outside), as ``control._square_margin``."""
    dx, dy = px - cx, py - cy
    a = dx * ca + dy * sa
    b = -dx * sa + dy * ca
    return half - max(abs(a), abs(b))


@kernel
def square_loglik(
    address: int,
    bright: Any,
    dark: Any,
    cells: Any,
    half: float,
    ca: float,
    sa: float,
    sigma: float,
) -> Any:
    """As :func:`disc_loglik` for a square of half side ``half`` turned by (cos, sin) ``ca``,
    ``sa``: ``log_ndtr(margin / sigma)`` of the bright points, ``log_ndtr(-margin / sigma)``
    of the dark ones."""
    m = cells.shape[0]
    total = np.zeros(m)
    size = np.zeros(m)
    far = np.full(m, np.inf)
    for rows, sign in ((bright, 1.0), (dark, -1.0)):
        for p in range(rows.shape[0]):
            for j in range(m):
                g = _margin(rows[p, 0], rows[p, 1], cells[j, 0], cells[j, 1], half, ca, sa)
                x = g / sigma if sign > 0 else -g / sigma
                if x > far[j]:
                    continue
                total[j] += _call(address, x)
                if abs(total[j]) >= 2.0 * size[j] and abs(total[j]) > _TINY:
                    size[j] = abs(total[j])
                    far[j] = _far_from(total[j])
    return total
