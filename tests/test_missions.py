"""Whole missions outside the defaults' class, with the defaults (issue 16): a 16-beam spinning
sensor (1.5 cm range noise) on a car and on a UAV, both on a fresh installation (mounting off by
1.5 degrees and 10 cm), and profile scanners whose calibration carries a 5 degree heading error;
and (issue 17) an INS whose attitude drifts in the GNSS outage, and scanners whose time stamps
are milliseconds off the INS's. Each is simulated with its truth, run with `mmsqa run`'s
procedure, and its corrected points or calibration compared with the truth."""

from __future__ import annotations

import dataclasses

import pytest

from mmsqa.mission import load_mission
from mmsqa.parallel import LocalExecutor
from mmsqa.pipeline import run
from mmsqa.simulate.evaluate import point_errors
from mmsqa.simulate.mission import simulate
from mmsqa.simulate.presets import preset

pytestmark = pytest.mark.slow

RANGE_NOISE = 0.015  #: the spinning sensor's [m]
SURVEY = 0.01  #: the control's own error per coordinate [m]


def _run(tmp_path_factory, name: str, seed: int, sparser: float = 2.0, **changes):
    cfg = preset(name)
    # a spinning sensor fires ``sparser`` times less often (a lighter mission, the same geometry)
    scanners = tuple(
        dataclasses.replace(s, angle_step_deg=sparser * s.angle_step_deg) for s in cfg.scanners
    )
    if cfg.scanners[0].beams_deg:
        changes.setdefault("scanners", scanners)
    folder = tmp_path_factory.mktemp(name) / "mission"
    sim = simulate(folder, seed=seed, config=cfg.with_(**changes), show_progress=False)
    mission = load_mission(sim.project)
    result = run(mission, executor=LocalExecutor(2))
    corrected = None if result.applied is None else result.folder / "corrected" / "lidar"
    return mission, result, point_errors(mission, corrected)


@pytest.fixture(scope="module")
def spinning_car(tmp_path_factory):
    return _run(tmp_path_factory, "spinning", 1, sparser=3.0)  # 2.2 M points


@pytest.fixture(scope="module")
def spinning_uav(tmp_path_factory):
    return _run(tmp_path_factory, "uav", 1, legs=((90.0, 0.0, 0.010),))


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


def test_a_five_degree_heading_error_in_the_calibration_is_found(tmp_path_factory):
    """The small mission, its scanners' nominal heading 5 degrees off: the passes lie half a
    metre apart, a coarse round corrects the heading and the fine one ends where the mission
    without the error ends (7.6 mm RMS from the truth at seed 7)."""
    mission, result, err = _run(tmp_path_factory, "heading", 7)
    s = result.summary
    assert s.verdict.status == "green", [r.text for r in s.verdict.reasons]
    assert s.rounds[0]["kind"] == "coarse"
    for name, e in s.sensors.items():
        assert abs(abs(e.boresight_deg[2]) - 5.0) < 0.05, (name, e.boresight_deg)
    assert err.before > 0.3 and err.after < 0.008, err.text()


def test_an_attitude_drift_in_the_outage_is_corrected_with_the_defaults(tmp_path_factory):
    """The small mission with an INS whose heading drifts 0.03 degrees in the outage (roll and
    pitch 0.01), as its SMRMSG shows: the default ``attitude = "auto"`` estimates attitude
    corrections over that stretch alone, the report says so, and every point ends within 8 mm
    RMS 3-D of the truth (7.7 mm at seed 7; 7.8 held everywhere, 7.8 estimated everywhere)."""
    import tomllib

    mission, result, err = _run(tmp_path_factory, "attitude", 7)
    s = result.summary
    outage = next(e for e in tomllib.loads((mission.root / "truth" / "truth.toml").read_text())["episodes"]
                  if e["kind"] == "outage")  # fmt: skip
    (stretch,) = s.adjustment.attitude_stretches
    assert outage["start"] <= stretch[0] < stretch[1] <= outage["end"]
    assert s.adjustment.attitude.startswith("estimated over 1 stretch(es)")
    report = (result.folder / "report" / "report.html").read_text()
    assert "attitude estimated from [s]" in report and s.adjustment.attitude in report
    assert s.verdict.status == "green", [r.text for r in s.verdict.reasons]
    assert err.before > 0.05 and err.after < 0.008, err.text()


def test_a_latency_is_recovered_where_the_street_turns_and_warned_of_when_not_estimated(
    tmp_path_factory,
):
    """A zigzag street, its scanners stamping their points 3 and -2 ms off the INS's time; with
    ``[adjust] latency = true`` each latency is recovered within 2.5 of its standard deviation,
    which is under 0.5 ms (at seed 7: -2.88 and 2.02 ms for -3 and 2, std 0.08 ms). With the
    defaults (latency off) the adjustment warns of each, within 1 ms (-2.55 and 1.75 ms), and
    says what to set; the small mission, with no latency, gets no such warning (0.00-0.02 ms
    probed, std 0.07 ms: test_outputs_of_a_run's verdict is green)."""
    import tomllib

    from mmsqa.parallel import closing
    from mmsqa.rounds import tie_and_adjust
    from mmsqa.stages import adjust, segment

    folder = tmp_path_factory.mktemp("latency") / "mission"
    sim = simulate(folder, seed=7, preset_name="latency", show_progress=False)
    mission = load_mission(sim.project).with_settings(adjust={"latency": True})
    errors = tomllib.loads((folder / "truth" / "truth.toml").read_text())["calibration_errors"]
    seg = segment(mission).segmentation
    with closing(LocalExecutor(2)) as ex:
        cal = tie_and_adjust(mission, seg, executor=ex)
    adj = cal.adjustment
    for name, e in adj.sensor_estimates().items():
        want = -errors[name]["time_stamp_error_s"]
        assert 0 < e.latency_std_s < 0.0005, (name, e.latency_std_s)
        assert abs(e.latency_s - want) < 2.5 * e.latency_std_s, (name, e.latency_s, want)
    assert not [w for w in adj.warnings if "latency" in w]
    plain = load_mission(sim.project)
    assert not plain.config.adjust.latency
    # the same tie planes (the settings that differ are the adjustment's), adjusted as delivered
    assert [r.kind for r in cal.rounds] == ["fine"]
    adj = adjust(plain, cal.tie_planes, seg)
    for name in adj.sensor_estimates():
        (said,) = [w for w in adj.warnings if f"time latency of {name} of" in w]
        ms = float(said.split(f"time latency of {name} of ")[1].split(" ms")[0])
        assert abs(ms / 1000 + errors[name]["time_stamp_error_s"]) < 0.001, said
        assert "Set [adjust] latency = true" in said
