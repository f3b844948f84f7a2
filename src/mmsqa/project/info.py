"""`mmsqa info`: what a surveyor checks first about a mission."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TimeRangeError
from ..io.las import LasSource
from .mission import Mission

__all__ = ["mission_info", "format_info"]


def _file_info(mission: Mission, sensor: str, path: Path) -> dict[str, Any]:
    with LasSource.open(path, only=("gps_time", "point_source_id")) as src:
        h = src.header
        row: dict[str, Any] = {
            "sensor": sensor,
            "file": str(path.relative_to(mission.root))
            if path.is_relative_to(mission.root)
            else str(path),
            "points": src.point_count,
            "las": f"{h.version.major}.{h.version.minor}",
            "format": h.point_format.id,
            "time": "adjusted standard GPS" if src.adjusted_standard_time else "GPS week seconds",
        }
        if not src.has_gps_time:
            row["problem"] = "no GPS time"
            return row
        lo, hi, sources = np.inf, -np.inf, set()
        for chunk in src.chunks():
            t = mission.point_times(src, np.asarray(chunk.gps_time))
            if t.size:
                lo, hi = min(lo, float(t.min())), max(hi, float(t.max()))
            sources.update(np.unique(np.asarray(chunk.point_source_id)).tolist())
        row.update(start=lo, end=hi, point_source_ids=sorted(int(s) for s in sources))
        try:
            mission.local_trajectory.check_times(np.array([lo, hi]), path)
        except TimeRangeError as exc:
            row["problem"] = str(exc)
    return row


def mission_info(mission: Mission) -> dict[str, Any]:
    """A summary of a mission's inputs as plain data (JSON-ready)."""
    traj = mission.require_trajectory("mmsqa info")
    dt = np.diff(traj.time)
    step = float(np.median(dt))
    gaps = np.flatnonzero(dt > 5 * step)
    info: dict[str, Any] = {
        "project": str(mission.path),
        "crs": mission.point_crs.describe(),
        "frame": mission.frame.describe(),
        "trajectory": {
            "file": str(traj.source),
            "records": len(traj),
            "start": traj.span[0],
            "end": traj.span[1],
            "duration_s": traj.span[1] - traj.span[0],
            "rate_hz": 1.0 / step,
            "gaps": [(float(traj.time[i]), float(traj.time[i + 1])) for i in gaps],
        },
        "files": [_file_info(mission, s, p) for s, p in mission.all_files()],
        "gps_week": mission.gps_week,
    }
    if mission.accuracy is not None:
        total = mission.accuracy.total_position_rms
        info["accuracy"] = {
            "file": str(mission.accuracy.source),
            "records": int(total.size),
            "rms_total_m": {
                "min": float(total.min()),
                "median": float(np.median(total)),
                "p95": float(np.percentile(total, 95)),
                "max": float(total.max()),
            },
            "seconds_above_5cm": float(
                np.sum(total > 0.05) * np.median(np.diff(mission.accuracy.time))
            ),
        }
    if mission.control is not None:
        info["control"] = {
            "file": str(mission.control.source),
            "points": len(mission.control),
            "by_kind_role": mission.control.counts(),
        }
    return info


def format_info(info: dict[str, Any]) -> str:
    """The summary as the text `mmsqa info` prints."""
    tr = info["trajectory"]
    lines = [
        f"project     {info['project']}",
        f"CRS         {info['crs']}",
        f"frame       {info['frame']}",
        f"trajectory  {tr['file']}: {tr['records']} records, {tr['start']:.3f}-{tr['end']:.3f} s "
        f"(GPS week {info['gps_week'] if info['gps_week'] is not None else '?'}), "
        f"{tr['duration_s']:.1f} s at {tr['rate_hz']:.1f} Hz, {len(tr['gaps'])} gap(s)",
    ]
    if "accuracy" in info:
        a = info["accuracy"]
        r = a["rms_total_m"]
        lines.append(
            f"accuracy    {a['file']}: {a['records']} records; total position RMS min {r['min']:.3f} m, "
            f"median {r['median']:.3f} m, 95% {r['p95']:.3f} m, max {r['max']:.3f} m; "
            f"{a['seconds_above_5cm']:.0f} s above 0.05 m"
        )
    if "control" in info:
        c = info["control"]
        parts = ", ".join(f"{k} {v}" for k, v in c["by_kind_role"].items())
        lines.append(f"control     {c['file']}: {c['points']} points ({parts})")
    lines.append("")
    lines.append(
        f"{'sensor':8} {'file':28} {'points':>10}  LAS fmt  {'start [s]':>12} {'end [s]':>12} "
        f"{'span [s]':>8}  passes"
    )
    total = 0
    for f in info["files"]:
        total += f["points"]
        span = (
            f"{f['start']:12.3f} {f['end']:12.3f} {f['end'] - f['start']:8.1f}"
            if "start" in f
            else " " * 34
        )
        ids = ",".join(map(str, f.get("point_source_ids", [])))
        lines.append(
            f"{f['sensor']:8} {f['file']:28} {f['points']:10d}  {f['las']} {f['format']:>3}  {span}  {ids}"
        )
        if "problem" in f:
            lines.append(f"         PROBLEM: {f['problem']}")
    lines.append(f"{'total':8} {'':28} {total:10d}")
    return "\n".join(lines)
