"""The run's results as a GeoPackage a GIS opens on the project's map: ``report/qa.gpkg``, in the
project CRS (the point clouds'), written with pyogrio (GDAL) from shapely geometries.

Layers (lengths in the field names' units; times in trajectory seconds):

* ``trajectory``: the laser-on trajectory in one-second pieces (3-D lines), each with the
  position correction at its middle (east, north, up [mm]) and its standard deviation;
* ``segments``: one line per segment of the segmentation, with its row of ``segments.csv``;
* ``tie_planes``: a point at every tie plane's centroid, with its residual RMS before and after
  [mm], its points, files and whether the adjustment removed it;
* ``control``: every control and check point at its surveyed position, with its role, kind,
  looks, the RMS separation of its looks before and after [mm] and why it was set aside.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..adjustment.result import AdjustmentResult
from ..io.atomic import atomic_path
from ..project.mission import Mission

if TYPE_CHECKING:  # the stages' results; the report is below the stages
    from ..core.local_trajectory import LocalTrajectory
    from ..segmentation.stage import SegmentResult

__all__ = ["write_geopackage", "GPKG_FILE", "LAYERS"]

GPKG_FILE = "qa.gpkg"
LAYERS = ("trajectory", "segments", "tie_planes", "control")
PIECE = 1.0  #: [s] the trajectory's line pieces


def _crs(mission: Mission, local: NDArray[np.float64]) -> NDArray[np.float64]:
    """Local ENU (N, 3) -> the project CRS."""
    return mission.point_crs.from_ecef(mission.frame.to_ecef(local.reshape(-1, 3)))


def _pairs(edges: NDArray[np.float64]) -> list[tuple[float, float]]:
    """Consecutive ``edges`` as (start, end)."""
    return list(zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True))


def _lines(
    mission: Mission, traj: LocalTrajectory, times: Sequence[NDArray[np.float64]]
) -> list[Any]:
    """A line in the project CRS along the trajectory through each of ``times`` (the poses
    and coordinates of all of them at once)."""
    import shapely

    if not times:
        return []
    xyz = _crs(mission, traj.pose_at(np.concatenate(times)).position)
    lengths = [len(t) for t in times]
    return list(shapely.linestrings(xyz, indices=np.repeat(np.arange(len(times)), lengths)))


def _write_layer(
    path: Path,
    layer: str,
    geometry: list[Any],
    rows: Sequence[dict[str, Any]],
    crs: str,
    kind: str,
    append: bool,
) -> None:
    import shapely
    from pyogrio.raw import write

    names = list(rows[0]) if rows else ["none"]
    columns = []
    for n in names:
        values = [r.get(n) for r in rows]
        if all(isinstance(v, bool) for v in values if v is not None):
            columns.append(np.array([bool(v) for v in values]))
        elif all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values):
            columns.append(np.array(values, dtype=np.int64))
        elif all(isinstance(v, int | float | np.number) or v is None for v in values):
            columns.append(np.array([np.nan if v is None else float(v) for v in values]))
        else:
            columns.append(np.array(["" if v is None else str(v) for v in values], dtype=object))
    wkb = shapely.to_wkb(np.array(geometry, dtype=object), output_dimension=3)
    write(
        str(path),
        wkb,
        columns,
        names,
        layer=layer,
        driver="GPKG",
        geometry_type=kind,
        crs=crs,
        append=append,
    )


def write_geopackage(
    folder: Path,
    mission: Mission,
    segment: SegmentResult,
    adj: AdjustmentResult,
    set_aside: Sequence[dict[str, Any]] = (),
) -> Path:
    """Write ``folder``/qa.gpkg (atomically: every layer into a temporary file, then renamed)."""
    import shapely

    crs = mission.point_crs.crs.to_wkt()
    traj = mission.local_trajectory
    corr = adj.corrections
    layers: list[tuple[str, list[Any], list[dict[str, Any]], str]] = []
    # the trajectory, in pieces with the correction and its precision (every piece's poses,
    # coordinates and corrections at once: the same numbers as piece by piece; past 20,000
    # pieces, 5.5 hours of lasers, the corrections come from their 5 ms grid, within a micrometre)
    seg = segment.segmentation
    pieces = [
        (k, t0, t1)
        for k, (a, b) in enumerate(seg.intervals, start=1)
        for t0, t1 in _pairs(np.append(np.arange(a, b, PIECE), b))
    ]
    times = np.array([np.linspace(t0, t1, 6) for _, t0, t1 in pieces]).reshape(-1, 6)
    mids = np.array([0.5 * (t0 + t1) for _, t0, t1 in pieces])
    d, s = 1000 * corr.position_at(mids), 1000 * corr.position_std_at(mids)
    rows = [
        {
            "interval": k,
            "start": float(t0),
            "end": float(t1),
            "de_mm": d[i, 0],
            "dn_mm": d[i, 1],
            "du_mm": d[i, 2],
            "std_e_mm": s[i, 0],
            "std_n_mm": s[i, 1],
            "std_u_mm": s[i, 2],
        }
        for i, (k, t0, t1) in enumerate(pieces)
    ]
    layers.append(("trajectory", _lines(mission, traj, list(times)), rows, "LineString Z"))
    # the segments
    spans = [
        np.linspace(s.start, s.end, max(2, int((s.end - s.start) / PIECE) + 1))
        for s in seg.segments
    ]
    layers.append(
        ("segments", _lines(mission, traj, spans), [dict(r) for r in segment.rows], "LineString Z")
    )
    # the tie planes at their centroids
    states, rows = [], []
    for p in adj.tie_planes:
        state = p.after or p.before
        if state is None:
            continue
        rms = {
            w: (np.nan if s is None else 1000 * float(np.sqrt(np.mean(s.residual**2))))
            for w, s in (("before", p.before), ("after", p.after))
        }
        states.append(state)
        rows.append(
            {
                "label": p.label,
                "removed": bool(p.removed),
                "points": int(len(p.files)),
                "files": " ".join(str(f) for f in np.unique(p.files)),
                "rms_before_mm": rms["before"],
                "rms_after_mm": rms["after"],
                "normal_up": float(state.normal[2]),
            }
        )
    points: list[Any] = []
    if states:
        points = list(shapely.points(_crs(mission, np.array([st.centroid for st in states]))))
    layers.append(("tie_planes", points, rows, "Point Z"))
    # the control and check points with their separations
    geoms, rows = [], []
    ctrl = mission.control
    why = {r["id"]: r["reason"] for r in set_aside}
    if ctrl is not None:
        for i, pid in enumerate(ctrl.ids):
            looks = [s for s in adj.separations if s.control == i]
            kept = [s for s in looks if not s.excluded]
            rms = {
                w: (
                    1000 * float(np.sqrt(np.mean([np.sum(getattr(s, w) ** 2) for s in kept])))
                    if kept
                    else np.nan
                )
                for w in ("before", "after")
            }
            geoms.append(shapely.points(ctrl.xyz[i]))
            rows.append(
                {
                    "id": pid,
                    "role": str(ctrl.role[i]),
                    "kind": str(ctrl.kind[i]),
                    "looks": len(looks),
                    "looks_used": len(kept),
                    "separation_before_mm": rms["before"],
                    "separation_after_mm": rms["after"],
                    "set_aside": why.get(pid, ""),
                }
            )
    layers.append(("control", geoms, rows, "Point Z"))
    target = Path(folder) / GPKG_FILE
    target.parent.mkdir(parents=True, exist_ok=True)
    # GDAL creates the file itself, under a name that ends in .gpkg as the format asks
    work = target.with_name(f".{target.stem}.{os.getpid()}.part.gpkg")
    try:
        for k, (name, g, r, kind) in enumerate(layers):
            _write_layer(work, name, g, r, crs, kind, append=k > 0)
        with atomic_path(target) as tmp:
            os.replace(work, tmp)
    finally:
        work.unlink(missing_ok=True)
    return target
