"""The QA report: one self-contained HTML file (figures embedded as PNG, no network), a JSON
summary and CSV tables, written atomically into the report folder.

Sections: the verdict first, with every reason; the summary (before and after), the
segmentation (Figures 2-3), the estimated corrections over time (Figure 4), the separation to
control over time and as histograms (Figures 5-6), the check points after the ASPRS Edition 2
standards (targets and plane points apart), what was set aside and why, the disagreement
between passes and sensors, the calibration with its precision and correlations, the removed
observations and the warnings, a map of the residuals, the inputs with their checksums.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..adjustment.result import HELD_DATUM, AdjustmentResult, absorbed_note, widened_note
from ..io.atomic import atomic_write_text
from ..io.serialize import write_csv, write_json
from ..project.mission import Mission
from ..qa.separation import SeparationResult
from ..runtime.parallel import call_forked
from . import qa_figures
from .adjustment import WIDENED, group_correlations
from .figures import drawn_segmentation_pngs, segment_title, segmentation_pages, segmentation_png
from .gis import write_geopackage
from .html import (
    CSS,
    PRECISION_CAVEAT,
    _Drawn,
    _Figures,
    _finite,
    _fmt,
    _kept_with_headings,
    _noise_and_rounds,
    _swath_section,
    _table,
    verdict_html,
)
from .separation import write_separation_outputs
from .summary import QaSummary, summarize

if TYPE_CHECKING:  # the stages' results; the report module is below the stages
    from ..adjustment.rounds import Round
    from ..apply.stage import ApplyResult
    from ..planes.stage import TiePlanesResult
    from ..segmentation.stage import SegmentResult

__all__ = ["write_report"]


def write_report(
    folder: Path,
    mission: Mission,
    segment: SegmentResult,
    adjustment: AdjustmentResult,
    applied: ApplyResult | None = None,
    tie_planes: TiePlanesResult | None = None,
    inputs: tuple[dict[str, Any], ...] = (),
    rounds: Sequence[Round] = (),
    separation: Sequence[SeparationResult] = (),
    workers: int = 1,
) -> QaSummary:
    """Write ``report.html``, ``summary.json``, ``check-accuracy.csv``, ``set-aside.csv``,
    ``pass-pairs.csv``, ``qa.gpkg`` (:mod:`mmsqa.report.gis`) and, with the swath
    ``separation`` measured, its GeoTIFFs and ``separation.csv`` into ``folder``; return the
    summary. The figures and the GeoPackage are drawn on ``workers`` forked processes."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    swath = write_separation_outputs(folder, mission, separation, mission.config.separation)
    summary = summarize(
        mission, adjustment, applied, tie_planes, inputs=inputs, rounds=rounds, swath=swath
    )
    write_csv(folder / "pass-pairs.csv", list(summary.pass_pairs))
    rows = []
    for role, by_when in (("check", summary.accuracy), ("control", summary.control_accuracy)):
        for w, d in by_when.items():
            for part, figures in (("all", d), ("targets", d["targets"]), ("planes", d["planes"])):
                rows.append(
                    {
                        "role": role,
                        "when": w,
                        "points_of": part,
                        **{k: v for k, v in figures.items() if not isinstance(v, dict)},
                    }
                )
    write_csv(folder / "check-accuracy.csv", rows)
    write_csv(
        folder / "set-aside.csv", list(summary.set_aside), ["id", "role", "kind", "what", "reason"]
    )
    doc = summary.as_dict()
    write_json(folder / "summary.json", doc)
    figures = _Figures()
    page = _html(mission, segment, adjustment, doc, separation, figures)
    geopackage = lambda: write_geopackage(folder, mission, segment, adjustment, summary.set_aside)  # noqa: E731
    drawn = call_forked([geopackage, *figures.draws], workers)
    atomic_write_text(folder / "report.html", figures.put(page, drawn[1:]))
    return summary


def _html(
    mission: Mission,
    segment: SegmentResult,
    res: AdjustmentResult,
    summary: dict[str, Any],
    separation: Sequence[SeparationResult] = (),
    figures: _Figures | None = None,
) -> str:
    figs = figures if figures is not None else _Drawn()
    seps, corr, pairs = res.separations, res.corrections, summary["pass_pairs"]
    st = summary["separations"]
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>mmsqa QA report: "
        f"{html.escape(mission.config.project.name)}</title><style>{CSS}</style></head><body>",
        verdict_html(summary["verdict"]),
        f"<h1>QA report: {html.escape(mission.config.project.name)}</h1>",
        f"<p>Post-mission quality assurance and self-calibration (Kersting &amp; Friess 2016), "
        f"mmsqa {html.escape(summary['provenance']['versions']['mmsqa'])}. Project file "
        f"<code>{html.escape(str(mission.path))}</code>.</p>",
    ]
    # --- summary
    rows = []
    for role in ("control", "check"):
        s = st[role]
        if s["looks"]:
            rows.append(
                [
                    f"{role} points ({int(s['looks'])} looks)",
                    _fmt(s["rms_before"], 100),
                    _fmt(s["rms_after"], 100),
                    _fmt(s["mean_after"], 100),
                    _fmt(s["min_after"], 100),
                    _fmt(s["max_after"], 100),
                ]
            )
    for r in pairs:
        if r["group"] == "sensor pair":
            rows.append(
                [
                    f"tie planes, sensors {r['pair']}",
                    _fmt(r["rms_before_m"], 100, 2),
                    _fmt(r["rms_after_m"], 100, 2),
                    "",
                    "",
                    "",
                ]
            )
    a = summary["adjustment"]
    parts.append("<h2>Summary</h2>")
    parts.append(
        f"<p class='{'ok' if a['converged'] else 'warn'}'>The adjustment "
        f"{'converged' if a['converged'] else 'did not converge'} in {a['iterations']} iterations; "
        f"sigma0 {a['sigma0']:.3f} (a-posteriori point noise {1000 * a['point_sigma_a_posteriori_m']:.1f} mm), "
        f"redundancy {a['redundancy']:,}, {a['tie_planes']} tie planes."
        + (
            f" Variance components estimated from the residuals: a tie point's own error "
            f"{1000 * a['point_sigma_estimated_m']:.2f} mm, the error the points of one patch share "
            f"{1000 * a['patch_sigma_estimated_m']:.2f} mm; the standard deviations rest on them."
            if _finite(a["point_sigma_estimated_m"])
            else ""
        )
        + "</p>"
    )
    parts.append(
        _table(
            rows,
            ["separation [cm]", "RMS before", "RMS after", "mean after", "min after", "max after"],
        )
    )
    for w in summary["warnings"]:
        parts.append(f"<div class='warn'>{html.escape(w)}</div>")
    # --- segmentation
    parts.append("<h2>Trajectory segmentation (Figures 2–3)</h2>")
    parts.append(
        f"<p>{len(segment.segmentation.segments)} segments in {len(segment.segmentation.intervals)} laser-on "
        "intervals, split where the position RMS jumps; the strip shows where control is in reach.</p>"
    )
    seg_args = (segment.segmentation, mission.accuracy, segment.rows)
    kept = drawn_segmentation_pngs(*seg_args, segment_title(mission))
    for k, page in enumerate(segmentation_pages(segment.segmentation)):
        draw = (
            (lambda k=k: kept[k])
            if kept is not None
            else (lambda page=page: segmentation_png(*seg_args, page, segment_title(mission)))
        )
        parts.append(figs.add(draw, "segmentation"))
    # --- corrections over time
    parts.append("<h2>Estimated trajectory corrections (Figure 4)</h2>")
    if a.get("attitude"):
        parts.append(f"<p>Trajectory attitude: {html.escape(a['attitude'])}.</p>")
    if a.get("attitude_stretches") and _finite(a["attitude_stretches"][0][2]):
        parts.append(
            _table(
                [
                    [f"{s0:.1f}", f"{s1:.1f}", f"{s1 - s0:.1f}", f"{lv:.4f}", f"{hd:.4f}"]
                    for s0, s1, lv, hd in a["attitude_stretches"]
                ],
                [
                    "attitude estimated from [s]",
                    "to [s]",
                    "length [s]",
                    "largest roll/pitch RMS [deg]",
                    "largest heading RMS [deg]",
                ],
            )
        )
    parts.append(
        figs.add(
            lambda: qa_figures.position_corrections(corr, segment.segmentation),
            "position corrections",
        )
    )
    # --- separation
    if seps:
        parts.append("<h2>Separation to control (Figures 5–6)</h2>")
        parts.append(
            figs.add(lambda: qa_figures.separation_over_time(seps), "separation over time")
        )
        parts.append(
            figs.add(lambda: qa_figures.separation_histograms(seps), "separation histograms")
        )
    # --- check points
    parts.append("<h2>Independent check points (ASPRS Edition 2)</h2>")
    parts.append(
        "<p>Check points never enter the adjustment. Accuracy after the ASPRS Positional Accuracy "
        "Standards, Edition 2 (2023): RMSE<sub>H</sub> (radial) and RMSE<sub>V</sub> measured against the "
        "check points, their own survey RMSE, and the two combined in quadrature (the product's accuracy); "
        "RMSE<sub>3D</sub> of the combined. Targets measure all three components, points on vertical planes "
        "one horizontal component, points on horizontal planes the vertical. Looks set aside (listed below) "
        "are left out; the last line counts every look.</p>"
    )
    acc_rows: list[list[object]] = []
    acc = summary["accuracy"]
    for w, label in (("before", "before"), ("after", "after"), ("all looks", "after, every look")):
        d = acc[w]
        for part, fig in (("all", d), ("targets", d["targets"]), ("planes", d["planes"])):
            if part != "all" and w == "all looks":
                continue
            acc_rows.append(
                [
                    f"{label}: {part}",
                    int(fig["points"]),
                    int(fig["looks"]),
                    _fmt(fig["rmse_h_measured"], 100),
                    _fmt(fig["rmse_h_survey"], 100),
                    _fmt(fig["rmse_h"], 100),
                    _fmt(fig["rmse_v_measured"], 100),
                    _fmt(fig["rmse_v_survey"], 100),
                    _fmt(fig["rmse_v"], 100),
                    _fmt(fig["rmse_3d"], 100),
                ]
            )
    parts.append(
        _table(
            acc_rows,
            [
                "check points",
                "points",
                "looks",
                "RMSE_H measured [cm]",
                "survey [cm]",
                "RMSE_H [cm]",
                "RMSE_V measured [cm]",
                "survey [cm]",
                "RMSE_V [cm]",
                "RMSE_3D [cm]",
            ],
        )
    )
    # --- set aside
    parts.append("<h2>Set aside, and why</h2>")
    if summary["set_aside"]:
        parts.append(
            "<p>Control and check points, or single looks at them, left out of the figures: each on "
            "evidence that does not depend on its surveyed position (not located, its looks disagree with "
            "each other, removed by the adjustment as an outlier).</p>"
        )
        parts.append(
            _table(
                [
                    [
                        html.escape(r["id"]),
                        r["role"],
                        r["kind"],
                        html.escape(r["what"]),
                        html.escape(r["reason"]),
                    ]
                    for r in summary["set_aside"]
                ],
                ["point", "role", "kind", "what", "why"],
            )
        )
    else:
        parts.append("<p>Nothing.</p>")
    # --- pass pairs
    if pairs:
        parts.append("<h2>Pass to pass and sensor to sensor</h2>")
        parts.append(figs.add(lambda: qa_figures.pass_pairs(pairs), "pass pairs"))
        parts.append(
            _table(
                [
                    [
                        f"{r['group']} {r['pair']}",
                        r["tie_planes"],
                        _fmt(r["rms_before_m"], 1000),
                        _fmt(r["rms_after_m"], 1000),
                    ]
                    for r in pairs
                ],
                ["pair", "tie planes", "RMS before [mm]", "RMS after [mm]"],
            )
        )
    parts += _swath_section(summary["swath_separation"], separation, figs)
    # --- calibration
    parts.append("<h2>Calibration corrections and their precision</h2>")
    rows = []
    plan = res.layout.attitude_plan
    fixed = res.layout.sensor_index[0, 0] >= res.layout.size  # boresight not estimated
    absorbed = [0.0, 0.0, 0.0] if fixed else [math.degrees(a) for a in plan.absorbed]
    widened = {k: v for k, v in res.widened().items() if v > WIDENED}
    for name, s in summary["sensors"].items():
        for what, key, scale, digits, unit in (
            ("boresight", "boresight_deg", 1.0, 4, "deg"),
            ("lever arm", "lever_arm_m", 1000.0, 1, "mm"),
        ):
            for k, ax in enumerate("xyz"):
                std = s[key.replace("_deg", "_std_deg").replace("_m", "_std_m")][k]
                held = std is None or std != std  # a datum: no standard deviation
                mark = " †" if what == "boresight" and absorbed[k] > 0 else ""
                mark += " ‡" if f"{what} {ax} {name}" in widened else ""
                rows.append(
                    [
                        f"{name} {what} {ax}",
                        _fmt(s[key][k], scale, digits),
                        "common part held *" if held else _fmt(std, scale, digits) + mark,
                        unit,
                    ]
                )
        for what, key, std_key, scale, digits, unit in (
            ("range offset", "range_offset_m", "range_offset_std_m", 1000.0, 1, "mm"),
            ("scan scale", "scan_scale", "scan_scale_std", 1e6, 0, "ppm"),
            ("latency", "latency_s", "latency_std_s", 1000.0, 2, "ms"),
        ):
            if s.get(std_key):  # estimated
                rows.append(
                    [
                        f"{name} {what}",
                        _fmt(s[key], scale, digits),
                        _fmt(s[std_key], scale, digits),
                        unit,
                    ]
                )
    differences = res.datum_differences()
    for d in differences:
        rows.append(
            [d["parameter"], _fmt(d["value_m"], 1000.0, 1), _fmt(d["std_m"], 1000.0, 1), "mm"]
        )
    parts.append(_table(rows, ["parameter", "correction", "std", "unit"]))
    if res.layout.datum:
        parts.append(f"<p>* The common vertical lever arm is {html.escape(HELD_DATUM)}.</p>")
    if any(absorbed):
        accuracy = f"{absorbed[0]:.4f} deg roll and pitch, {absorbed[2]:.4f} deg heading"
        note = "A boresight's standard deviation " + absorbed_note(accuracy)
        parts.append(f"<p>† {html.escape(note)}.</p>")
    if widened:
        note = "A standard deviation marked so is " + widened_note(res.config.robust_block)
        largest = max(widened, key=widened.__getitem__)
        note += f" (up to {widened[largest]:.1f} times the model's, {largest})"
        parts.append(f"<p>‡ {html.escape(note)}.</p>")
    parts.append(f"<p>{PRECISION_CAVEAT}</p>")

    corr_rows = [
        r
        for r in group_correlations(res)
        if not (
            r["group_a"].split()[0] in ("position", "attitude")
            and r["group_b"].split()[0] in ("position", "attitude")
        )
    ][:12]
    parts.append("<p>Largest correlations between a calibration group and any other group:</p>")
    parts.append(
        _table(
            [
                [
                    html.escape(r["group_a"]),
                    html.escape(r["group_b"]),
                    f"{r['max_abs_correlation']:.2f}",
                ]
                for r in corr_rows
            ],
            ["group", "with", "|correlation|"],
        )
    )
    # --- noise and rounds
    parts += _noise_and_rounds(summary)
    # --- removed
    parts.append("<h2>Removed observations</h2>")
    if res.removed:
        parts.append(
            _table(
                [
                    [r.round, r.kind, html.escape(r.what), html.escape(r.reason)]
                    for r in res.removed
                ],
                ["round", "kind", "what", "why"],
            )
        )
    else:
        parts.append("<p>None.</p>")
    # --- map
    parts.append("<h2>Map of the residuals</h2>")
    parts.append(figs.add(lambda: qa_figures.residual_map(res, mission), "residual map"))
    if summary["inputs"]:
        parts.append("<h2>Inputs</h2>")
        parts.append(
            _table(
                [
                    [
                        html.escape(r["what"]),
                        f"<code>{html.escape(r['path'])}</code>",
                        f"{r['bytes']:,}",
                        f"<code>{r['sha256']}</code>",
                    ]
                    for r in summary["inputs"]
                ],
                ["input", "file", "bytes", "SHA-256"],
            )
        )
    parts.append(
        "<h2>Provenance</h2><pre>"
        + html.escape(json.dumps(summary["provenance"], indent=1))
        + "</pre>"
    )
    # a check a browser runs: every figure decoded and laid out (the report's tests read it)
    parts.append(
        "<p id='figures-check' style='color:#888;font-size:0.8em'></p><script>window.addEventListener('load',"
        "function(){var im=document.images,ok=0;for(var i=0;i<im.length;i++){if(im[i].complete&&"
        "im[i].naturalWidth>0&&im[i].getBoundingClientRect().width>0)ok++;}var top=document.elementFromPoint(60,40);"
        "var first=top&&top.closest('#verdict')?'verdict':'other';document.getElementById("
        "'figures-check').textContent='figures visible: '+ok+' of '+im.length+'; at the top: '+first;});"
        "</script>"
    )
    parts.append("</body></html>")
    return "\n".join(_kept_with_headings(parts))
