"""The report of a QA without a trajectory (:mod:`mmsqa.qa.strips`): what was checked as delivered,
what could not be and why; ``summary.json``, ``check-accuracy.csv``, the swath separation's
GeoTIFFs and CSV, ``report.html``."""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..adjustment.check import Separation, separation_stats
from ..io.atomic import atomic_write_text
from ..io.serialize import plain, write_csv, write_json
from ..planes.control import ControlObservation
from ..project.mission import Mission
from ..project.provenance import provenance
from ..qa.separation import SeparationResult
from ..qa.verdict import Verdict, judge_strips
from .accuracy import accuracy
from .html import CSS, _Drawn, _fmt, _swath_section, _table, verdict_html
from .separation import write_separation_outputs
from .summary import input_checksums

__all__ = ["write_strips_report", "NOT_CHECKED"]

#: what a QA without a trajectory cannot do, said in the report and the verdict
NOT_CHECKED = (
    "no trajectory: nothing was calibrated or corrected (boresight, lever arms and trajectory "
    "corrections act through the sensor's pose at each point's time); the relative accuracy "
    "between passes and the check points are measured as delivered"
)


def _not_checked(
    mission: Mission,
    swath: Sequence[SeparationResult],
    looks: Sequence[ControlObservation],
    summary: dict[str, Any],
) -> list[str]:
    """What could not be checked, each with what was measured and what would change it."""
    out = [NOT_CHECKED]
    cfg = mission.config.separation
    pairs = summary["swath_separation"].get("pairs", [])
    if not swath:
        out.append(
            "the swath separation was not measured: the point CRS is not projected, or [separation] "
            "enabled = false"
        )
    elif len({p.split(" ")[0] for p in swath[0].passes}) < 2:
        out.append(
            f"the relative accuracy is not checked: the points hold one pass ({', '.join(swath[0].passes)}), and "
            "a swath separation needs two that overlap (several passes in one file are told apart by "
            "[separation] passes)"
        )
    elif not [r for r in pairs if r["group"] == "pass pair"]:
        r = swath[0]
        need = cfg.min_points / cfg.cell**2
        out.append(
            f"no smooth surface is seen by two passes ({len(r.passes)} passes: {', '.join(r.passes[:12])}): the "
            f"sparsest holds {r.density:.3g} points per square metre of its footprint, and a {cfg.cell:g} m cell "
            f"needs {cfg.min_points} points ({need:.3g} per square metre) within {1000 * cfg.max_rms:g} mm of "
            "their plane; for such data set [separation] cell (and max_rms) larger, or deliver denser strips"
        )
    if mission.control is None or len(mission.control) == 0:
        out.append(
            "no control or check points are given ([control] file): the absolute accuracy is not checked"
        )
    elif not any(o.seen for o in looks):
        out.append(
            f"none of the {len(mission.control)} control and check points is located in the points "
            f"({len(looks)} looks, none with a clear plane or target around it)"
        )
    return out


def write_strips_report(
    folder: Path,
    mission: Mission,
    swath: Sequence[SeparationResult],
    looks: Sequence[ControlObservation],
    seps: list[Separation],
) -> tuple[dict[str, Any], Verdict]:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ctrl = mission.control
    sigma = np.zeros((0, 2)) if ctrl is None else np.column_stack([ctrl.sigma_h, ctrl.sigma_v])
    doc: dict[str, Any] = {
        "project": mission.config.project.name,
        "trajectory": False,
        "swath_separation": write_separation_outputs(
            folder, mission, swath, mission.config.separation
        ),
        # as delivered: the full run's "before", judged as what is delivered
        "accuracy": {"delivered": accuracy(seps, "before", "check", sigma)},
        "control_accuracy": {"delivered": accuracy(seps, "before", "control", sigma)},
        "separations": {role: separation_stats(seps, role) for role in ("control", "check")},
        "set_aside": [
            {
                "id": str(ctrl.ids[o.control]) if ctrl is not None else "",
                "file": o.file,
                "why": o.problem,
            }
            for o in looks
            if not o.seen
        ]
        + [{"id": s.id, "file": s.file, "why": s.excluded} for s in seps if s.excluded],
        "coverage": {
            "files": len(mission.all_files()),
            "looks": len(looks),
            "located": sum(o.seen for o in looks),
            "check_points_given": 0 if ctrl is None else int((ctrl.role == "check").sum()),
        },
        "inputs": input_checksums(mission),
        "provenance": provenance(),
    }
    doc["not_checked"] = _not_checked(mission, swath, looks, doc)
    doc = dict(plain(doc))
    verdict = judge_strips(doc, mission.config.qa)
    doc["verdict"] = verdict.as_dict()
    rows = [
        {
            "role": role,
            "when": "delivered",
            **{k: v for k, v in d["delivered"].items() if not isinstance(v, dict)},
        }
        for role, d in (("check", doc["accuracy"]), ("control", doc["control_accuracy"]))
    ]
    write_csv(folder / "check-accuracy.csv", rows)
    write_json(folder / "summary.json", doc)
    atomic_write_text(folder / "report.html", _html(mission, doc, swath))
    return doc, verdict


def _html(mission: Mission, doc: dict[str, Any], swath: Sequence[SeparationResult]) -> str:

    name = html.escape(mission.config.project.name)
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>mmsqa QA report: {name}</title>"
        f"<style>{CSS}</style></head><body>",
        verdict_html(doc["verdict"]),
        f"<h1>QA report: {name} (strips without a trajectory)</h1>",
        f"<p>mmsqa {html.escape(doc['provenance']['versions']['mmsqa'])}. Project file "
        f"<code>{html.escape(str(mission.path))}</code>.</p>",
        "<h2>What was checked, and what could not be</h2><ul>"
        + "".join(f"<li>{html.escape(t)}</li>" for t in doc["not_checked"])
        + "</ul>",
    ]
    parts += _swath_section(doc["swath_separation"], swath, _Drawn())
    parts.append("<h2>Check points as delivered (ASPRS Edition 2)</h2>")
    rows = []
    for role, d in (("check", doc["accuracy"]), ("control", doc["control_accuracy"])):
        f = d["delivered"]
        rows.append(
            [
                role,
                int(f["points"]),
                int(f["looks"]),
                _fmt(f["rmse_h_measured"], 100),
                _fmt(f["rmse_h"], 100),
                _fmt(f["rmse_v_measured"], 100),
                _fmt(f["rmse_v"], 100),
            ]
        )
    parts.append(
        _table(
            rows,
            [
                "points",
                "located",
                "looks",
                "RMSE_H measured [cm]",
                "RMSE_H [cm]",
                "RMSE_V measured [cm]",
                "RMSE_V [cm]",
            ],
        )
    )
    if doc["set_aside"]:
        parts.append("<h2>Set aside, and why</h2>")
        parts.append(
            _table(
                [
                    [html.escape(r["id"]), r["file"], html.escape(r["why"])]
                    for r in doc["set_aside"]
                ],
                ["point", "file", "why"],
            )
        )
    parts.append("<h2>Inputs</h2>")
    parts.append(
        _table(
            [
                [
                    html.escape(r["what"]),
                    html.escape(str(r["path"])),
                    f"{r['bytes']:,}",
                    r["sha256"][:16],
                ]
                for r in doc["inputs"]
            ],
            ["what", "file", "bytes", "SHA-256 (first 16)"],
        )
    )
    parts.append("</body></html>")
    return "\n".join(parts)
