"""Outputs of the planes stage, for a person to inspect and for the adjustment to use.

* ``tie-planes.csv``: one row per selected tie plane (class, centroid and normal in the local
  frame, files, passes, sensors, points, area, thickness, time span);
* ``tie-counts.csv``: counts per pass pair, per sensor pair, per orientation class, per segment;
* ``control-in-lidar.csv``: every look (file and time) at every control point that has points
  around it, located or why not;
* ``control-summary.csv``: per control point: located, seen badly (and why) or not seen;
* ``tie-samples.npz``: the sampled points of every selected tie plane and every look at a control
  point (:class:`mmsqa.adjustment.data.AdjustmentData`) — the adjustment's input;
* ``tie-planes.png``: a map of the corridor with the tie planes coloured by orientation class and
  the control points.
"""

from __future__ import annotations

from collections import Counter
from itertools import combinations
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..io.atomic import atomic_path
from ..io.serialize import write_csv
from ..planes.select import orientation_class, sample_times, sees
from ..project.mission import Mission
from ..project.provenance import write_record
from ..segmentation.segments import Segmentation

if TYPE_CHECKING:
    from ..planes.stage import TiePlanesResult

__all__ = ["write_planes_outputs", "tie_plane_rows", "count_rows"]


def tie_plane_rows(stage: TiePlanesResult) -> list[dict[str, Any]]:
    rows = []
    for t in stage.ties:
        pl = t.plane
        files = sorted(t.files)
        rows.append(
            {
                "id": t.id,
                "class": orientation_class(pl.normal),
                "cx": pl.centroid[0],
                "cy": pl.centroid[1],
                "cz": pl.centroid[2],
                "nx": pl.normal[0],
                "ny": pl.normal[1],
                "nz": pl.normal[2],
                "files": len(files),
                "passes": len({stage.files[f].pass_number for f in files}),
                "sensors": ";".join(sorted({stage.files[f].sensor for f in files})),
                "points": t.points,
                "area_m2": sum(p.area for p in t.patches),
                "thickness_mm": 1000 * float(np.mean([p.plane.thickness for p in t.patches])),
                "t_min": t.t_min,
                "t_max": t.t_max,
            }
        )
    return rows


def count_rows(stage: TiePlanesResult, segmentation: Segmentation) -> list[dict[str, Any]]:
    """Counts of selected tie planes per pass pair, sensor pair, class and segment."""
    c: Counter = Counter()
    for t in stage.ties:
        files = sorted(t.files)
        passes = sorted({stage.files[f].pass_number for f in files})
        sensors = sorted({stage.files[f].sensor for f in files})
        for a, b in combinations(passes, 2):
            c[("pass pair", f"{a}-{b}")] += 1
        for x, y in combinations(sensors, 2):
            c[("sensor pair", f"{x}-{y}")] += 1
        for s in sensors:
            if sum(stage.files[f].sensor == s for f in files) >= 2:
                c[("sensor pair", f"{s}-{s}")] += 1
        c[("class", orientation_class(t.plane.normal))] += 1
        times = sample_times(t)
        for n, seg in enumerate(segmentation.segments, start=1):
            if sees(times, seg.start, seg.end):
                c[("segment", str(n))] += 1
    for n in range(1, len(segmentation.segments) + 1):
        c.setdefault(("segment", str(n)), 0)
    order = {"pass pair": 0, "sensor pair": 1, "class": 2, "segment": 3}
    keys = sorted(c, key=lambda k: (order[k[0]], int(k[1]) if k[0] == "segment" else 0, k[1]))
    return [{"group": g, "key": k, "tie_planes": c[(g, k)]} for g, k in keys]


def _map(mission: Mission, stage: TiePlanesResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(12, 8))
    classes = sorted({orientation_class(t.plane.normal) for t in stage.ties})
    cmap = plt.get_cmap("tab10")
    for i, cls in enumerate(classes):
        pts = np.vstack(
            [
                p.cells
                for t in stage.ties
                if orientation_class(t.plane.normal) == cls
                for p in t.patches[:1]
            ]
            or [np.zeros((0, 3))]
        )
        ax.scatter(pts[:, 0], pts[:, 1], s=2, color=cmap(i % 10), label=f"{cls}")
    ctrl = mission.control_local()
    if len(ctrl):
        seen = {o.control for o in stage.control if o.seen}
        ok = np.array([c in seen for c in range(len(ctrl))])
        ax.scatter(
            ctrl[ok, 0],
            ctrl[ok, 1],
            marker="^",
            s=40,
            facecolor="none",
            edgecolor="black",
            label="control, seen",
        )
        if (~ok).any():
            ax.scatter(
                ctrl[~ok, 0], ctrl[~ok, 1], marker="x", s=50, color="red", label="control, not seen"
            )
    ax.set_aspect("equal")
    ax.set_xlabel("east [m] (local frame)")
    ax.set_ylabel("north [m] (local frame)")
    ax.set_title(f"{len(stage.ties)} tie planes by orientation class, and the control", loc="left")
    ax.legend(markerscale=4, fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def control_summary_rows(mission: Mission, stage: TiePlanesResult) -> list[dict[str, Any]]:
    """One row per control point: in how many looks (pass, sensor, time) it was located, in how
    many it was seen badly and why, and a verdict: ``located``, ``seen badly`` or ``not seen``."""
    if mission.control is None:
        return []
    rows = []
    for c, cid in enumerate(mission.control.ids):
        mine = [o for o in stage.control if o.control == c]
        good = [o for o in mine if o.seen]
        bad = [o for o in mine if not o.seen and o.points > 0]
        verdict = "located" if good else ("seen badly" if bad else "not seen")
        problems = sorted({o.problem.split(" (")[0] for o in bad})
        rows.append(
            {
                "id": cid,
                "kind": mission.control.kind[c],
                "role": mission.control.role[c],
                "verdict": verdict,
                "looks_located": len(good),
                "looks_bad": len(bad),
                "passes": " ".join(
                    str(p) for p in sorted({stage.files[o.file].pass_number for o in good})
                ),
                "problems": "; ".join(problems),
            }
        )
    return rows


def write_planes_outputs(
    stage: TiePlanesResult, mission: Mission, segmentation: Segmentation, folder: Path
) -> None:
    """Write the planes stage's outputs into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_csv(folder / "tie-planes.csv", tie_plane_rows(stage))
    write_csv(folder / "tie-counts.csv", count_rows(stage, segmentation))
    ids = [] if mission.control is None else list(mission.control.ids)
    roles = [] if mission.control is None else list(mission.control.role)
    rows = [
        {
            "id": ids[o.control],
            "kind": o.kind,
            "role": roles[o.control],
            "sensor": stage.files[o.file].sensor,
            "pass": stage.files[o.file].pass_number,
            "seen": o.seen,
            "problem": o.problem,
            "points": o.points,
            "separation_m": float(np.linalg.norm(o.separation)) if o.seen else None,
            "time": o.time,
        }
        for o in stage.control
    ]
    for cid in stage.unseen:
        if not any(r["id"] == cid for r in rows):
            rows.append(
                {"id": cid, "seen": False, "problem": "no lidar points around it in any file"}
            )
    write_csv(
        folder / "control-in-lidar.csv",
        rows,
        [
            "id",
            "kind",
            "role",
            "sensor",
            "pass",
            "seen",
            "problem",
            "points",
            "separation_m",
            "time",
        ],
    )
    write_csv(folder / "control-summary.csv", control_summary_rows(mission, stage))
    # every sensor's measured noise and the thresholds it gave (mmsqa.planes.noise)
    write_csv(folder / "noise.csv", [n.row(mission.config.planes) for n in stage.noise])
    stage.samples.save(folder / "tie-samples.npz")
    _map(mission, stage, folder / "tie-planes.png")
    write_record(
        folder / "planes-run.toml",
        stage.config,
        project=str(mission.path),
        patches=stage.patches,
        tie_planes_found=stage.candidates,
        tie_planes_selected=len(stage.ties),
        ambiguous=stage.ambiguous,
        control_unseen=list(stage.unseen),
    )
