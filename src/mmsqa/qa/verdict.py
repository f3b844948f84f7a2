"""The verdict a QA manager signs: a pure function of what a run measured (its summary, as
``report/summary.json`` holds it) and the tolerances a contract states (``[qa]``).

* **red, untrustworthy**: the run cannot back any figure — no tie plane, no redundancy, no
  convergence, a model that does not fit (sigma0 far above 1), a calibration correction held
  by its prior while the data pull it several prior sigmas away, check points worse after the
  adjustment than before. The corrected files are not written (unless forced).
* **red, fails the tolerances**: the data improved, but RMSE_H, RMSE_V (ASPRS Edition 2, with
  the checkpoints' survey accuracy) or the relative accuracy between passes exceed ``[qa]``:
  on the tie planes, or as the swath separation on smooth ground (RMSDz) or facades
  (:mod:`mmsqa.qa.separation`, pairs with ``MIN_CELLS`` cells).
* **amber**: meets what was stated, with reasons to look: no tolerance given, fewer check
  points than ``min_check_points``, many looks set aside, a component or the relative accuracy
  not checked, a warning of the adjustment (what the data cannot determine).
* **green**: meets every stated tolerance, with enough check points and nothing to look at.

Never green by default: where something could not be checked, the verdict says so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from .settings import QaConfig

__all__ = ["Reason", "Verdict", "judge", "judge_strips", "STATUS_ORDER"]

Status = Literal["green", "amber", "red"]
STATUS_ORDER: tuple[Status, ...] = ("green", "amber", "red")
#: a check point's RMSE after the adjustment above this share of its RMSE before is "worse"
WORSE = 1.1
#: [deg] a tilt of the scan plane beyond this is no rotation of a mounting (a small-angle model)
ROTATION = 10.0


@dataclass(frozen=True)
class Reason:
    severity: Literal["amber", "red"]
    #: "untrustworthy" or "tolerance" (red), "note" (amber)
    kind: Literal["untrustworthy", "tolerance", "note"]
    text: str


@dataclass(frozen=True)
class Verdict:
    status: Status
    reasons: tuple[Reason, ...]

    @property
    def untrustworthy(self) -> bool:
        """Red because nothing the run found can be backed: no corrected files by default."""
        return any(r.kind == "untrustworthy" for r in self.reasons)

    def as_dict(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "untrustworthy": self.untrustworthy,
            "reasons": [
                {"severity": r.severity, "kind": r.kind, "text": r.text} for r in self.reasons
            ],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Verdict:
        return cls(
            d["status"], tuple(Reason(r["severity"], r["kind"], r["text"]) for r in d["reasons"])
        )

    def headline(self) -> str:
        if self.status == "green":
            return "GREEN: meets every stated tolerance"
        if self.status == "amber":
            return "AMBER: meets what was stated, with reasons to look"
        if self.untrustworthy:
            return "RED: untrustworthy, the run cannot back its figures"
        return "RED: fails the tolerances"


def _cm(v: float) -> str:
    return f"{100 * v:.1f} cm"


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


def judge(summary: Mapping[str, Any], cfg: QaConfig) -> Verdict:
    """The verdict on a run's summary (see the module docstring for the rules)."""
    reasons = _untrustworthy(summary, cfg) + _tolerances(summary, cfg) + _notes(summary, cfg)
    if any(r.severity == "red" for r in reasons):
        status: Status = "red"
    elif reasons:
        status = "amber"
    else:
        status = "green"
    order = {"untrustworthy": 0, "tolerance": 1, "note": 2}
    return Verdict(status, tuple(sorted(reasons, key=lambda r: order[r.kind])))


def _untrustworthy(s: Mapping[str, Any], cfg: QaConfig) -> list[Reason]:
    out: list[str] = []
    adj = s["adjustment"]
    if adj["tie_planes"] == 0:
        out.append(
            "no tie plane was found: nothing ties the passes and sensors together, and the "
            "corrections rest on the control alone. " + s.get("diagnosis", {}).get("planes", "")
        )
    if adj["redundancy"] <= 0:
        out.append(
            f"the adjustment has no redundancy ({adj['redundancy']}): nothing checks its result"
        )
    if not adj["converged"]:
        out.append(f"the adjustment did not converge in {adj['iterations']} iterations")
    if _finite(adj["sigma0"]) and adj["sigma0"] > cfg.max_sigma0:
        out.append(
            f"sigma0 is {adj['sigma0']:.2f} (above {cfg.max_sigma0:g}): the model does not fit the data "
            "(a calibration file that is not the one the points were made with, two scanners in one "
            "sensor group, point times that do not match the trajectory)"
        )
    for p in s.get("calibration", []):
        if p["prior_sigma"] > 0 and abs(p["value"]) > cfg.prior_pull * p["prior_sigma"]:
            out.append(
                f"{p['parameter']} is corrected by {p['value']:+.4g} {p['unit']}, {abs(p['value']) / p['prior_sigma']:.1f} "
                f"times its a-priori sigma ({p['prior_sigma']:.4g} {p['unit']}): the prior holds it back against "
                "the data; the nominal calibration is far off, or the data do not fit together"
            )
    out += _scan_geometry(s.get("scan_geometry", []), cfg.scan_plane_tolerance)
    acc = s.get("accuracy", {})
    before, after = acc.get("before"), acc.get("after")
    if before and after:
        for comp, name in (("h", "horizontal"), ("v", "vertical")):
            b, a = before[f"rmse_{comp}_measured"], after[f"rmse_{comp}_measured"]
            floor = (
                1.5 * after[f"rmse_{comp}_survey"] if _finite(after[f"rmse_{comp}_survey"]) else 0.0
            )
            if _finite(a) and _finite(b) and a > WORSE * b and a > floor:
                out.append(
                    f"the check points are worse after the adjustment than before ({name} RMSE {_cm(b)} -> "
                    f"{_cm(a)}): the corrections move the data away from the survey"
                )
    return [Reason("red", "untrustworthy", t) for t in out]


def _scan_geometry(files: list[Mapping[str, Any]], tol: float) -> list[str]:
    """Files whose recovered beams leave their scanner's scan plane (:mod:`mmsqa.planes.scangeometry`)."""
    out = []
    for g in files:
        name = g["file"].rsplit("/", 1)[-1]
        others = {k: v for k, v in g.get("other_sensors_mean_abs_deg", {}).items() if _finite(v)}
        best = min(others, key=others.__getitem__) if others else None
        if best is not None and others[best] < tol and others[best] < 0.1 * g["mean_abs_deg"]:
            out.append(
                f"{name}: its points fit the scan plane of {best} ({others[best]:.3f} deg off it) and not that of "
                f"{g['sensor']} ({g['mean_abs_deg']:.2f} deg): the file is in the wrong sensor group"
            )
        elif tol < g["tilt_deg"] < ROTATION and g["scatter_deg"] < 0.2 * g["tilt_deg"]:
            # a rotation of the scan plane explains the angles: another mounting than the file's
            out.append(
                f"{name}: the beams recovered with the calibration of {g['sensor']} leave its scan plane, turned by "
                f"{g['tilt_deg']:.2f} deg (scatter {g['scatter_deg']:.3f} deg about that): the calibration file is "
                "not the one the points were georeferenced with"
            )
        elif g["scatter_deg"] > tol or g["tilt_deg"] > tol:
            out.append(
                f"{name}: the beams recovered at the point times leave the scan plane of {g['sensor']} by "
                f"{g['mean_abs_deg']:.2f} deg on average, and no rotation of the plane explains it (scatter "
                f"{g['scatter_deg']:.2f} deg): the point times do not match the trajectory (a time offset, "
                "another trajectory)"
            )
    return out


def _classes(figures: Mapping[str, Any] | None, cfg: QaConfig) -> list[str]:
    """The accuracy classes of ``[qa]`` the check points' figures exceed."""
    out: list[str] = []
    for comp, limit, name in (
        ("h", cfg.horizontal_rmse, "RMSE_H"),
        ("v", cfg.vertical_rmse, "RMSE_V"),
    ):
        raw = (figures or {}).get(f"rmse_{comp}")  # None where summary.json holds null
        v = math.nan if raw is None else float(raw)
        if limit > 0 and _finite(v) and v > limit:
            assert figures is not None
            out.append(
                f"{name} {_cm(v)} (measured {_cm(figures[f'rmse_{comp}_measured'])}, survey "
                f"{_cm(figures[f'rmse_{comp}_survey'])}) exceeds the {_cm(limit)} class"
            )
    return out


def _swath_tolerance(s: Mapping[str, Any], cfg: QaConfig, when: str) -> list[str]:
    """Pairs whose swath separation ``when`` exceeds the relative tolerance."""
    out: list[str] = []
    for r in _swath_pairs(s, when) if cfg.relative_rmse > 0 else []:
        if r[f"rms_{when}_m"] > cfg.relative_rmse:
            name = "RMSDz" if r["surface"] == "ground" else "RMS"
            out.append(
                f"{r['group']} {r['pair']}: the swath separation on smooth {r['surface']} is "
                f"{_cm(r[f'rms_{when}_m'])} {name} over {r[f'cells_{when}']} cells, more than the "
                f"{_cm(cfg.relative_rmse)} relative tolerance"
            )
    return out


def _tolerances(s: Mapping[str, Any], cfg: QaConfig) -> list[Reason]:
    out: list[str] = _classes(s.get("accuracy", {}).get("after"), cfg)
    if cfg.relative_rmse > 0:
        for r in s.get("pass_pairs", []):
            if _finite(r["rms_after_m"]) and r["rms_after_m"] > cfg.relative_rmse:
                out.append(
                    f"{r['group']} {r['pair']} disagree by {_cm(r['rms_after_m'])} RMS on {r['tie_planes']} tie "
                    f"planes, more than the {_cm(cfg.relative_rmse)} relative tolerance"
                )
    out += _swath_tolerance(s, cfg, "after")
    return [Reason("red", "tolerance", t) for t in out]


#: a pair's swath separation is judged where it has this many smooth cells
MIN_CELLS = 30


def _swath_pairs(s: Mapping[str, Any], when: str = "after") -> list[Mapping[str, Any]]:
    """The swath separation's pairs measured ``when`` on enough cells."""
    rows = s.get("swath_separation", {}).get("pairs", [])
    return [r for r in rows if r[f"cells_{when}"] >= MIN_CELLS and _finite(r[f"rms_{when}_m"])]


def judge_strips(s: Mapping[str, Any], cfg: QaConfig) -> Verdict:
    """The verdict on strips delivered without a trajectory (:mod:`mmsqa.qa.strips`): at best
    amber (nothing could be calibrated); red where the check points as delivered or the swath
    separation exceed ``[qa]``; every thing not checked is a reason to look."""
    red = _classes(s.get("accuracy", {}).get("delivered"), cfg)
    red += _swath_tolerance(s, cfg, "before")
    notes = list(s.get("not_checked", [])) + _no_tolerance(cfg)
    if s.get("coverage", {}).get("check_points_given", 0):  # none given: not_checked says so
        notes += _few_check_points(s.get("accuracy", {}).get("delivered"), cfg)
    reasons = [Reason("red", "tolerance", t) for t in red] + [
        Reason("amber", "note", t) for t in notes
    ]
    return Verdict("red" if red else "amber", tuple(reasons))


def _no_tolerance(cfg: QaConfig) -> list[str]:
    if cfg.horizontal_rmse <= 0 and cfg.vertical_rmse <= 0 and cfg.relative_rmse <= 0:
        return [
            "no tolerance is stated in [qa] (horizontal_rmse, vertical_rmse, relative_rmse): the figures "
            "are reported, not judged"
        ]
    return []


def _few_check_points(figures: Mapping[str, Any] | None, cfg: QaConfig) -> list[str]:
    points = int((figures or {}).get("points", 0))
    if points < cfg.min_check_points:
        return [
            f"{points} check points were measured, fewer than the {cfg.min_check_points} a product accuracy "
            "assessment needs (ASPRS Edition 2)"
        ]
    return []


def _notes(s: Mapping[str, Any], cfg: QaConfig) -> list[Reason]:
    after = s.get("accuracy", {}).get("after") or {}
    out = _no_tolerance(cfg) + _few_check_points(after, cfg)
    for comp, limit, name in (
        ("h", cfg.horizontal_rmse, "horizontal"),
        ("v", cfg.vertical_rmse, "vertical"),
    ):
        if limit > 0 and not _finite(after.get(f"rmse_{comp}")):
            out.append(f"the {name} accuracy is not checked: no check point measures it")
    given = s.get("coverage", {}).get("check_points_given", 0)
    aside = s.get("coverage", {}).get("check_points_set_aside", 0)
    if given and aside / given > cfg.max_set_aside:
        out.append(
            f"{aside} of {given} check points are set aside ({aside / given:.0%}, more than "
            f"{cfg.max_set_aside:.0%}): see the list of what was set aside and why"
        )
    if not [
        r for r in s.get("pass_pairs", []) if r["group"] == "pass pair" and r["tie_planes"] > 0
    ] and not [r for r in _swath_pairs(s) if r["group"] == "pass pair"]:
        out.append(
            "relative accuracy not checked: no tie plane is seen in two passes (a single pass, or passes that "
            "share no surface)"
        )
    out += list(s.get("input_notes", []))
    out += list(s.get("warnings", []))
    return [Reason("amber", "note", t) for t in out]
