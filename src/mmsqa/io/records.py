"""Fixed-size binary records (SBET, SMRMSG): size checks with clear messages, then one read."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["read_records"]


def read_records(path: Path, dtype: np.dtype, kind: str, role: str) -> np.ndarray:
    """Read a headerless file of ``dtype`` records; ``kind`` names the format, ``role`` the file."""
    if not path.is_file():
        raise InputError(
            path, f"the {role} file does not exist", "Check the path in the project file"
        )
    size = path.stat().st_size
    if size == 0 or size % dtype.itemsize:
        raise InputError(
            path,
            f"file size {size} bytes is not a whole number of {dtype.itemsize}-byte {kind} records "
            f"({size // dtype.itemsize} records and {size % dtype.itemsize} bytes left over)",
            f"The file is truncated or not an {kind}; export it again from the GNSS/INS software",
        )
    rec = np.fromfile(path, dtype=dtype)
    t = rec["time"]
    if not np.isfinite(t).all() or t.min() < 0 or t.max() > 7 * 86400:
        raise InputError(
            path,
            "times are not GPS seconds of week (expected 0 to 604800 s)",
            f"The file is not an {kind}, or its byte order is not little-endian",
        )
    return rec
