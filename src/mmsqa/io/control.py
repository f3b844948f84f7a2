"""Surveyed control: a CSV file with a header line and the columns

``id, x, y, z, kind, role`` and optionally ``sigma_h, sigma_v`` [m] and, for targets,
``shape`` (``disc`` or ``square``) and ``size`` [m] (a disc's diameter, a square's side; empty:
the project's ``[planes] target_shape`` and ``target_size``),

or the common PNEZD layout (point, northing, easting, height, description; with a header line
such as ``P,N,E,Z,D`` or none), or any column order ``[control] columns`` names; kind and role
then follow from the description (:func:`read_control`). Comma or tab separated. In the project
CRS (its units), or in ``[control] crs`` (:mod:`mmsqa.project.mission` transforms it). ``kind`` is ``plane`` (a point surveyed on a planar surface) or
``target`` (the centre of a target); ``role`` is ``control`` (enters the adjustment) or ``check``
(an independent check point, never used in the adjustment).
"""

from __future__ import annotations

import csv
import io
import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from .atomic import atomic_write_text

log = logging.getLogger(__name__)

__all__ = ["ControlSet", "read_control", "write_control", "KINDS", "ROLES"]

KINDS = ("plane", "target")
SHAPES = ("disc", "square")
ROLES = ("control", "check")
REQUIRED = ("id", "x", "y", "z", "kind", "role")
OPTIONAL = ("sigma_h", "sigma_v", "shape", "size", "description")
DEFAULT_SIGMA_H = 0.01
DEFAULT_SIGMA_V = 0.01


@dataclass(frozen=True)
class ControlSet:
    """Control and check points; arrays are (N,) or (N, 3) in the project CRS units."""

    ids: tuple[str, ...]
    xyz: NDArray[np.float64]  #: (N, 3) in the CRS of the project (stored units)
    kind: NDArray[np.str_]  #: (N,) "plane" | "target"
    role: NDArray[np.str_]  #: (N,) "control" | "check"
    sigma_h: NDArray[np.float64]  #: (N,) horizontal survey sigma [m]
    sigma_v: NDArray[np.float64]  #: (N,) vertical survey sigma [m]
    source: Path | None = None
    #: (N,) a target's shape, "disc" or "square"; "" for the project's default (and for planes)
    shape: NDArray[np.str_] | None = None
    #: (N,) a target's size [m]: a disc's diameter, a square's side; NaN for the default
    size: NDArray[np.float64] | None = None

    def target_shape(self, i: int, default: str) -> str:
        return str(self.shape[i]) if self.shape is not None and self.shape[i] else default

    def target_size(self, i: int, default: float) -> float:
        return (
            float(self.size[i]) if self.size is not None and np.isfinite(self.size[i]) else default
        )

    def __len__(self) -> int:
        return len(self.ids)

    def counts(self) -> dict[str, int]:
        """Counts by kind and role, e.g. ``{"plane/control": 12, "target/check": 2}``."""
        out: dict[str, int] = {}
        for k, r in zip(self.kind, self.role, strict=True):
            out[f"{k}/{r}"] = out.get(f"{k}/{r}", 0) + 1
        return dict(sorted(out.items()))


#: header names other tools write, and the column each means
ALIASES = {
    "p": "id",
    "point": "id",
    "pt": "id",
    "name": "id",
    "n": "y",
    "northing": "y",
    "north": "y",
    "e": "x",
    "easting": "x",
    "east": "x",
    "h": "z",
    "height": "z",
    "elevation": "z",
    "elev": "z",
    "d": "description",
    "desc": "description",
    "code": "description",
}
PNEZD = ("id", "y", "x", "z", "description")


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _layout(path: Path, rows: list[list[str]], columns: tuple[str, ...]) -> tuple[list[str], int]:
    """The column names and the first data row: the ``columns`` given, a header line (its names
    or the common aliases: P, N, E, Z, D, northing, easting, height, ...), or PNEZD for a file
    without one."""
    first = [h.strip().lower() for h in rows[0]]
    looks_numeric = len(first) >= 4 and all(_number(v) for v in first[1:4])
    if columns:
        names = [
            ALIASES.get(c, c) if c in ("northing", "easting", "height") else c for c in columns
        ]
        return names, 0 if looks_numeric else 1
    if looks_numeric:  # no header line: the documented columns, by their words, or PNEZD
        return _headerless(path, rows), 0
    names = [h if h in REQUIRED or h in OPTIONAL else ALIASES.get(h, h) for h in first]
    missing = [c for c in ("id", "x", "y", "z") if c not in names]
    if missing:
        raise InputError(
            path,
            f"the header line lacks the column(s) {', '.join(missing)}",
            f"The first line must name the columns {','.join(REQUIRED)}[,sigma_h,sigma_v] (or P,N,E,Z,D), "
            "or give [control] columns",
        )
    return names, 1


def _headerless(path: Path, rows: list[list[str]]) -> list[str]:
    """The columns of a file without a header line: the documented ``id,x,y,z,kind,role[,sigma_h,
    sigma_v,shape,size]`` where the fifth and sixth columns hold kind and role words on every
    line, else point, northing, easting, height, description (PNEZD). Which one is logged; a
    file whose lines disagree is an error."""
    documented = [
        len(r) >= 6 and r[4].strip().lower() in KINDS and r[5].strip().lower() in ROLES
        for r in rows
    ]
    if any(documented) and not all(documented):
        yes, no = documented.index(True) + 1, documented.index(False) + 1
        raise InputError(
            path,
            "the file has no header line, and its 5th and 6th columns hold a kind and a role "
            f"(plane/target, control/check) on line {yes} but not on line {no}, so its layout "
            "cannot be told",
            f"Add a header line: {','.join(REQUIRED)}[,sigma_h,sigma_v] for the "
            "documented columns, or P,N,E,Z,D for point, northing, easting, height, description",
        )
    width = len(rows[0])
    if all(documented):
        names = [*REQUIRED, "sigma_h", "sigma_v", "shape", "size"][:width]
        log.warning(
            "%s: no header line; read as %s (the documented columns: the 5th and 6th hold kind "
            "and role words)",
            path,
            ",".join(names),
        )
        return names + ["skip"] * max(0, width - len(names))
    names = list(PNEZD[:width])
    log.warning(
        "%s: no header line; read as point, northing, easting, height, description (PNEZD)", path
    )
    return names + ["skip"] * max(0, width - len(PNEZD))


def read_control(
    path: str | Path,
    columns: tuple[str, ...] = (),
    target_words: str = r"target|tgt|disc|square|checker|chequer",
    check_words: str = r"\bchecks?\b|\bchk\b|\bcp\b",
) -> ControlSet:
    """Read a control file: a header line with the columns above, or the common PNEZD layout
    (point, northing, easting, height, description) with or without a header, or any order
    ``columns`` names. Without kind and role columns, the description decides: one that matches
    ``target_words`` is a target (else a point on a plane), one that matches ``check_words`` a
    check point (else control)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "the control file does not exist", "Check [control] file")
    text = path.read_text(encoding="utf-8-sig")
    first_line = text.splitlines()[0] if text.strip() else ""
    dialect = "excel-tab" if "\t" in first_line else "excel"
    rows = [
        r for r in csv.reader(io.StringIO(text), dialect) if r and not r[0].lstrip().startswith("#")
    ]
    if not rows:
        raise InputError(
            path, "the control file is empty", f"Write a header line: {','.join(REQUIRED)}"
        )
    header, start = _layout(path, rows, columns)
    if start >= len(rows):
        raise InputError(
            path,
            "the control file has a header line and no points",
            "Add the surveyed points below the header, or remove [control] file from the project",
        )
    col = {name: header.index(name) for name in header if name != "skip"}
    if ("kind" not in col or "role" not in col) and "description" not in col:
        raise InputError(
            path,
            "the file has neither kind and role columns nor a description to tell them from",
            "Add the columns kind (plane, target) and role (control, check), or a description",
        )
    is_target, is_check = re.compile(target_words, re.I), re.compile(check_words, re.I)
    ids, xyz, kinds, roles, sh, sv, shapes, sizes = [], [], [], [], [], [], [], []
    for lineno, row in enumerate(rows[start:], start=start + 1):
        if len(row) < len(col) or len(row) <= max(col.values()):
            raise InputError(
                path, f"line {lineno} has {len(row)} columns, the header {len(header)}"
            )
        pid = row[col["id"]].strip()
        try:
            coords = [float(row[col[c]]) for c in ("x", "y", "z")]
            sig_h = float(row[col["sigma_h"]]) if "sigma_h" in col else DEFAULT_SIGMA_H
            sig_v = float(row[col["sigma_v"]]) if "sigma_v" in col else DEFAULT_SIGMA_V
        except ValueError:
            raise InputError(
                path, f"line {lineno} (id {pid}): a coordinate or sigma is not a number"
            ) from None
        if not all(math.isfinite(v) for v in [*coords, sig_h, sig_v]):
            raise InputError(
                path, f"line {lineno} (id {pid}): coordinates or sigmas are NaN or infinite"
            )
        if sig_h <= 0 or sig_v <= 0:
            raise InputError(path, f"line {lineno} (id {pid}): sigmas must be positive")
        desc = row[col["description"]].strip() if "description" in col else ""
        kind = (
            row[col["kind"]].strip().lower()
            if "kind" in col
            else ("target" if is_target.search(desc) else "plane")
        )
        role = (
            row[col["role"]].strip().lower()
            if "role" in col
            else ("check" if is_check.search(desc) else "control")
        )
        if kind not in KINDS:
            raise InputError(path, f"line {lineno} (id {pid}): kind {kind!r} is not one of {KINDS}")
        if role not in ROLES:
            raise InputError(path, f"line {lineno} (id {pid}): role {role!r} is not one of {ROLES}")
        if pid in ids:
            raise InputError(
                path, f"line {lineno}: id {pid!r} appears twice", "Give every point its own id"
            )
        shape = row[col["shape"]].strip().lower() if "shape" in col else ""
        if shape and shape not in SHAPES:
            raise InputError(
                path,
                f"line {lineno} (id {pid}): shape {shape!r} is not one of {SHAPES}",
                "Leave it empty for the project's [planes] target_shape",
            )
        text_size = row[col["size"]].strip() if "size" in col else ""
        try:
            size = float(text_size) if text_size else math.nan
        except ValueError:
            raise InputError(
                path, f"line {lineno} (id {pid}): size {text_size!r} is not a number"
            ) from None
        if text_size and not (math.isfinite(size) and size > 0):
            raise InputError(
                path,
                f"line {lineno} (id {pid}): size must be a positive length [m], not {text_size}",
            )
        shapes.append(shape)
        sizes.append(size)
        ids.append(pid)
        xyz.append(coords)
        kinds.append(kind)
        roles.append(role)
        sh.append(sig_h)
        sv.append(sig_v)
    return ControlSet(
        tuple(ids),
        np.array(xyz, dtype=np.float64).reshape(-1, 3),
        np.array(kinds, dtype=str),
        np.array(roles, dtype=str),
        np.array(sh),
        np.array(sv),
        path,
        np.array(shapes, dtype=str),
        np.array(sizes, dtype=np.float64),
    )


def write_control(path: str | Path, control: ControlSet) -> None:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    shaped = control.shape is not None and bool(np.any(control.shape != ""))
    w.writerow([*REQUIRED, "sigma_h", "sigma_v", *(("shape", "size") if shaped else ())])
    for i, pid in enumerate(control.ids):
        x, y, z = control.xyz[i]
        extra = []
        if shaped and control.shape is not None and control.size is not None:
            extra = [
                control.shape[i],
                "" if not np.isfinite(control.size[i]) else f"{control.size[i]:.3f}",
            ]
        w.writerow(
            [
                pid,
                f"{x:.4f}",
                f"{y:.4f}",
                f"{z:.4f}",
                control.kind[i],
                control.role[i],
                f"{control.sigma_h[i]:.4f}",
                f"{control.sigma_v[i]:.4f}",
                *extra,
            ]
        )
    atomic_write_text(path, out.getvalue())
