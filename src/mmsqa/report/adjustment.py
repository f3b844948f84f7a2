"""Outputs of the adjust stage.

* ``adjustment.toml``: the summary a surveyor reads first: convergence, sigma0, the calibration
  corrections with their standard deviations, residuals per observation group before and after,
  control and check points, removed observations, warnings;
* ``parameters.csv``: every estimated parameter with its value, standard deviation and prior;
  a parameter whose common part is a datum (the vertical lever arms) has no standard deviation
  and says so, and the differences the data determine follow as rows of their own;
* ``correlations.csv``: the largest correlation between every two parameter groups that an
  observation or a prior term links;
* ``trajectory-corrections.csv``: the position and attitude corrections every 0.5 s of laser-on
  time, with the position's standard deviation (the paper's Figure 4);
* ``separations.csv``: every look at every control and check point, before and after;
* ``removed.csv``: every removed observation and why;
* ``corrections.npz``: the corrections, for ``mmsqa apply``.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ..adjustment.result import HELD_DATUM, AdjustmentResult, absorbed_note, widened_note
from ..io.serialize import write_csv, write_toml
from ..segmentation.segments import Segmentation

__all__ = ["write_adjust_outputs", "group_correlations", "parameter_rows"]

UNITS = {
    "boresight": ("deg", np.degrees(1.0)),
    "lever": ("m", 1.0),
    "range": ("m", 1.0),
    "scan": ("-", 1.0),
    "latency": ("s", 1.0),
    "position": ("m", 1.0),
    "attitude": ("deg", np.degrees(1.0)),
}


#: a standard deviation widened by more than this is said to be (:mod:`mmsqa.adjustment.sandwich`)
WIDENED = 1.005


def group_correlations(result: AdjustmentResult) -> list[dict[str, Any]]:
    """The largest absolute correlation between the parameters of every two groups that an
    observation or a prior term links (the covariance holds no other entries, see
    :mod:`mmsqa.adjustment.sparse`; the calibration is linked to every group)."""
    cov = result.covariance
    rows_i, cols_i, values = cov.pairs()
    sd = cov.std
    corr = np.abs(values / (sd[rows_i] * sd[cols_i]))
    names = list(dict.fromkeys(result.layout.groups))
    index = {g: i for i, g in enumerate(names)}
    code = np.array([index[g] for g in result.layout.groups])
    ga, gb = code[rows_i], code[cols_i]
    first = np.where(ga <= gb, rows_i, cols_i)  # the parameter of the group listed first
    second = np.where(ga <= gb, cols_i, rows_i)
    lo, hi = np.minimum(ga, gb), np.maximum(ga, gb)
    keep = lo != hi
    pair = lo[keep] * len(names) + hi[keep]
    order = np.lexsort((-corr[keep], pair))  # by pair of groups, the largest first
    pair, at = np.unique(pair[order], return_index=True)
    pick = np.flatnonzero(keep)[order[at]]
    out = [
        {
            "group_a": names[p // len(names)],
            "group_b": names[p % len(names)],
            "max_abs_correlation": float(corr[k]),
            "parameter_a": result.layout.names[first[k]],
            "parameter_b": result.layout.names[second[k]],
        }
        for p, k in zip(pair, pick, strict=True)
    ]
    out.sort(key=lambda r: -r["max_abs_correlation"])
    return out


def parameter_rows(result: AdjustmentResult) -> list[dict[str, Any]]:
    """Every parameter: value, standard deviation, prior and whether the data determine it;
    a datum (the common vertical lever arm) has no standard deviation, and the differences the
    data determine follow it."""
    lay = result.layout
    std = result.std
    datum = set(lay.datum)
    absorbed = np.sqrt(lay.absorbed_variance())
    widened = result.widened()
    rows = []
    for i, (name, group) in enumerate(zip(lay.names, lay.groups, strict=True)):
        unit, scale = UNITS[group.split()[0]]
        held = i in datum
        determined = "estimated"
        if held:
            determined = "relative: common part " + HELD_DATUM
        elif absorbed[i] > 0:
            accuracy = f"{np.degrees(absorbed[i]):.4f} deg"
            determined = "estimated; its standard deviation " + absorbed_note(accuracy)
        if not held and widened.get(name, 1.0) > WIDENED:
            block = result.config.robust_block
            determined += f"; its standard deviation {widened[name]:.2f} times the model's, "
            determined += widened_note(block)
        rows.append(
            {
                "parameter": name,
                "group": group,
                "unit": unit,
                "value": result.theta[i] * scale,
                "std": None if held else std[i] * scale,
                "prior_sigma": lay.sigma[i] * scale,
                "determined": determined,
            }
        )
    for d in result.datum_differences():
        rows.append(
            {
                "parameter": d["parameter"],
                "group": "lever arm differences",
                "unit": "m",
                "value": d["value_m"],
                "std": d["std_m"],
                "prior_sigma": None,
                "determined": "estimated (a difference of the rows above)",
            }
        )
    return rows


def write_adjust_outputs(
    result: AdjustmentResult, folder: Path, segmentation: Segmentation
) -> None:
    """Write every output of the adjustment into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_csv(folder / "parameters.csv", parameter_rows(result))
    write_csv(folder / "correlations.csv", group_correlations(result))
    corrections = result.corrections
    times = np.concatenate(
        [np.arange(a, b, 0.5) for a, b in segmentation.intervals] or [np.zeros(0)]
    )
    dp, sp, da = (
        corrections.position_at(times),
        corrections.position_std_at(times),
        corrections.attitude_at(times),
    )
    iv = corrections.spline.interval_of(times) + 1
    write_csv(
        folder / "trajectory-corrections.csv",
        [
            {
                "time": t,
                "interval": int(k),
                "de_m": p[0],
                "dn_m": p[1],
                "du_m": p[2],
                "std_e_m": s[0],
                "std_n_m": s[1],
                "std_u_m": s[2],
                "droll_e_deg": np.degrees(a[0]),
                "dpitch_n_deg": np.degrees(a[1]),
                "dheading_u_deg": np.degrees(a[2]),
            }
            for t, k, p, s, a in zip(times, iv, dp, sp, da, strict=True)
        ],
    )
    write_csv(
        folder / "separations.csv",
        [
            {
                "id": s.id,
                "role": s.role,
                "kind": s.kind,
                "file": s.file,
                "time": s.time,
                "used": s.used,
                "before_e_m": s.before[0],
                "before_n_m": s.before[1],
                "before_u_m": s.before[2],
                "before_m": float(np.linalg.norm(s.before)),
                "after_e_m": s.after[0],
                "after_n_m": s.after[1],
                "after_u_m": s.after[2],
                "after_m": float(np.linalg.norm(s.after)),
                "excluded": s.excluded,
            }
            for s in result.separations
        ],
    )
    write_csv(
        folder / "removed.csv",
        [
            {"round": r.round, "kind": r.kind, "what": r.what, "reason": r.reason}
            for r in result.removed
        ],
        ["round", "kind", "what", "reason"],
    )
    corrections.save(folder / "corrections.npz")

    summary = asdict(result.summary())
    doc: dict[str, Any] = {
        "adjustment": {k: v for k, v in summary.items() if k not in ("residuals", "warnings")}
    }
    # a boresight's standard deviation includes the INS's attitude where it is held
    absorbed = np.append(np.degrees(np.sqrt(result.layout.absorbed_variance())), 0.0)
    doc["sensors"] = {}
    for (name, e), index in zip(
        result.sensor_estimates().items(), result.layout.sensor_index, strict=True
    ):
        doc["sensors"][name] = {k: v for k, v in asdict(e).items() if k != "name"}
        if e.held:
            doc["sensors"][name]["held"] = {h: HELD_DATUM for h in e.held}
        if (ins := absorbed[index[0:3]]).any():
            doc["sensors"][name]["boresight_std_includes_ins_attitude_deg"] = ins.tolist()
    if widened := result.widened():  # empty unless [adjust] robust_precision
        doc["robust_precision"] = {
            "block_s": result.config.robust_block,
            "note": "each calibration standard deviation over the stochastic model's (>= 1): "
            + widened_note(result.config.robust_block),
            "std_over_model": widened,
        }
    if differences := result.datum_differences():
        doc["lever_arm_differences"] = {
            d["parameter"]: {"value_m": d["value_m"], "std_m": d["std_m"]} for d in differences
        }
    doc["residuals"] = {
        g: {"rms_before_m": d["before"], "rms_after_m": d["after"]}
        for g, d in summary["residuals"].items()
    }
    doc["separations"] = {role: result.separation_stats(role) for role in ("control", "check")}
    by_round = defaultdict(list)
    for r in result.removed:
        by_round[r.round].append(f"{r.kind}: {r.what}: {r.reason}")
    doc["removed"] = {f"round_{k}": v for k, v in sorted(by_round.items())}
    doc["warnings"] = {"messages": list(result.warnings)}
    write_toml(folder / "adjustment.toml", doc, "# mmsqa adjustment: the summary. Units: m, deg.")
