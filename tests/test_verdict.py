"""The verdict as a pure function of a run's summary and the [qa] tolerances: one test per rule,
on summaries made by hand (no mission needed)."""

from __future__ import annotations

import copy
import dataclasses

import pytest

from mmsqa.qa.settings import QaConfig
from mmsqa.qa.verdict import Verdict, judge

CONTRACT = QaConfig(
    horizontal_rmse=0.03, vertical_rmse=0.02, relative_rmse=0.01, min_check_points=30
)


def _figures(h: float, v: float, points: int = 40) -> dict:
    survey = 0.01
    return {
        "points": points,
        "looks": 3 * points,
        "rmse_h_measured": h,
        "rmse_h_survey": survey * 2**0.5,
        "rmse_h": (h**2 + 2 * survey**2) ** 0.5,
        "rmse_v_measured": v,
        "rmse_v_survey": survey,
        "rmse_v": (v**2 + survey**2) ** 0.5,
        "points_h": points,
        "points_v": points,
    }


def healthy() -> dict:
    """A summary that meets the contract: 40 check points, 1.2 / 0.8 cm after, passes agreeing."""
    return {
        "adjustment": {
            "tie_planes": 500,
            "redundancy": 20000,
            "converged": True,
            "iterations": 5,
            "sigma0": 0.9,
        },
        "calibration": [
            {"parameter": "boresight z S1", "unit": "deg", "value": 0.05, "prior_sigma": 0.5}
        ],
        "accuracy": {"before": _figures(0.12, 0.08), "after": _figures(0.012, 0.008)},
        "pass_pairs": [
            {
                "group": "pass pair",
                "pair": "1-2",
                "tie_planes": 300,
                "rms_before_m": 0.05,
                "rms_after_m": 0.004,
            }
        ],
        "coverage": {"check_points_given": 42, "check_points_set_aside": 2},
        "warnings": [],
    }


def _texts(v: Verdict) -> str:
    return " | ".join(r.text for r in v.reasons)


def test_a_healthy_run_against_a_contract_is_green():
    v = judge(healthy(), CONTRACT)
    assert v.status == "green" and v.reasons == () and not v.untrustworthy
    assert v.headline().startswith("GREEN")


def test_no_tolerance_is_at_best_amber():
    v = judge(healthy(), QaConfig())
    assert v.status == "amber" and "no tolerance is stated in [qa]" in _texts(v)


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda s: s["adjustment"].update(tie_planes=0), "no tie plane was found"),
        (lambda s: s["adjustment"].update(redundancy=0), "has no redundancy"),
        (lambda s: s["adjustment"].update(converged=False), "did not converge in 5 iterations"),
        (
            lambda s: s["adjustment"].update(sigma0=3.7),
            "sigma0 is 3.70 (above 3): the model does not fit",
        ),
        (lambda s: s["calibration"][0].update(value=4.5), "9.0 times its a-priori sigma"),
        (
            lambda s: s["accuracy"].update(after=_figures(0.15, 0.008)),
            "worse after the adjustment than before",
        ),
    ],
)
def test_what_cannot_be_backed_is_red_untrustworthy(change, words):
    s = copy.deepcopy(healthy())
    change(s)
    v = judge(s, CONTRACT)
    assert v.status == "red" and v.untrustworthy and words in _texts(v)
    assert v.reasons[0].kind == "untrustworthy"  # the worst first
    assert v.headline() == "RED: untrustworthy, the run cannot back its figures"


def test_a_diagnosis_travels_with_the_missing_tie_planes():
    s = copy.deepcopy(healthy())
    s["adjustment"]["tie_planes"] = 0
    s["diagnosis"] = {"planes": "the thinnest tenth of the cells are 42.0 mm thick"}
    assert "42.0 mm thick" in _texts(judge(s, CONTRACT))


@pytest.mark.parametrize(
    "after, pairs, words",
    [
        (
            _figures(0.012, 0.03),
            None,
            "RMSE_V 3.2 cm (measured 3.0 cm, survey 1.0 cm) exceeds the 2.0 cm class",
        ),
        (
            _figures(0.05, 0.008),
            None,
            "RMSE_H 5.2 cm (measured 5.0 cm, survey 1.4 cm) exceeds the 3.0 cm class",
        ),
        (
            None,
            0.02,
            "pass pair 1-2 disagree by 2.0 cm RMS on 300 tie planes, more than the 1.0 cm",
        ),
    ],
)
def test_what_exceeds_the_contract_is_red_but_trustworthy(after, pairs, words):
    s = copy.deepcopy(healthy())
    if after is not None:
        s["accuracy"]["after"] = after
    if pairs is not None:
        s["pass_pairs"][0]["rms_after_m"] = pairs
    v = judge(s, CONTRACT)
    assert v.status == "red" and not v.untrustworthy and words in _texts(v)
    assert v.headline() == "RED: fails the tolerances"


def test_the_survey_accuracy_counts_in_the_class():
    """1.8 cm measured is inside a 2 cm class, but not with the checkpoints' 1 cm survey error."""
    s = copy.deepcopy(healthy())
    s["accuracy"]["after"] = _figures(0.012, 0.018)
    assert judge(s, CONTRACT).status == "red"
    assert judge(s, dataclasses.replace(CONTRACT, vertical_rmse=0.021)).status == "green"


@pytest.mark.parametrize(
    "change, words",
    [
        (
            lambda s: s["accuracy"]["after"].update(points=12),
            "12 check points were measured, fewer than the 30",
        ),
        (
            lambda s: s["coverage"].update(check_points_set_aside=20),
            "20 of 42 check points are set aside (48%",
        ),
        (lambda s: s.update(pass_pairs=[]), "relative accuracy not checked"),
        (
            lambda s: s["accuracy"]["after"].update(rmse_v=float("nan")),
            "the vertical accuracy is not checked",
        ),
        (
            lambda s: s.update(
                warnings=["only 5% of the tie planes are seen from both driving directions"]
            ),
            "both driving directions",
        ),
    ],
)
def test_reasons_to_look_are_amber(change, words):
    s = copy.deepcopy(healthy())
    change(s)
    v = judge(s, CONTRACT)
    assert v.status == "amber" and words in _texts(v)


def test_the_verdict_round_trips_through_its_json():
    s = copy.deepcopy(healthy())
    s["adjustment"]["tie_planes"] = 0
    v = judge(s, CONTRACT)
    assert Verdict.from_dict(v.as_dict()) == v and v.as_dict()["untrustworthy"] is True


def _look(control, after, kind="plane", normal=(0.0, 0.0, 1.0), role="check"):
    import numpy as np

    from mmsqa.adjustment.check import Separation

    a = np.asarray(after, float)
    return Separation(control, f"P{control}", role, kind, 0, 0.0, np.asarray(normal), a, a, False)


def test_looks_that_disagree_with_each_other_are_set_aside():
    """The evidence is the looks' disagreement, not their surveyed value: with three looks the
    one off the others (another surface beside the point), with two both (which is right cannot
    be told); a target's looks the same in 3-D."""
    from mmsqa.adjustment.check import _exclude_other_surfaces

    seps = [
        _look(1, [0, 0, 0.004]),
        _look(1, [0, 0, -0.002]),
        _look(1, [0, 0, 0.16]),  # a curb top
        _look(2, [0, 0, 0.01]),
        _look(2, [0, 0, -0.07]),  # two looks 8 cm apart
        _look(3, [0.01, 0, 0.0], kind="target"),
        _look(3, [0.0, 0.01, 0.0], kind="target"),
        _look(3, [0.12, 0.05, 0.0], kind="target"),  # another bright patch
        _look(4, [0, 0, 0.3]),
    ]  # one look alone: nothing to tell it by
    out = _exclude_other_surfaces(seps, 0.05)
    aside = [(s.control, bool(s.excluded)) for s in out]
    assert aside == [
        (1, False),
        (1, False),
        (1, True),
        (2, True),
        (2, True),
        (3, False),
        (3, False),
        (3, True),
        (4, False),
    ]
    assert "another surface: 15.6 cm off the other looks of P1" in out[2].excluded
    assert "its two looks disagree by 8.0 cm" in out[3].excluded
    assert "another bright patch than the target" in out[7].excluded


def _swath(rms_after: float, cells_after: int = 500, surface: str = "ground") -> dict:
    return {
        "pairs": [
            {
                "group": "pass pair",
                "pair": "1-2",
                "surface": surface,
                "cells_before": 500,
                "rms_before_m": 0.05,
                "cells_after": cells_after,
                "rms_after_m": rms_after,
            }
        ]
    }


@pytest.mark.parametrize(
    "surface, words",
    [
        (
            "ground",
            "pass pair 1-2: the swath separation on smooth ground is 1.5 cm RMSDz over 500 cells",
        ),
        (
            "facade",
            "pass pair 1-2: the swath separation on smooth facade is 1.5 cm RMS over 500 cells",
        ),
    ],
)
def test_a_swath_separation_beyond_the_relative_tolerance_is_red(surface, words):
    s = copy.deepcopy(healthy())
    s["swath_separation"] = _swath(0.015, surface=surface)
    v = judge(s, CONTRACT)
    assert v.status == "red" and not v.untrustworthy and words in _texts(v)
    # within the tolerance, or on too few cells to judge: green
    s["swath_separation"] = _swath(0.006)
    assert judge(s, CONTRACT).status == "green"
    s["swath_separation"] = _swath(0.015, cells_after=12)
    assert judge(s, CONTRACT).status == "green"


def test_a_swath_separation_between_passes_checks_the_relative_accuracy_without_tie_planes():
    s = copy.deepcopy(healthy())
    s["pass_pairs"] = []
    assert "relative accuracy not checked" in _texts(judge(s, CONTRACT))
    s["swath_separation"] = _swath(0.004)
    assert judge(s, CONTRACT).status == "green"
