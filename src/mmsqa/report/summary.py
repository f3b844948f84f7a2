"""What the QA report states, computed from the results (nothing is written here): the figures
before and after, what was set aside and why, what the data covered, the diagnosis where a
stage found nothing, the inputs with their checksums, and the verdict (:mod:`mmsqa.qa.verdict`).
``report/summary.json`` is :meth:`QaSummary.as_dict`; the verdict can be judged again from it
alone (``mmsqa report``)."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..adjustment.result import AdjustmentResult, AdjustSummary, Removal, SensorEstimate
from ..io.serialize import plain
from ..project.checks import input_notes
from ..project.mission import Mission
from ..project.provenance import provenance
from ..qa.settings import QaConfig
from ..qa.verdict import Verdict, judge
from .accuracy import accuracy, pass_pair_residuals
from .adjustment import UNITS

if TYPE_CHECKING:  # the stages' results; the report is below the stages
    from ..adjustment.rounds import Round
    from ..apply.stage import ApplyResult
    from ..planes.stage import TiePlanesResult

__all__ = ["QaSummary", "summarize", "input_checksums", "planes_diagnosis"]

WHEN = ("before", "after")


@dataclass(frozen=True)
class QaSummary:
    """What the QA report states, before and after, as ``report/summary.json`` holds it."""

    project: str
    verdict: Verdict
    adjustment: AdjustSummary
    #: ASPRS Edition 2 accuracy [m] of the check points, "before" and "after" the adjustment,
    #: and "all looks" (after, the looks set aside included)
    accuracy: dict[str, dict[str, Any]]
    control_accuracy: dict[str, dict[str, Any]]  #: the same of the control points
    #: separation statistics [m] per role ("control", "check")
    separations: dict[str, dict[str, float]]
    pass_pairs: tuple[dict[str, Any], ...]  #: disagreement per pass pair and sensor pair [m]
    sensors: dict[str, SensorEstimate]
    #: every calibration parameter: value, standard deviation and a-priori sigma
    calibration: tuple[dict[str, Any], ...]
    removed: tuple[Removal, ...]
    #: control and check points, or single looks, left out of the figures, and why
    set_aside: tuple[dict[str, Any], ...]
    coverage: dict[str, Any]  #: files, passes, sensors, tie planes, check points and looks
    diagnosis: dict[str, str]  #: where a stage found nothing: what was measured, what to change
    #: per file: the tilt and scatter of its recovered beams out of the scan plane [deg]
    scan_geometry: tuple[dict[str, Any], ...]
    warnings: tuple[str, ...]
    #: every sensor's noise measured from its data and the thresholds it gave (lengths [m],
    #: angles [deg])
    noise: tuple[dict[str, Any], ...] = ()
    #: coarse to fine: every round of tie planes and adjustment, what it found and why it ran
    rounds: tuple[dict[str, Any], ...] = ()
    input_notes: tuple[str, ...] = ()  #: what the inputs checked against each other show
    inputs: tuple[dict[str, Any], ...] = ()  #: every input file with its size and SHA-256
    corrected_files: tuple[str, ...] = ()
    #: the swath separation on smooth surfaces: cell, bands, per pair and surface before and
    #: after [m], the images' file names (:mod:`mmsqa.report.separation`); empty if not measured
    swath_separation: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The JSON document (plain values)."""
        out = asdict(self)
        out["verdict"] = self.verdict.as_dict()
        out["sensors"] = {
            k: {f: v for f, v in e.items() if f != "name"} for k, e in out["sensors"].items()
        }
        out["removed"] = [
            {"round": r.round, "kind": r.kind, "what": r.what, "reason": r.reason}
            for r in self.removed
        ]
        return dict(plain(out))


def summarize(
    mission: Mission,
    adjustment: AdjustmentResult,
    applied: ApplyResult | None = None,
    tie_planes: TiePlanesResult | None = None,
    qa: QaConfig | None = None,
    inputs: tuple[dict[str, Any], ...] = (),
    rounds: Sequence[Round] = (),
    swath: dict[str, Any] | None = None,
) -> QaSummary:
    """The report's figures and verdict from the results (``swath``: what
    :func:`mmsqa.report.separation.write_separation_outputs` returned)."""
    seps, data = adjustment.separations, adjustment.data
    sigma = data.control_sigma
    check = {w: accuracy(seps, w, "check", sigma) for w in WHEN}
    check["all looks"] = accuracy(seps, "after", "check", sigma, all_looks=True)
    control = {w: accuracy(seps, w, "control", sigma) for w in WHEN}
    set_aside = _set_aside(mission, adjustment, tie_planes)
    doc: dict[str, Any] = dict(
        project=mission.config.project.name,
        adjustment=adjustment.summary(),
        accuracy=check,
        control_accuracy=control,
        separations={role: adjustment.separation_stats(role) for role in ("control", "check")},
        pass_pairs=tuple(
            pass_pair_residuals(adjustment.tie_planes, data.file_pass, data.file_sensor)
        ),
        sensors=adjustment.sensor_estimates(),
        calibration=_calibration(adjustment),
        removed=adjustment.removed,
        set_aside=set_aside,
        coverage=_coverage(mission, adjustment, tie_planes),
        diagnosis={}
        if tie_planes is None
        else {k: v for k, v in (("planes", planes_diagnosis(tie_planes)),) if v},
        scan_geometry=() if tie_planes is None else tie_planes.geometry,
        noise=()
        if tie_planes is None
        else tuple(n.row(mission.config.planes) for n in tie_planes.noise),
        rounds=tuple(r.row() for r in rounds),
        warnings=adjustment.warnings,
        input_notes=tuple(input_notes(mission)),
        inputs=inputs,
        corrected_files=() if applied is None else tuple(str(f.target) for f in applied.files),
        swath_separation=swath or {},
        provenance=provenance(),
    )
    # the verdict judges the summary as summary.json holds it (so that it can be judged again
    # from that file alone): the document first, with a placeholder verdict
    interim = QaSummary(verdict=Verdict("red", ()), **doc)
    verdict = judge(interim.as_dict(), qa or mission.config.qa)
    return QaSummary(verdict=verdict, **doc)


def _calibration(adj: AdjustmentResult) -> tuple[dict[str, Any], ...]:

    lay, std = adj.layout, adj.std
    widened = adj.widened()
    rows = []
    for i in lay.calibration_index:
        group = lay.groups[i]
        unit, scale = UNITS[group.split()[0]]
        rows.append(
            {
                "parameter": lay.names[i],
                "group": group,
                "unit": unit,
                "value": float(adj.theta[i] * scale),
                # a datum (the common vertical lever arm) has none
                "std": None if i in lay.datum else float(std[i] * scale),
                "prior_sigma": float(lay.own_sigma[i] * scale),
                "std_over_model": widened.get(lay.names[i], 1.0),
            }
        )
    return tuple(rows)


def _set_aside(
    mission: Mission, adj: AdjustmentResult, ties: TiePlanesResult | None
) -> tuple[dict[str, Any], ...]:
    """Looks left out of the figures (with the adjustment's or the screening's reason), and
    control points that no look located (with the reasons their looks gave)."""
    out = [
        {
            "id": s.id,
            "role": s.role,
            "kind": s.kind,
            "what": f"the look of file {s.file} at {s.time:.1f} s",
            "reason": s.excluded,
        }
        for s in adj.separations
        if s.excluded
    ]
    if mission.control is not None:
        located = {s.control for s in adj.separations}
        for c, cid in enumerate(mission.control.ids):
            if c in located:
                continue
            looks = [] if ties is None else [o for o in ties.control if o.control == c]
            why = sorted({o.problem.split(":")[0] for o in looks if o.problem}) or [
                "no lidar points around it in any file"
            ]
            out.append(
                {
                    "id": cid,
                    "role": str(mission.control.role[c]),
                    "kind": str(mission.control.kind[c]),
                    "what": f"the point ({len(looks)} looks, none located)",
                    "reason": "; ".join(why),
                }
            )
    return tuple(out)


def _coverage(
    mission: Mission, adj: AdjustmentResult, ties: TiePlanesResult | None
) -> dict[str, Any]:
    data = adj.data
    check_looks = [s for s in adj.separations if s.role == "check"]
    unlocated = 0
    if ties is not None and mission.control is not None:
        role = mission.control.role
        unlocated = sum(
            1 for o in ties.control if not o.seen and o.points > 0 and role[o.control] == "check"
        )
    given = 0 if mission.control is None else int(np.sum(mission.control.role == "check"))
    return {
        "files": len(data.file_sensor),
        "passes": len(set(data.file_pass.tolist()) - {0}),
        "sensors": sorted(set(data.file_sensor.tolist())),
        "tie_planes": len(adj.tie_planes),
        "patches": None if ties is None else ties.patches,
        "points": None if ties is None else ties.points,
        "check_points_given": given,
        "check_points_located": len({s.control for s in check_looks}),
        # a check point is set aside when none of its looks enters the figures
        "check_points_set_aside": given - len({s.control for s in check_looks if not s.excluded}),
        "check_looks_located": len(check_looks),
        "check_looks_not_located": unlocated,
        "check_looks_set_aside": sum(bool(s.excluded) for s in check_looks),
    }


def planes_diagnosis(ties: TiePlanesResult) -> str:
    """What the planes stage measured against which threshold, when it found nothing."""
    cfg = ties.config
    if ties.ties:
        return ""
    if ties.patches == 0:
        th = ties.thickness
        if th.cells == 0:
            return (
                f"{ties.points:,} points gave no cell with {cfg.min_cell_points} points or more spread over "
                f"two directions: the points are too sparse for cell_size {cfg.cell_size:g} m; a larger "
                "[planes] cell_size would do"
            )
        q10, q50 = th.quantile(0.1), th.quantile(0.5)
        if cfg.from_data:
            measured = ", ".join(f"{n.sensor} {1000 * n.noise:.1f} mm" for n in ties.noise)
            change = (
                f"The thresholds were raised to the measured noise ({measured}); the cells are thicker "
                'still: a mounting far off smears each pass (set [coarse] mode = "always" and wider '
                "[coarse] priors), or the sensor needs larger cells ([planes] cell_size)"
            )
        else:
            change = (
                "[planes] from_data is off: the thresholds are taken as given. Switch it on to raise "
                f"them to the measured noise, or set cell_thickness to about {1.5 * q10:.3f} m and "
                "region_distance and max_thickness alike"
            )
        return (
            f"{ties.points:,} points gave no planar patch: the thinnest tenth of the {th.cells:,} cells are "
            f"{1000 * q10:.1f} mm thick and half are thicker than {1000 * q50:.1f} mm, against [planes] "
            f"cell_thickness {1000 * cfg.cell_thickness:.1f} mm. {change}"
        )
    return (
        f"{ties.patches} planar patches were found, but no two files share one within match_distance "
        f"{cfg.match_distance:g} m, match_angle {cfg.match_angle:.3g} deg and an overlap of {cfg.match_overlap:g} m^2 "
        f"({100 * cfg.match_overlap_fraction:.0f} % of the smaller patch): passes that do not cover the same surfaces, "
        "or passes further apart than match_distance (and than the coarse round's [coarse] match_distance "
        "when it ran)"
    )


def input_checksums(mission: Mission) -> tuple[dict[str, Any], ...]:
    """Every input file with its size and SHA-256, read in blocks."""
    cfg, root = mission.config, mission.root
    paths: list[tuple[str, Path]] = [("project", mission.path)]
    if cfg.trajectory is not None:
        paths.append(("trajectory", root / cfg.trajectory.file))
        if cfg.trajectory.accuracy:
            paths.append(("accuracy", root / cfg.trajectory.accuracy))
    if cfg.calibration.file:
        paths.append(("calibration", root / cfg.calibration.file))
    if cfg.control.file:
        paths.append(("control", root / cfg.control.file))
    paths += [(f"point cloud {s}", p) for s, p in mission.all_files()]
    out = []
    for what, p in paths:
        with open(p, "rb") as fh:
            digest = hashlib.file_digest(fh, "sha256").hexdigest()
        out.append({"what": what, "path": str(p), "bytes": p.stat().st_size, "sha256": digest})
    return tuple(out)
