"""The simulated mission: formats, known truth and the georeferencing model on every point."""

import laspy
import numpy as np
import pytest

from mmsqa.core.georeference import georeference
from mmsqa.io.calibration import read_calibration
from mmsqa.io.control import read_control
from mmsqa.io.las import LasSource, xyz_of
from mmsqa.io.sbet import read_sbet
from mmsqa.runtime.pointstream import stream_points


def test_layout_and_formats(small_mission, mission):
    assert set(mission.files) == {"S1", "S2"}
    assert all(len(v) == 4 for v in mission.files.values())  # 4 passes per sensor
    with LasSource.open(mission.files["S1"][0]) as src:
        h = src.header
        assert (h.version.major, h.version.minor) == (1, 4) and h.point_format.id == 6
        assert src.adjusted_standard_time
        assert src.crs().crs.to_epsg() == 25832
        assert h.scales[0] == 0.001
    total = sum(LasSource.open(p).point_count for _, p in mission.all_files())
    assert 1_000_000 < total < 2_500_000  # small enough for the tests, dense enough for targets


def test_passes_in_both_directions_with_laser_off_gaps(truth):
    passes = truth["passes"]
    assert len(passes) >= 3
    assert {p["direction"] for p in passes} == {1, -1}
    gaps = [b["start"] - a["end"] for a, b in zip(passes, passes[1:], strict=False)]
    assert min(gaps) > 5.0


def test_inverse_then_forward_reproduces_every_point(mission):
    worst = 0.0
    n = 0
    for sensor, path in mission.all_files():
        for batch in stream_points(mission, sensor, path, chunk_size=200_000):
            x = georeference(batch.scanner, batch.pose(), mission.calibration[sensor])
            worst = max(worst, float(np.abs(x - batch.local).max()))
            n += len(x)
    assert n > 300_000
    assert worst < 1e-4  # 0.1 mm


def test_true_scanner_vectors_with_true_calibration_give_the_true_points(small_mission, mission):
    """The truth files: scanner vector + true trajectory + true calibration = true coordinates."""
    true_traj = read_sbet(small_mission / "truth" / "trajectory.sbet").in_frame(
        mission.frame, mission.point_crs.geodetic
    )
    true_cal = read_calibration(small_mission / "truth" / "calibration.toml")
    worst = 0.0
    for sensor, path in mission.all_files():
        tpath = small_mission / "truth" / "lidar" / path.name
        with LasSource.open(tpath) as src:
            for pts in src.chunks(200_000):
                t = mission.point_times(src, np.asarray(pts.gps_time))
                r = np.column_stack([pts.scanner_x, pts.scanner_y, pts.scanner_z])
                x = georeference(r, true_traj.pose_at(t), true_cal[sensor])
                xyz = xyz_of(pts)
                local = mission.frame.from_ecef(
                    mission.point_crs.to_ecef(xyz[:, 0], xyz[:, 1], xyz[:, 2])
                )
                worst = max(worst, float(np.abs(x - local).max()))
    assert worst < 1e-4


def test_delivered_points_are_off_by_the_simulated_errors(small_mission, mission, truth):
    """Delivered minus true: centimetres in good GNSS, up to about 30 cm in the outage."""
    outage = next(e for e in truth["episodes"] if e["kind"] == "outage")
    assert outage["peak_m"] == pytest.approx(0.30)
    seps, times = [], []
    for _, path in mission.all_files():
        a, b = laspy.read(path), laspy.read(small_mission / "truth" / "lidar" / path.name)
        assert len(a.points) == len(b.points)
        np.testing.assert_array_equal(a.gps_time, b.gps_time)
        seps.append(np.linalg.norm(xyz_of(a.points) - xyz_of(b.points), axis=1))
        with LasSource.open(path) as src:
            times.append(mission.point_times(src, np.asarray(a.gps_time)))
    sep, t = np.concatenate(seps), np.concatenate(times)
    inside = (t > outage["start"]) & (t < outage["end"])
    assert 0.2 < np.percentile(sep[inside], 99) < 0.45
    assert np.median(sep[~inside]) < 0.12
    assert np.median(sep[~inside]) > 0.01  # calibration and offsets do matter


def test_rms_shows_the_outage(mission, truth):
    outage = next(e for e in truth["episodes"] if e["kind"] == "outage")
    acc = mission.accuracy
    total = acc.total_position_rms
    inside = (acc.time > outage["start"] + 1) & (acc.time < outage["end"] - 1)
    assert total[inside].max() > 0.25
    assert np.median(total[~inside]) < 0.03


def test_nominal_calibration_has_the_stated_errors(small_mission, mission):
    true_cal = read_calibration(small_mission / "truth" / "calibration.toml")
    for name, nominal in mission.calibration.items():
        np.testing.assert_allclose(
            np.abs(nominal.lever_arm - true_cal[name].lever_arm), 0.02, atol=1e-6
        )
        np.testing.assert_allclose(
            np.degrees(np.abs(nominal.boresight - true_cal[name].boresight)), 0.05, atol=1e-7
        )


def test_recorded_trajectory_errors_match_the_truth(small_mission, mission):
    true_traj = read_sbet(small_mission / "truth" / "trajectory.sbet").in_frame(
        mission.frame, mission.point_crs.geodetic
    )
    rec = mission.local_trajectory
    err = rec.position - true_traj.position
    assert np.abs(err).max() < 0.4
    assert np.linalg.norm(err, axis=1).max() > 0.25
    # attitude is recorded without error in this preset
    d = np.einsum("nji,njk->nik", rec.rotation, true_traj.rotation)
    assert np.abs(d - np.eye(3)).max() < 1e-9


def test_scene_has_every_kind_of_surface(small_mission):
    import csv

    kinds = {r["kind"] for r in csv.DictReader((small_mission / "truth" / "surfaces.csv").open())}
    for k in (
        "road",
        "curb",
        "sidewalk",
        "facade",
        "recess",
        "side_wall",
        "pole",
        "crown",
        "car",
        "trunk",
    ):
        assert k in kinds
    assert {"canopy", "platform_top"} & kinds


def test_points_hit_clutter_and_vertical_and_horizontal_planes(small_mission):
    import csv

    kinds = {
        int(r["id"]): r["kind"]
        for r in csv.DictReader((small_mission / "truth" / "surfaces.csv").open())
    }
    t = laspy.read(small_mission / "truth" / "lidar" / "pass01_S1.laz")
    hit = {kinds[int(i)] for i in np.unique(np.asarray(t.surface_id))}
    assert {"road", "facade", "crown", "pole"} <= hit


def test_control_has_planes_targets_and_check_points(small_mission, mission):
    c = mission.control
    counts = c.counts()
    assert counts.get("plane/control", 0) >= 10 and counts.get("target/control", 0) >= 2
    assert sum(v for k, v in counts.items() if k.endswith("/check")) >= 2
    true = read_control(small_mission / "truth" / "control.csv")
    d = c.xyz - true.xyz
    assert 0.004 < d.std() < 0.02  # 1 cm survey noise
    # targets are seen by the lidar: truth points flagged with a target id exist
    seen = set()
    for _, path in mission.all_files():
        t = laspy.read(small_mission / "truth" / "lidar" / path.name)
        seen |= set(np.unique(np.asarray(t.target_id)).tolist())
    assert len(seen - {-1}) >= 2


def test_simulation_is_reproducible(tmp_path, small_mission):
    from mmsqa.simulate.mission import simulate
    from mmsqa.simulate.presets import preset

    cfg = preset("small").with_(
        legs=((40.0, 0.0, 0.01),), passes=2, control_planes=4, control_targets=1
    )
    a = simulate(tmp_path / "a", seed=3, config=cfg, show_progress=False)
    b = simulate(tmp_path / "b", seed=3, config=cfg, show_progress=False)
    assert a.point_count == b.point_count > 0
    assert (tmp_path / "a" / "lidar" / "pass01_S1.laz").read_bytes() == (
        tmp_path / "b" / "lidar" / "pass01_S1.laz"
    ).read_bytes()


def test_simulate_refuses_a_folder_that_is_not_empty(tmp_path):
    from mmsqa.errors import OutputError
    from mmsqa.simulate.mission import simulate

    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "keep.txt").write_text("mine")
    with pytest.raises(OutputError, match="the folder is not empty"):
        simulate(tmp_path / "x")
    assert (tmp_path / "x" / "keep.txt").read_text() == "mine"


def test_replace_only_a_simulated_mission(tmp_path):
    from mmsqa.errors import OutputError
    from mmsqa.simulate.mission import simulate
    from mmsqa.simulate.presets import preset

    cfg = preset("small").with_(
        legs=((30.0, 0.0, 0.01),), passes=2, control_planes=3, control_targets=1
    )
    first = simulate(tmp_path / "m", seed=1, config=cfg, show_progress=False)
    again = simulate(tmp_path / "m", seed=2, config=cfg, show_progress=False, replace=True)
    assert again.folder == first.folder and (tmp_path / "m" / "project.toml").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]  # no temporary folders left
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    with pytest.raises(
        OutputError, match="not a mission simulated by mmsqa; refusing to replace it"
    ):
        simulate(tmp_path / "mine", config=cfg, show_progress=False, replace=True)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"


def test_a_failed_simulation_leaves_nothing(tmp_path, monkeypatch):
    import mmsqa.simulate.mission as sim
    from mmsqa.simulate.presets import preset

    cfg = preset("small").with_(
        legs=((30.0, 0.0, 0.01),), passes=2, control_planes=3, control_targets=1
    )

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(sim, "_write_project", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        sim.simulate(tmp_path / "m", config=cfg, show_progress=False)
    assert list(tmp_path.iterdir()) == []
