"""Whole missions outside the defaults' class, with the defaults (issue 16): profile scanners
whose calibration carries a 5 degree heading error; and (issue 17) an INS whose attitude drifts
in the GNSS outage, and scanners whose time stamps are milliseconds off the INS's. Each is
simulated with its truth, run with `mmsqa run`'s procedure, and its corrected points or
calibration compared with the truth. Spinning sensors: test_missions_spinning.py."""

from __future__ import annotations

import pytest
from helpers import simulated_run

from mmsqa.project.mission import load_mission
from mmsqa.runtime.executors import LocalExecutor
from mmsqa.simulate.mission import simulate

pytestmark = pytest.mark.slow


def test_a_five_degree_heading_error_in_the_calibration_is_found(tmp_path_factory):
    """The small mission, its scanners' nominal heading 5 degrees off: the passes lie half a
    metre apart, a coarse round corrects the heading and the fine one ends where the mission
    without the error ends (7.6 mm RMS from the truth at seed 7)."""
    mission, result, err = simulated_run(tmp_path_factory, "heading", 7)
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

    mission, result, err = simulated_run(tmp_path_factory, "attitude", 7)
    s = result.summary
    outage = next(
        e
        for e in tomllib.loads((mission.root / "truth" / "truth.toml").read_text())["episodes"]
        if e["kind"] == "outage"
    )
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

    from mmsqa.adjustment.rounds import tie_and_adjust
    from mmsqa.adjustment.stage import adjust
    from mmsqa.runtime.executors import closing
    from mmsqa.segmentation.stage import segment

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
