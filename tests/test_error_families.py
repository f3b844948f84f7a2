"""The trajectory error processes the adjustment does not assume (mmsqa.simulate.errors): each
has the shape it claims, and the default process is untouched (test_run's recorded outputs)."""

from __future__ import annotations

import numpy as np
import pytest

from mmsqa.simulate.errors import FAMILIES, family_errors
from mmsqa.simulate.presets import SimulationConfig

TIME = np.arange(0.0, 240.0, 0.01)
PASSES = [(5.0, 55.0), (65.0, 115.0), (125.0, 175.0), (185.0, 235.0)]
#: driving north-east, then back
TRAVEL = np.where(
    ((TIME // 60) % 2 == 0)[:, None], [np.sqrt(0.5), np.sqrt(0.5)], [-np.sqrt(0.5), -np.sqrt(0.5)]
)


def _errors(family, seed=3, **changes):
    cfg = SimulationConfig(error_process=family, **changes)
    return family_errors(cfg, TIME, PASSES, TRAVEL, np.random.default_rng(seed))


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_gives_finite_errors_and_an_accuracy_at_least_the_base(family):
    e = _errors(family)
    for a in (e.position, e.rms, e.attitude, e.attitude_rms):
        assert a.shape == (TIME.size, 3) and np.isfinite(a).all()
    assert (e.rms >= np.asarray(SimulationConfig().base_rms) - 1e-12).all()


def test_no_error_is_no_error():
    e = _errors("none")
    assert not e.position.any() and not e.attitude.any() and e.episodes == []


def test_an_ins_drift_runs_along_the_track_and_recovers_smoothly_after_the_outage():
    e = _errors("ins-drift")
    (outage,) = e.episodes
    cfg = SimulationConfig()
    offset = e.position[0]  # the solution's constant offset, before the outage
    drift = e.position - offset
    k = int(np.argmax(np.linalg.norm(drift, axis=1)))
    along, cross = TRAVEL[k], np.array([-TRAVEL[k][1], TRAVEL[k][0]])
    assert abs(drift[k, :2] @ along) > 2.0 * abs(drift[k, :2] @ cross)
    assert 0.6 * cfg.outage_peak <= np.linalg.norm(drift[k]) <= cfg.outage_peak + 1e-9
    # continuous with its slope: no step between samples anywhere, the RMS no jump either
    assert np.abs(np.diff(drift, axis=0)).max() < 0.002
    assert np.abs(np.diff(e.rms, axis=0)).max() < 0.002
    # it peaks at the end of the GNSS outage and is gone by the end of its tail
    assert outage.start < TIME[k] < outage.end
    after = TIME > outage.end
    assert np.abs(drift[after]).max() < 0.001 * cfg.outage_peak


def test_multipath_jumps_are_steps_of_two_to_six_seconds():
    e = _errors("multipath-jumps")
    assert 3 <= len(e.episodes) <= 6
    for ep in e.episodes:
        assert ep.kind == "multipath" and 2.0 <= ep.end - ep.start <= 6.0
        assert 0.03 <= ep.peak <= 0.08
        inside = (TIME > ep.start + 0.2) & (TIME < ep.end - 0.2)
        assert (e.rms[inside] >= 0.7 * ep.peak - 1e-12).all()


def test_a_pass_offset_is_constant_over_each_pass_and_differs_between_passes():
    e = _errors("pass-offset")
    means = []
    for a, b in PASSES:
        inside = (TIME >= a) & (TIME <= b)
        assert np.ptp(e.position[inside], axis=0).max() < 1e-12
        means.append(e.position[inside][0])
    assert np.ptp(np.array(means), axis=0).max() > 0.005
    assert np.allclose(e.rms, SimulationConfig().base_rms)  # the RMS does not show it


def test_the_wanders_are_slow_and_of_their_stated_size():
    walks = [_errors("random-walk", seed, offset_sigma=0.0).position for seed in range(8)]
    pooled = np.vstack(walks)
    sd = pooled.std(axis=0)
    assert np.allclose(sd[:2], 0.015, rtol=0.5) and np.isclose(sd[2], 0.02, rtol=0.5)
    walk = _errors("random-walk").position
    assert np.abs(np.diff(walk, axis=0)).max() < 0.002  # slow: no jumps at 100 Hz
    heading = np.degrees(
        np.concatenate([_errors("attitude-wander", seed).attitude[:, 2] for seed in range(8)])
    )
    assert np.isclose(heading.std(), 0.005, rtol=0.5)
    # inside the stated attitude RMS (a survey-grade INS's 0.015 deg of heading)
    assert np.abs(heading).max() < 3 * SimulationConfig().base_attitude_rms_deg[2]


def test_a_heading_drift_comes_with_the_outage_and_the_attitude_rms_grows_with_it():
    e = _errors("heading-drift")
    (outage,) = e.episodes
    k = int(np.argmax(np.abs(e.attitude[:, 2])))
    assert np.isclose(abs(np.degrees(e.attitude[k, 2])), 0.03, rtol=1e-3)
    assert outage.start < TIME[k] < outage.end
    assert e.attitude_rms[k, 2] > np.radians(0.03)


def test_the_mixture_holds_every_part_smaller():
    e = _errors("mixture")
    kinds = {ep.kind for ep in e.episodes}
    assert kinds == {"outage", "multipath"} and e.attitude.any()
    (outage,) = [ep for ep in e.episodes if ep.kind == "outage"]
    assert outage.peak <= 0.6 * SimulationConfig().outage_peak + 1e-12


def test_an_unknown_process_is_refused_with_the_choices():
    with pytest.raises(ValueError, match="unknown error process 'gauss'.*ins-drift"):
        _errors("gauss")


def test_one_seed_gives_every_family_the_same_scene_calibration_control_and_noise(tmp_path):
    """The families draw from a stream of their own: a family's run and its floor differ only in
    the trajectory error (paired comparisons in the Monte Carlo)."""
    import tomllib

    import laspy

    from mmsqa.simulate.mission import simulate
    from mmsqa.simulate.presets import preset

    cfg = preset("small").with_(
        legs=((40.0, 0.0, 0.01),), passes=2, control_planes=4, control_targets=1
    )
    runs = {
        f: simulate(tmp_path / f, seed=3, config=cfg.with_(error_process=f), show_progress=False)
        for f in ("none", "ins-drift")
    }
    a, b = (tmp_path / f for f in runs)
    assert (a / "control.csv").read_text() == (b / "control.csv").read_text()
    assert (a / "calibration.toml").read_text() == (b / "calibration.toml").read_text()
    truth = [tomllib.loads((m / "truth" / "truth.toml").read_text()) for m in (a, b)]
    assert truth[0]["passes"] == truth[1]["passes"]
    ta, tb = (laspy.read(m / "truth" / "lidar" / "pass01_S1.laz") for m in (a, b))
    np.testing.assert_array_equal(ta.xyz, tb.xyz)  # the same true points, the same noise
    # the outage is on pass 2
    da, db = (laspy.read(m / "lidar" / "pass02_S1.laz") for m in (a, b))
    assert np.abs(da.xyz - db.xyz).max() > 0.05  # and only the trajectory error between
