"""Whole missions outside the defaults' class, with the defaults (issue 16): a 16-beam spinning
sensor (1.5 cm range noise) on a car and on a UAV, both on a fresh installation (mounting off by
1.5 degrees and 10 cm), simulated with their truth, run with `mmsqa run`'s procedure, and their
corrected points compared with the truth."""

from __future__ import annotations

import pytest
from helpers import simulated_run

pytestmark = pytest.mark.slow

RANGE_NOISE = 0.015  #: the spinning sensor's [m]
SURVEY = 0.01  #: the control's own error per coordinate [m]


@pytest.fixture(scope="module")
def spinning_car(tmp_path_factory):
    return simulated_run(tmp_path_factory, "spinning", 1, sparser=3.0)  # 2.2 M points


@pytest.fixture(scope="module")
def spinning_uav(tmp_path_factory):
    return simulated_run(tmp_path_factory, "uav", 1, legs=((90.0, 0.0, 0.010),))


@pytest.mark.parametrize("which", ["spinning_car", "spinning_uav"])
def test_a_spinning_sensor_on_a_fresh_installation_is_calibrated_with_the_defaults(which, request):
    """Pass to pass within 1.5 times the range noise; every point within 1.5 times the noise
    plus the control's own error of the truth (RMS 3-D); a coarse round first, because the
    passes lay tens of centimetres apart; the sensor's 16 beam cones recognised in every file."""
    mission, result, err = request.getfixturevalue(which)
    s = result.summary
    assert s.verdict.status != "red", [r.text for r in s.verdict.reasons]
    assert err.before > 0.2 and err.after < 1.5 * RANGE_NOISE + SURVEY, err.text()
    pairs = [p for p in s.pass_pairs if p["group"] == "pass pair"]
    assert pairs and all(p["rms_after_m"] < 1.5 * RANGE_NOISE for p in pairs)
    kinds = [r["kind"] for r in s.rounds]
    assert kinds[0] == "coarse" and kinds[-1] in ("fine", "widened")
    assert all(g["beams"] == 16 for g in s.scan_geometry)
    # the thresholds rose with the measured noise, and the point sigma with them
    assert all(n["cell_thickness"] > 0.012 for n in s.noise)
    assert result.adjustment.point_sigma > 0.005
