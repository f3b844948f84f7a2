"""Outputs of the adjust stage.

* ``adjustment.toml``: the summary a surveyor reads first: convergence, sigma0, the calibration
  corrections with their standard deviations, residuals per observation group before and after,
  control and check points, removed observations, warnings;
* ``parameters.csv``: every estimated parameter with its value, standard deviation and prior;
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
from pathlib import Path

import numpy as np

from ..io.atomic import atomic_write_text
from .accuracy import rms
from .tables import write_table

__all__ = ["write_adjust_outputs", "group_residuals", "group_correlations"]

UNITS = {"boresight": ("deg", np.degrees(1.0)), "lever": ("m", 1.0), "range": ("m", 1.0),
         "scan": ("-", 1.0), "position": ("m", 1.0), "attitude": ("deg", np.degrees(1.0))}  # fmt: skip


def group_residuals(result, before) -> dict[str, dict[str, float]]:  # noqa: ANN001
    """RMS residual per observation group, before (no corrections) and after [m]."""
    prob = result.problem
    out: dict[str, dict[str, float]] = {}
    for when, ne in (("before", before), ("after", result.normals)):
        tie = [
            s.residual
            for g, s in zip(prob.planes, ne.planes, strict=True)
            if s is not None and g.control < 0
        ]
        ctrl = [s.survey_residual for g, s in zip(prob.planes, ne.planes, strict=True)
                if s is not None and g.control >= 0]  # fmt: skip
        tgt = [np.linalg.norm(r) for r in ne.targets if r is not None]
        out.setdefault("tie plane points", {})[when] = (
            rms(np.concatenate(tie)) if tie else float("nan")
        )
        out.setdefault("control on planes", {})[when] = rms(np.array(ctrl))
        out.setdefault("control targets (3-D)", {})[when] = rms(np.array(tgt))
    return out


def group_correlations(result) -> list[dict]:  # noqa: ANN001
    """The largest absolute correlation between the parameters of every two groups that an
    observation or a prior term links (the covariance holds no other entries, see
    :mod:`mmsqa.adjust.sparse`; the calibration is linked to every group)."""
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
    out = [{"group_a": names[p // len(names)], "group_b": names[p % len(names)],
            "max_abs_correlation": float(corr[k]), "parameter_a": result.layout.names[first[k]],
            "parameter_b": result.layout.names[second[k]]}
           for p, k in zip(pair, pick, strict=True)]  # fmt: skip
    out.sort(key=lambda r: -r["max_abs_correlation"])
    return out


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "nan" if not np.isfinite(v) else repr(float(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _table(name: str, items: dict) -> str:
    lines = [f"[{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in items.items()]
    return "\n".join(lines) + "\n"


def write_adjust_outputs(folder: Path, result, before, seps, corrections, segmentation) -> dict:  # noqa: ANN001
    """Write every output; return the summary (also in ``adjustment.toml``)."""
    from ..adjust.check import summary

    lay = result.layout
    std = result.std
    rows = []
    for i, (name, group) in enumerate(zip(lay.names, lay.groups, strict=True)):
        unit, scale = UNITS[group.split()[0]]
        rows.append({"parameter": name, "group": group, "unit": unit, "value": result.theta[i] * scale,
                     "std": std[i] * scale, "prior_sigma": lay.sigma[i] * scale})  # fmt: skip
    write_table(folder / "parameters.csv", rows)
    write_table(folder / "correlations.csv", group_correlations(result))
    times = np.concatenate(
        [np.arange(a, b, 0.5) for a, b in segmentation.intervals] or [np.zeros(0)]
    )
    dp, sp, da = (
        corrections.position_at(times),
        corrections.position_std_at(times),
        corrections.attitude_at(times),
    )
    iv = corrections.spline.interval_of(times) + 1
    write_table(folder / "trajectory-corrections.csv", [
        {"time": t, "interval": int(k), "de_m": p[0], "dn_m": p[1], "du_m": p[2], "std_e_m": s[0],
         "std_n_m": s[1], "std_u_m": s[2], "droll_e_deg": np.degrees(a[0]), "dpitch_n_deg": np.degrees(a[1]),
         "dheading_u_deg": np.degrees(a[2])}
        for t, k, p, s, a in zip(times, iv, dp, sp, da, strict=True)])  # fmt: skip
    write_table(folder / "separations.csv", [
        {"id": s.id, "role": s.role, "kind": s.kind, "file": s.file, "time": s.time, "used": s.used,
         "before_e_m": s.before[0], "before_n_m": s.before[1], "before_u_m": s.before[2],
         "before_m": float(np.linalg.norm(s.before)), "after_e_m": s.after[0], "after_n_m": s.after[1],
         "after_u_m": s.after[2], "after_m": float(np.linalg.norm(s.after)), "excluded": s.excluded} for s in seps])  # fmt: skip
    write_table(folder / "removed.csv", [{"round": r.round, "what": r.what, "reason": r.reason}
                                         for r in result.removed], ["round", "what", "reason"])  # fmt: skip
    corrections.save(folder / "corrections.npz")

    summary_ = {
        "converged": result.converged, "iterations": len(result.iterations),
        "rounds": max([r.round for r in result.removed], default=0) + 1,
        "sigma0": result.sigma0, "redundancy": result.redundancy,
        "point_sigma_a_posteriori_m": result.sigma0 * result.problem.point_sigma,
        "parameters": lay.size, "tie_planes": sum(g.control < 0 for g in result.problem.planes),
        "tie_planes_removed": sum(g.control < 0 and g.removed for g in result.problem.planes),
    }  # fmt: skip
    text = "# mmsqa adjustment: the summary. Units: m, deg.\n\n" + _table("adjustment", summary_)
    for s, name in enumerate(corrections.sensors):
        v, e = corrections.sensor[s], corrections.sensor_std[s]
        text += "\n" + _table(f"sensors.{name}", {
            "boresight_deg": list(np.degrees(v[0:3])), "boresight_std_deg": list(np.degrees(e[0:3])),
            "lever_arm_m": list(v[3:6]), "lever_arm_std_m": list(e[3:6]),
            "range_offset_m": float(v[6]), "range_offset_std_m": float(e[6]),
            "scan_scale": float(v[7]), "scan_scale_std": float(e[7])})  # fmt: skip
    res = group_residuals(result, before)
    for g, d in res.items():
        text += "\n" + _table(
            f'residuals."{g}"', {"rms_before_m": d["before"], "rms_after_m": d["after"]}
        )
    sums = {}
    for role in ("control", "check"):
        sums[role] = summary(seps, role)
        text += "\n" + _table(f"separation.{role}", sums[role])
    by_group = defaultdict(list)
    for r in result.removed:
        by_group[r.round].append(f"{r.what}: {r.reason}")
    text += "\n" + _table("removed", {f"round_{k}": v for k, v in sorted(by_group.items())})
    text += "\n" + _table("warnings", {"messages": result.warnings})
    atomic_write_text(folder / "adjustment.toml", text)
    return {**summary_, "residuals": res, "separation": sums, "warnings": result.warnings}
