"""The block adjustment against the simulator's truth (small preset, seed 7: two sensors, four
passes in alternating directions, a 30 cm GNSS outage, 0.05 deg boresight and 2 cm lever-arm
errors, 5 mm range noise, control with 1 cm survey noise).

The figures these tests assert are measured and recorded in the issue notes.
"""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest
from helpers import adjusted as adjusted_written
from helpers import planes_written, small_problem
from scipy.spatial.transform import Rotation

from mmsqa.adjustment.data import AdjustmentData
from mmsqa.adjustment.model import Layout, PointSet, point_rows
from mmsqa.adjustment.settings import AdjustConfig
from mmsqa.adjustment.spline import TrajectorySpline
from mmsqa.adjustment.stage import adjust
from mmsqa.core.rotation import euler_zyx
from mmsqa.io.calibration import read_calibration
from mmsqa.io.sbet import read_sbet
from mmsqa.segmentation.segments import segment_mission

#: every test here runs a stage or more on the simulated mission
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def adjusted(mission, samples, segmentation, tmp_path_factory):
    return adjusted_written(mission, samples, segmentation, tmp_path_factory.mktemp("adjust"))


def _calibration_errors(mission, small_mission, stage):
    """Estimated minus true correction, per sensor: lever arm [m] (3) and boresight [deg] (3)."""
    true = read_calibration(small_mission / "truth" / "calibration.toml")
    out = {}
    for name in stage.corrections.sensors:
        c = stage.corrections.sensor_correction(name)
        nominal = mission.calibration[name]
        want_db = Rotation.from_matrix(true[name].matrix @ nominal.matrix.T).as_rotvec()
        got_db = Rotation.from_matrix(euler_zyx(c.boresight)).as_rotvec()
        out[name] = (
            c.lever_arm - (true[name].lever_arm - nominal.lever_arm),
            np.degrees(got_db - want_db),
        )
    return out


def _true_position_correction(mission, small_mission, t):
    """The simulated trajectory errors as the data can see them: true minus recorded position,
    with the vertical lever-arm error common to the sensors moved into the height (a level
    vehicle cannot tell them apart; the adjustment holds the mean vertical lever-arm correction
    at zero, lever_arm_vertical = "relative")."""
    truth = read_sbet(small_mission / "truth" / "trajectory.sbet")
    truth = truth.in_frame(mission.frame, mission.point_crs.geodetic)
    out = truth.pose_at(t).position - mission.local_trajectory.pose_at(t).position
    true = read_calibration(small_mission / "truth" / "calibration.toml")
    common = np.mean([true[s].lever_arm[2] - mission.calibration[s].lever_arm[2] for s in true])
    out[:, 2] -= common
    return out


def test_calibration_is_recovered(mission, small_mission, adjusted):
    err = _calibration_errors(mission, small_mission, adjusted)
    lever = np.array([e[0] for e in err.values()])
    bore = np.array([e[1] for e in err.values()])
    assert np.abs(lever[:, :2]).max() < 0.005  # horizontal lever arm to 5 mm
    # the vertical lever arm common to both sensors is what a level vehicle cannot tell from the
    # trajectory height: only the difference between the sensors is estimated
    assert abs(lever[0, 2] - lever[1, 2]) < 0.005
    assert abs(adjusted.corrections.sensor[:, 5].mean()) < 1e-4
    assert np.abs(bore[:, :2]).max() < 0.005  # roll and pitch of the mounting to 0.005 deg
    # heading: on this 200 m corridor its standard deviation is 0.0045 deg (0.005 deg moves a
    # point by 0.9 mm at 10 m); the city mission, with longer ranges, gets 0.0012 deg. Within
    # three of the standard deviations the data give it (the simulated INS makes no attitude
    # error, so the boresight's as a calibration, with the INS's 0.015 deg in it, would be loose)
    heading_std = np.degrees(adjusted.result.sensor_data_std()[:, 2])
    assert np.all(np.abs(bore[:, 2]) < 3 * heading_std) and np.abs(bore[:, 2]).max() < 0.015


def test_trajectory_corrections_follow_the_simulated_errors(
    mission, small_mission, adjusted, segmentation
):
    t = np.concatenate([np.arange(a, b, 0.1) for a, b in segmentation.intervals])
    want = _true_position_correction(mission, small_mission, t)
    got = adjusted.corrections.position_at(t)
    before = np.sqrt((want**2).sum(axis=1).mean())
    after = np.sqrt(((got - want) ** 2).sum(axis=1).mean())
    assert before > 0.05 and after < 0.015  # the outage included


def test_points_and_check_points(mission, small_mission, adjusted, samples):
    import laspy

    layout, theta = adjusted.result.layout, adjusted.result.theta
    sensor_of_file = np.array([layout.sensors.index(s) for s in samples.file_sensor])
    pts = PointSet.build(
        samples.tie_r,
        samples.tie_t,
        sensor_of_file[samples.tie_file],
        mission.local_trajectory,
        layout.spline,
    )
    x, _, _ = point_rows(layout, theta, pts, adjusted.result.calibration, derivatives=False)
    truth = np.zeros_like(x)
    for k, (_, path) in enumerate(mission.all_files()):
        sel = samples.tie_file == k
        tf = laspy.read(small_mission / "truth" / "lidar" / path.name)
        i = samples.tie_index[sel]
        truth[sel] = mission.point_crs.to_local(mission.frame, tf.x[i], tf.y[i], tf.z[i])
    rms = lambda d: float(np.sqrt((d**2).sum(axis=1).mean()))  # noqa: E731
    assert rms(samples.tie_xyz - truth) > 0.05 and rms(x - truth) < 0.015
    checks = [s for s in adjusted.separations if s.role == "check" and s.kind == "plane"]
    assert len(checks) >= 8
    after = np.sqrt(np.mean([np.linalg.norm(s.after) ** 2 for s in checks]))
    before = np.sqrt(np.mean([np.linalg.norm(s.before) ** 2 for s in checks]))
    assert after < 0.02 and after < 0.5 * before


def test_sigma0_and_precision_are_honest(mission, small_mission, adjusted):
    """The a-posteriori point noise (sigma0 times the estimated component) is the point-to-plane
    noise (5 mm range noise seen at an angle), and the standard deviations the data give match
    the actual calibration errors (the simulated INS makes no attitude error: a boresight's as a
    calibration, with the INS's stated accuracy in it, is tested apart)."""
    res = adjusted.result
    assert 0.002 < res.summary().point_sigma_a_posteriori_m < 0.005
    err = _calibration_errors(mission, small_mission, adjusted)
    z = []
    for s, name in enumerate(adjusted.corrections.sensors):
        std = adjusted.result.sensor_data_std()[s]
        lever, bore = err[name]
        z += list(lever[:2] / std[3:5]) + list(bore / np.degrees(std[0:3]))
    ratio = float(np.sqrt(np.mean(np.square(z))))
    assert 0.5 < ratio < 2.0


def test_outputs_are_written(adjusted):
    f = adjusted.folder
    for name in (
        "adjustment.toml",
        "parameters.csv",
        "correlations.csv",
        "trajectory-corrections.csv",
        "separations.csv",
        "removed.csv",
        "corrections.npz",
        "adjust-run.toml",
    ):
        assert (f / name).stat().st_size > 0, name
    import tomllib

    summary = tomllib.loads((f / "adjustment.toml").read_text())
    assert summary["adjustment"]["converged"] is True
    assert set(summary["sensors"]) == {"S1", "S2"}


def test_corrections_file_round_trip(adjusted, tmp_path):
    from mmsqa.adjustment.corrections import Corrections

    back = Corrections.load(adjusted.folder / "corrections.npz")
    t = np.linspace(*adjusted.corrections.spline.intervals[1], 50)
    np.testing.assert_array_equal(back.position_at(t), adjusted.corrections.position_at(t))
    np.testing.assert_array_equal(back.sensor, adjusted.corrections.sensor)
    bad = tmp_path / "bad.npz"
    np.savez(bad, x=np.zeros(3))
    from mmsqa.errors import InputError

    with pytest.raises(InputError, match="not an mmsqa corrections file"):
        Corrections.load(bad)
    old = tmp_path / "old.npz"
    np.savez(old, format=np.array("mmsqa-corrections-1"))
    with pytest.raises(InputError, match="another version of mmsqa.*Run `mmsqa adjust` again"):
        Corrections.load(old)


def test_sparse_covariance_equals_the_dense_inverse(mission, samples, segmentation):
    """The normal equations are factored sparse and the covariance is the selected inverse: on
    its pattern, and in the calibration's whole columns, it equals the dense inverse; so do the
    position's standard deviations at any time."""
    from mmsqa.adjustment.corrections import Corrections
    from mmsqa.adjustment.solve import normal_equations
    from mmsqa.adjustment.sparse import Factor

    prob = small_problem(mission, samples, segmentation)
    lay = prob.layout
    ne = normal_equations(prob, np.zeros(lay.size))
    dense = np.linalg.inv(ne.matrix.toarray())
    cov = Factor(ne.matrix).covariance(lay.calibration_index)
    sd = np.sqrt(np.diag(dense))
    np.testing.assert_allclose(cov.diagonal, np.diag(dense), rtol=1e-9)
    rows, cols, values = cov.pairs()
    assert len(values) > 5 * lay.size  # the pattern holds far more than the diagonal
    np.testing.assert_allclose(
        values / (sd[rows] * sd[cols]), dense[rows, cols] / (sd[rows] * sd[cols]), atol=1e-9
    )
    for k in lay.calibration_index:
        np.testing.assert_allclose(
            cov.columns[int(k)], dense[:, k], rtol=1e-9, atol=1e-9 * sd[k] * sd.max()
        )
    # every pair of parameters that one tie plane links is on the pattern
    g = next(g for g in prob.planes if g.control < 0)
    linked = np.unique(g.points.cols[g.points.cols < lay.size])
    assert not np.isnan(cov.block(linked)).any()
    t = np.linspace(*lay.spline.intervals[0], 200)
    sparse = Corrections.from_result(lay, np.zeros(lay.size), cov).position_std_at(t)
    cols_t, vals = lay.spline.basis(t)
    for ax in range(3):
        idx = lay.position + 3 * cols_t + ax
        want = np.sqrt(
            np.einsum("mi,mij,mj->m", vals, dense[idx[:, :, None], idx[:, None, :]], vals)
        )
        np.testing.assert_allclose(sparse[:, ax], want, rtol=1e-9)


def test_trajectory_prior_is_the_bias_plus_the_process(mission, segmentation):
    """The sparse prior with its explicit bias parameters gives the coefficients, once the bias
    is eliminated, the covariance ``sb^2 1 1^T + D R D`` of a mission-wide bias plus a unit
    Ornstein-Uhlenbeck process scaled by the accuracy file's RMS at each coefficient's time."""
    from mmsqa.adjustment.prior import rms_at, trajectory_prior

    cfg = mission.config.adjust
    spline = TrajectorySpline.from_segmentation(segmentation)
    info = trajectory_prior(spline, mission.accuracy, "position", cfg).toarray()
    n = spline.size
    assert info.shape == (3 * n + 3, 3 * n + 3)
    coefficients = np.linalg.inv(info)[: 3 * n, : 3 * n]
    g = np.array([np.mean(spline.support_knots(j)) for j in range(n)])
    sig = rms_at(mission.accuracy, "position", g, cfg)
    corr = np.exp(-np.abs(g[:, None] - g[None, :]) / cfg.prior_correlation)
    for ax in range(3):
        want = cfg.prior_bias**2 + sig[:, ax, None] * corr * sig[None, :, ax]
        got = coefficients[ax::3, ax::3]
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-12)
    assert np.abs(coefficients[0::3, 1::3]).max() < 1e-12  # the axes are independent
    no_bias = trajectory_prior(
        spline, mission.accuracy, "position", dataclasses.replace(cfg, prior_bias=0.0)
    )
    assert no_bias.shape == (3 * n, 3 * n)


def test_point_rows_derivatives_match_finite_differences(mission, samples, segmentation):
    """d x / d theta of the adjustment's point model (sensor, spline position and attitude
    coefficients) at non-zero parameters, against central differences."""
    cfg = AdjustConfig(range_offset=True, scan_scale=True, attitude=True, latency=True)
    spline = TrajectorySpline.from_segmentation(segmentation)
    sensors = tuple(sorted(set(samples.file_sensor.tolist())))
    layout = Layout.build(sensors, spline, cfg, mission.accuracy)
    rng = np.random.default_rng(3)
    theta = rng.normal(0.0, 1.0, layout.size) * layout.sigma * 0.5
    sel = rng.choice(len(samples.tie_t), 40, replace=False)
    sof = np.array([sensors.index(s) for s in samples.file_sensor])
    pts = PointSet.build(
        samples.tie_r[sel],
        samples.tie_t[sel],
        sof[samples.tie_file[sel]],
        mission.local_trajectory,
        spline,
    )
    cal = {s: mission.calibration[s] for s in sensors}
    x, cols, jac = point_rows(layout, theta, pts, cal)
    dense = np.zeros((len(sel), 3, layout.size + 1))
    for k in range(cols.shape[1]):
        np.add.at(dense, (np.arange(len(sel)), slice(None), cols[:, k]), jac[:, :, k])
    for j in range(layout.size):
        h = 1e-3 * layout.sigma[j]
        tp, tm = theta.copy(), theta.copy()
        tp[j] += h
        tm[j] -= h
        fd = (
            point_rows(layout, tp, pts, cal, False)[0] - point_rows(layout, tm, pts, cal, False)[0]
        ) / (2 * h)
        np.testing.assert_allclose(
            dense[:, :, j], fd, atol=1e-6 * max(1.0, np.abs(fd).max()), err_msg=layout.names[j]
        )


def test_attitude_auto_estimates_where_the_accuracy_file_says_the_ins_drifts(mission, segmentation):
    """``attitude = "auto"``: with the small mission's accuracy file (a survey-grade INS) the
    attitude is held everywhere; with its heading RMS raised fourfold over 6 s, the coefficients
    whose support reaches those 6 s are estimated, with the prior of the full model restricted to
    them (the held ones conditioned to zero) and no mission-wide attitude bias; true estimates
    all with the bias, false none."""
    from mmsqa.adjustment.attitude import plan_attitude
    from mmsqa.adjustment.prior import trajectory_prior

    spline = TrajectorySpline.from_segmentation(segmentation)
    cfg = AdjustConfig()
    acc = mission.accuracy
    held = plan_attitude(spline, acc, cfg)
    assert not held.any and held.reason.startswith("held everywhere: the attitude RMS stays below")
    a, b = segmentation.intervals[1]
    t0 = 0.5 * (a + b) - 3.0
    raised = acc.attitude_rms.copy()
    inside = (acc.time >= t0) & (acc.time <= t0 + 6.0)
    raised[inside, 2] *= 4.0
    drifting = dataclasses.replace(acc, attitude_rms=raised)
    plan = plan_attitude(spline, drifting, cfg)
    (stretch,) = plan.stretches
    assert abs(stretch.start - t0) <= 1.0 and abs(stretch.end - t0 - 6.0) <= 1.0
    assert plan.reason.startswith("estimated over 1 stretch(es)")
    for j in range(spline.size):
        k = spline.interval_of_coefficient(j)
        knots = spline.knots[k][j - spline.first[k] : j - spline.first[k] + 4]
        assert plan.estimated[j] == (knots[0] < stretch.end and knots[-1] > stretch.start)
    layout = Layout.build(("S1", "S2"), spline, cfg, drifting)
    keep = np.flatnonzero(plan.estimated)
    assert sum(n.startswith("attitude") for n in layout.names) == 3 * keep.size
    full = trajectory_prior(spline, drifting, "attitude", cfg, bias_on=False).toarray()
    sel = (3 * keep[:, None] + np.arange(3)).ravel()
    block = layout.prior.toarray()[layout.attitude :, layout.attitude :]
    np.testing.assert_array_equal(block, full[np.ix_(sel, sel)])
    every = Layout.build(("S1", "S2"), spline, AdjustConfig(attitude=True), drifting)
    assert sum(n.startswith("attitude") for n in every.names) == 3 * spline.size + 3
    none = Layout.build(("S1", "S2"), spline, AdjustConfig(attitude=False), drifting)
    assert none.attitude < 0 and not any(n.startswith("attitude") for n in none.names)
    theta = np.zeros(layout.size)
    theta[layout.attitude :] = 1e-4
    coef = layout.attitude_coefficients(theta)
    assert (coef[plan.estimated] == 1e-4).all() and (coef[~plan.estimated] == 0).all()


def test_a_boresight_is_known_only_as_well_as_the_ins_holds_its_attitude(
    mission, segmentation, adjusted
):
    """Where the attitude is held, an attitude error common to the mission cannot be told from a
    boresight common to the sensors: the INS's stated accuracy in good GNSS (the median RMS over
    the laser-on time) enters every boresight's standard deviation as a calibration, about the
    body x, y (roll/pitch) and z (heading) axes, in parameters.csv and corrections.npz; the
    covariance keeps what the data determine. With the attitude estimated everywhere (its
    mission-wide bias in the normal equations) nothing is added."""
    from mmsqa.adjustment.attitude import plan_attitude

    spline = TrajectorySpline.from_segmentation(segmentation)
    plan = plan_attitude(spline, mission.accuracy, AdjustConfig())
    level, heading = plan.typical
    assert plan.absorbed == (level, level, heading)
    assert np.degrees(heading) == pytest.approx(0.015, rel=0.05)  # the small preset's INS
    assert plan_attitude(spline, mission.accuracy, AdjustConfig(attitude=True)).absorbed == (
        0.0,
        0.0,
        0.0,
    )
    unstated = plan_attitude(spline, None, AdjustConfig()).absorbed
    assert unstated == pytest.approx((np.radians(AdjustConfig().attitude_sigma),) * 3)

    res = adjusted.result
    bore = res.layout.sensor_index[:, 0:3]
    data = np.sqrt(res.covariance.diagonal[bore])
    want = np.sqrt(data**2 + np.square(res.layout.attitude_plan.absorbed))
    np.testing.assert_allclose(res.std[bore], want)
    np.testing.assert_allclose(res.corrections.sensor_std[:, 0:3], want)
    assert (want[:, 2] >= heading).all() and (data[:, 2] < heading).all()
    rows = {r["parameter"]: r for r in csv.DictReader(open(adjusted.folder / "parameters.csv"))}
    assert float(rows["boresight z S1"]["std"]) == pytest.approx(np.degrees(want[0, 2]), abs=1e-4)
    assert "the INS" in rows["boresight z S1"]["determined"]
    # the lever arms take nothing from the attitude
    lever = res.layout.sensor_index[:, 3:5]
    np.testing.assert_allclose(res.std[lever], np.sqrt(res.covariance.diagonal[lever]))


def test_tie_samples_file_is_checked(tmp_path):
    from mmsqa.errors import InputError

    bad = tmp_path / "tie-samples.npz"
    np.savez(bad, tie_xyz=np.zeros((1, 3)))
    with pytest.raises(InputError, match="not a tie-samples file"):
        AdjustmentData.load(bad)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="cannot read the tie samples"):
        AdjustmentData.load(tmp_path / "junk.npz")


def test_unknown_adjust_key_is_an_error(tmp_path):
    from mmsqa.errors import ConfigError
    from mmsqa.project.loader import load_project

    p = tmp_path / "project.toml"
    p.write_text("[adjust]\nboresight_sigmaa = 0.1\n")
    with pytest.raises(ConfigError, match="boresight_sigmaa"):
        load_project(p)


def test_fixed_groups_stay_fixed(mission, samples, segmentation):

    cfg = dataclasses.replace(mission.config.adjust, lever_arm=False, attitude=False, max_rounds=1)
    res = adjust(mission, samples, segmentation, cfg)
    assert not any(n.startswith("lever") or n.startswith("attitude") for n in res.layout.names)
    for s in range(len(res.layout.sensors)):
        assert np.all(res.layout.sensor_correction(res.theta, s).lever_arm == 0.0)


def _plant(samples: AdjustmentData, mission):
    """Three false tie planes (two parallel surfaces 8-40 cm apart joined into one) and a control
    point surveyed 12 cm off its surface."""
    from mmsqa.planes.fit import fit_plane

    ids = np.unique(samples.tie_plane)
    fits = {}
    for p in ids:
        x = samples.tie_xyz[samples.tie_plane == p]
        fits[p] = fit_plane(len(x), x.sum(0), x.T @ x)
    plane = samples.tie_plane.copy()
    merged, used = [], set()
    for p in ids:
        for q in ids:
            if p >= q or p in used or q in used or len(merged) == 3:
                continue
            a, b = fits[p], fits[q]
            gap = abs(a.normal @ (b.centroid - a.centroid))
            near = np.linalg.norm((b.centroid - a.centroid)[:2]) < 15.0
            if abs(a.normal @ b.normal) > np.cos(np.radians(1.0)) and 0.08 < gap < 0.4 and near:
                plane[plane == q] = p
                merged.append(int(p))
                used |= {p, q}
    assert len(merged) == 3
    ctrl = samples.control_local.copy()
    c = next(
        i
        for i in range(len(ctrl))
        if samples.control_role[i] == "control"
        and samples.control_kind[i] == "plane"
        and (samples.look_control == i).sum() >= 2
    )
    normal = samples.look_normal[samples.look_control == c][0]
    ctrl[c] += 0.12 * normal
    planted = dataclasses.replace(samples, tie_plane=plane, control_local=ctrl)
    return planted, merged, str(samples.control_ids[c])


def test_planted_outliers_are_removed_and_the_figures_hold(
    mission, small_mission, samples, segmentation, tmp_path
):
    planted, merged, bad = _plant(samples, mission)
    stage = adjusted_written(mission, planted, segmentation, tmp_path)
    whats = [r.what for r in stage.result.removed]
    assert {"control", "tie plane"} <= {r.kind for r in stage.result.removed}
    assert f"control {bad}" in whats
    # every false plane is removed whole, or the points of its second surface as stray points
    # (what is left lies on one surface)
    for p in merged:
        plane = next(x for x in stage.result.planes if x.label == f"tie plane {p}")
        assert plane.removed or np.sqrt(np.mean(plane.after.residual**2)) < 0.01, p
    assert sum(f"tie plane {p}" in whats for p in merged) >= 2
    # nothing else of that kind: the good control and the true tie planes stay
    kinds = [r.kind for r in stage.result.removed]
    assert kinds.count("control") == 1  # a look on another surface may go, by its own kind
    assert kinds.count("tie plane") <= len(merged) + 2
    err = _calibration_errors(mission, small_mission, stage)
    lever = np.array([e[0] for e in err.values()])
    bore = np.array([e[1] for e in err.values()])
    assert np.abs(lever[:, :2]).max() < 0.005 and np.abs(bore[:, :2]).max() < 0.005
    t = np.concatenate([np.arange(a, b, 0.1) for a, b in segmentation.intervals])
    want = _true_position_correction(mission, small_mission, t)
    got = stage.corrections.position_at(t)
    assert np.sqrt(((got - want) ** 2).sum(axis=1).mean()) < 0.015


def test_one_direction_ambiguity_is_flagged(tmp_path_factory, adjusted):
    """All passes one way: the lever-arm/offset ambiguity is reported, not silently solved; with
    passes both ways (the main mission) it is not."""
    from mmsqa.project.mission import load_mission
    from mmsqa.simulate.mission import simulate
    from mmsqa.simulate.presets import preset

    out = tmp_path_factory.mktemp("oneway") / "mission"
    simulate(
        out, seed=7, config=preset("small").with_(one_direction=True, passes=3), show_progress=False
    )
    m = load_mission(out)
    seg = segment_mission(m)
    planes = planes_written(m, out / "planes", seg, workers=2)
    stage = adjusted_written(m, planes.samples, seg, out / "adjust")
    flagged = [w for w in stage.result.warnings if "both driving directions" in w]
    assert flagged and "lever arms" in flagged[0]
    assert not any("both driving directions" in w for w in adjusted.result.warnings)


def test_attitude_corrections_when_switched_on(mission, small_mission, samples, segmentation):
    """With attitude estimated too (the simulated attitude has no error) the points still come
    out right and the attitude corrections stay within their precision of zero."""

    cfg = dataclasses.replace(mission.config.adjust, attitude=True)
    res = adjust(mission, samples, segmentation, cfg)
    att = res.layout.attitude_coefficients(res.theta)
    sd = res.layout.attitude_coefficients(res.std)
    assert att.size and np.sqrt(np.mean((att / sd) ** 2)) < 3.0
    assert np.degrees(np.abs(att)).max() < 0.05


def test_without_control_the_missing_datum_is_reported(mission, samples, segmentation):

    bare = dataclasses.replace(samples, control_role=np.full(len(samples.control_role), "check"))
    res = adjust(
        mission, bare, segmentation, dataclasses.replace(mission.config.adjust, max_rounds=1)
    )
    assert any("no control point entered the adjustment" in w for w in res.warnings)


def _plane_normals_numpy(prob, g, rows):
    """The adjustment's plane normals as numpy formed them (session 17: BLAS's products of
    every zero of ``[h, a, f]``), against which the compiled ones are held."""
    from mmsqa.adjustment.solve import PlaneResidual
    from mmsqa.compiled.cells import unique_inverse
    from mmsqa.planes.fit import fit_plane, plane_basis

    idx = np.flatnonzero(g.active)
    x, cols, jac = (np.take(a, idx, axis=0) for a in rows)  # a[idx], gathered faster
    m = len(x)
    fit = fit_plane(m, x.sum(axis=0), x.T @ x)
    n0, c0 = fit.normal, fit.centroid
    u, v = plane_basis(n0)
    rel = x - c0
    f = rel @ n0
    h = np.column_stack([rel @ u, rel @ v, np.ones(m)])
    own = prob.noise_sigma or prob.point_sigma
    w = 1.0 / own**2
    grow = n0[0] * jac[:, 0] + n0[1] * jac[:, 1] + n0[2] * jac[:, 2]  # d f / d theta
    uniq, inv = unique_inverse(np.ascontiguousarray(cols).ravel())  # np.unique's, compiled
    a = np.zeros((m, uniq.size))
    a[np.arange(m)[:, None], inv.reshape(m, -1)] = grow
    ha = np.column_stack([h, a, f])  # every product below is a block of ha^T W ha
    prod = w * (ha.T @ ha)
    if prob.patch_sigma > 0:  # the error the points of one patch share (the module's first item)
        _, patch = np.unique(g.file[idx], return_inverse=True)
        sums = np.zeros((patch.max() + 1, ha.shape[1]))
        np.add.at(sums, patch, ha)
        count = np.bincount(patch).astype(np.float64)
        c = prob.patch_sigma**2 / (own**2 + count * prob.patch_sigma**2)
        prod -= w * (sums * c[:, None]).T @ sums
    k = uniq.size
    npp, npg, ngg = prod[:3, :3].copy(), prod[:3, 3 : 3 + k], prod[3 : 3 + k, 3 : 3 + k]
    bp, bg, cost = prod[:3, -1].copy(), prod[3 : 3 + k, -1], float(prod[-1, -1])
    nobs = m
    if g.survey is not None:
        assert g.survey_sigma is not None, "a control plane carries its survey sigma"
        q = g.survey - c0
        sig = np.hypot(np.hypot(n0[0], n0[1]) * g.survey_sigma[0], n0[2] * g.survey_sigma[1])
        hq = np.array([q @ u, q @ v, 1.0])
        fq = q @ n0
        npp += np.outer(hq, hq) / sig**2
        bp += hq * fq / sig**2
        cost += fq**2 / sig**2
        nobs += 1
    try:
        s = np.linalg.solve(npp, np.column_stack([npg, bp]))
    except np.linalg.LinAlgError:
        return 0.0, 0, None, None
    contribution = (uniq, ngg - npg.T @ s[:, :-1], bg - npg.T @ s[:, -1], ngg)
    # the plane at its optimum for these parameters, and the residuals about it
    dp = -s[:, -1]
    cost -= float(bp @ s[:, -1])
    res = f + h @ dp
    normal = n0 + dp[0] * u + dp[1] * v
    scale = np.linalg.norm(normal)
    unit, centroid = normal / scale, c0 - n0 * dp[2]
    survey = np.nan if g.survey is None else float(unit @ (g.survey - centroid))
    return cost, nobs, PlaneResidual(unit, centroid, res / scale, survey), contribution


@pytest.mark.parametrize("patch_sigma", [0.0, 0.004])
def test_a_planes_normal_equations_are_numpys_to_rounding(
    mission, samples, segmentation, patch_sigma
):
    """Every tie and control plane of the small mission (control planes with their surveyed
    point), with and without an error its patches share: the compiled sums over each point's
    nonzeros give numpy's cost, residuals, plane and reduced normal equations to rounding."""
    from mmsqa.adjustment import solve as solve_module
    from mmsqa.adjustment.model import point_rows

    prob = small_problem(mission, samples, segmentation)
    prob = dataclasses.replace(prob, patch_sigma=patch_sigma)
    theta = np.random.default_rng(3).normal(0, 0.2, prob.layout.size) * prob.layout.sigma
    compared = surveyed = 0
    for members, pts, offsets in solve_module._blocks(prob):
        x, cols, jac = point_rows(prob.layout, theta, pts, prob.calibration)
        for j, k in enumerate(members):
            g = prob.planes[k]
            sl = slice(offsets[j], offsets[j + 1])
            rows = (x[sl], cols[sl], jac[sl])
            got, want = (
                solve_module._plane_normals(prob, g, rows),
                _plane_normals_numpy(prob, g, rows),
            )
            assert got[1] == want[1]  # observations
            np.testing.assert_allclose(got[0], want[0], rtol=1e-9)  # cost
            a, b = got[2], want[2]
            np.testing.assert_allclose(a.normal, b.normal, rtol=0, atol=1e-12)
            np.testing.assert_allclose(a.centroid, b.centroid, rtol=0, atol=1e-9)
            np.testing.assert_allclose(a.residual, b.residual, rtol=0, atol=1e-11)
            np.testing.assert_allclose(
                a.survey_residual, b.survey_residual, rtol=0, atol=1e-11, equal_nan=True
            )
            assert np.array_equal(got[3][0], want[3][0])  # the same parameters
            for mine, theirs in zip(got[3][1:], want[3][1:], strict=True):
                np.testing.assert_allclose(
                    mine, theirs, rtol=1e-9, atol=1e-9 * np.abs(theirs).max()
                )
            compared += 1
            surveyed += g.survey is not None
    assert compared > 100 and surveyed > 5


def test_the_adjustment_does_not_depend_on_the_number_of_workers(
    mission, samples, segmentation, monkeypatch
):
    """The normal equations are formed block by block on several forked processes and added up
    in block order: one process and two give the same parameters and covariance, bit for bit.
    The blocks of tie planes are views of the problem's points, not copies."""
    import pickle

    import mmsqa.runtime.parallel
    from mmsqa.adjustment import solve as solve_module

    monkeypatch.setattr(solve_module, "BLOCK", 3000)  # many blocks on the small mission
    monkeypatch.setattr(solve_module, "PARALLEL_FROM", 0)  # and processes for them
    import multiprocessing
    import os

    from mmsqa.adjustment import estimate

    forked = []
    real = mmsqa.runtime.parallel.map_processes
    monkeypatch.setattr(
        mmsqa.runtime.parallel, "map_processes", lambda *a: forked.append(1) or real(*a)
    )
    measured = []  # where the control and check points were measured, and beside what
    looks = estimate._separations
    monkeypatch.setattr(
        estimate,
        "_separations",
        lambda *a: (
            measured.append((os.getpid(), len(multiprocessing.active_children()))) or looks(*a)
        ),
    )
    one = adjust(mission, samples, segmentation, workers=1)
    assert not forked
    two = adjust(mission, samples, segmentation, workers=2)
    assert forked and two.workers == 2 and one.workers == 1
    # here both times; with two workers while they formed the last normal equations
    assert [pid for pid, _ in measured] == [os.getpid()] * 2
    assert measured[0][1] == 0 and measured[1][1] >= 1
    assert pickle.dumps(one.separations) == pickle.dumps(two.separations)
    prob = small_problem(mission, samples, segmentation)
    blocks = solve_module._blocks(prob)
    ties = [all(prob.planes[k].control < 0 for k in members) for members, _, _ in blocks]
    views = [np.shares_memory(pts.pose.rotation, prob.shared.pose.rotation) for _, pts, _ in blocks]
    assert sum(ties) > 5 and views == ties  # the control planes' points are gathered per block
    np.testing.assert_array_equal(one.theta, two.theta)
    for part in ("diagonal", "keys", "values"):
        np.testing.assert_array_equal(getattr(one.covariance, part), getattr(two.covariance, part))
    assert [r.what for r in one.removed] == [r.what for r in two.removed]
    # the residuals as delivered and the latency probe, formed side by side on two processes
    assert one.warnings == two.warnings
    for a, b in zip(one.planes, two.planes, strict=True):
        assert (a.before is None) == (b.before is None)
        if a.before is not None:
            np.testing.assert_array_equal(a.before.residual, b.before.residual)
            np.testing.assert_array_equal(a.before.normal, b.before.normal)
    # the targets' states, array by array, to the bit
    assert pickle.dumps([t.before for t in one.targets]) == pickle.dumps(
        [t.before for t in two.targets]
    )


def test_corrections_for_a_chunk_of_points_match_the_exact_spline(adjusted):
    """Many times at once (a chunk of points) are served from the spline's values every 5 ms,
    interpolated: within a micrometre of the exact spline, inside the laser-on intervals, across
    the gaps between them and beyond the ends."""
    corr = adjusted.corrections
    (a, _), (_, b) = corr.spline.intervals[0], corr.spline.intervals[-1]
    t = np.random.default_rng(2).uniform(a - 5.0, b + 5.0, 100_000)
    exact = corr._exact(corr.position, t)
    np.testing.assert_allclose(corr.position_at(t), exact, rtol=0, atol=1e-6)
    assert np.abs(exact).max() > 0.01  # a real correction, not zeros
    # the nodes a compiled pass interpolates at the points (apply's shift): the same numbers
    grid, values = corr.position_nodes(t)
    at_nodes = np.column_stack([np.interp(t, grid, values[:, k]) for k in range(3)])
    assert np.array_equal(at_nodes, corr.position_at(t))
    assert corr.position_nodes(t[:1000]) is None  # a few times: the spline at each


def test_the_result_names_what_it_holds(mission, adjusted):
    """The frozen result: tie and control planes with residuals before and after, removals by
    kind, the sensors' estimates with their standard deviations, and a summary that agrees."""
    res = adjusted.result
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.sigma0 = 0.0
    ties = res.tie_planes
    assert len(ties) + len(res.control_planes) == len(res.planes)
    assert all(p.kind == "tie" for p in ties) and len(ties) > 100
    r = res.residuals()["tie plane points"]
    assert r["after"] < 0.5 * r["before"]
    p = next(p for p in ties if p.after is not None)
    means = p.file_means("after")
    assert len(means) >= 2 and all(abs(m) < 0.02 for m in means.values())
    assert all(
        r.kind in ("tie plane", "tie points", "control look", "control") for r in res.removed
    )
    assert res.removals("tie points") == tuple(r for r in res.removed if r.kind == "tie points")
    est = res.sensor_estimates()
    for s, name in enumerate(res.corrections.sensors):
        np.testing.assert_allclose(est[name].lever_arm_m, res.corrections.sensor[s, 3:6])
        np.testing.assert_allclose(
            est[name].boresight_std_deg, np.degrees(res.corrections.sensor_std[s, 0:3])
        )
    s = res.summary()
    assert (
        s.tie_planes == len(ties) and s.parameters == res.layout.size and s.warnings == res.warnings
    )
    assert res.config == mission.config.adjust and res.workers >= 1


def test_the_core_takes_pieces_not_a_mission(mission, samples, segmentation):
    """``adjust_block`` needs the trajectory, its accuracy, the calibration and the tie planes:
    the verb is a thin wrapper around it, and the two agree bit for bit."""
    from mmsqa.adjustment.estimate import adjust_block

    cfg = dataclasses.replace(mission.config.adjust, max_rounds=1)
    core = adjust_block(
        samples,
        segmentation,
        mission.local_trajectory,
        mission.accuracy,
        dict(mission.calibration),
        cfg,
    )
    verb = adjust(mission, samples, segmentation, cfg, workers=1)
    np.testing.assert_array_equal(core.theta, verb.theta)
    np.testing.assert_array_equal(core.std, verb.std)


def test_the_estimated_point_noise_is_the_range_noise_along_the_normals(
    samples, mission, small_mission, segmentation
):
    """The variance component of the tie points against what the simulator put in: the range
    noise of every sampled point (truth/lidar's range_noise) along its plane's normal (the beam
    meets the road at a grazing angle, so its noise there lies mostly in the plane). The patch
    component is what the quadratic trajectory pieces and the plane fits leave: small beside
    it, and the standard deviations rest on both."""
    import laspy

    truth_dir = small_mission / "truth" / "lidar"
    files = [p for _, p in mission.all_files()]
    along = []
    planes = {}
    for pid in np.unique(samples.tie_plane):
        sel = samples.tie_plane == pid
        x = samples.tie_xyz[sel]
        c = x.mean(axis=0)
        planes[pid] = np.linalg.eigh(np.cov((x - c).T))[1][:, 0]
    for f, path in enumerate(files):
        sel = np.flatnonzero(samples.tie_file == f)
        if sel.size == 0:
            continue
        truth = laspy.read(truth_dir / path.name)
        idx = samples.tie_index[sel]
        r = np.column_stack([truth.scanner_x[idx], truth.scanner_y[idx], truth.scanner_z[idx]])
        noise = np.asarray(truth.range_noise[idx], float)
        # the beam in the local frame: the delivered point minus the scanner's position is along
        # it; the scanner frame's vector has the same length and the rotation keeps angles
        pose = mission.local_trajectory.pose_at(samples.tie_t[sel])
        cal = mission.calibration[mission.all_files()[f][0]]
        beam = np.einsum("nij,nj->ni", pose.rotation, r @ cal.matrix.T)
        beam /= np.linalg.norm(beam, axis=1)[:, None]
        normal = np.array([planes[p] for p in samples.tie_plane[sel]])
        along.append(noise * np.abs(np.einsum("ij,ij->i", beam, normal)))
    expected = float(np.sqrt(np.mean(np.concatenate(along) ** 2)))
    res = adjust(
        mission,
        samples,
        segmentation,
        config=dataclasses.replace(mission.config.adjust, variance_components=True),
    )
    v = res.variance
    assert v is not None
    assert v.point == pytest.approx(expected, rel=0.15), (v.point, expected)
    assert v.patch < v.point
    assert 0.8 < res.sigma0 < 1.25
