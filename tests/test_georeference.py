"""Equations (1)/(2): forward, inverse and partial derivatives (against finite differences)."""

import numpy as np
import pytest

from mmsqa.core.georeference import (
    SensorCalibration,
    SensorCorrection,
    georeference,
    georeference_partials,
    inverse_georeference,
    scan_angle,
)
from mmsqa.core.local_trajectory import Pose
from mmsqa.core.rotation import euler_zyx, rot_x


@pytest.fixture
def setup():
    rng = np.random.default_rng(3)
    n = 50
    pose = Pose(rng.normal(0, 100, (n, 3)), euler_zyx(rng.normal(0, [0.05, 0.05, 2.0], (n, 3))))
    sensor = SensorCalibration("S", [0.9, -0.55, -0.45], np.radians([0.5, -10.0, 45.0]))
    theta = rng.uniform(-np.pi, np.pi, n)
    r = (rot_x(theta) @ [0.0, 0.0, 1.0]) * rng.uniform(2, 60, n)[:, None]
    corr = SensorCorrection([0.02, -0.01, 0.015], np.radians([0.05, -0.03, 0.04]), 0.004, 2e-4)
    dp = rng.normal(0, 0.1, (n, 3))
    dth = rng.normal(0, 1e-3, (n, 3))
    return r, pose, sensor, corr, dp, dth


def test_scan_angle_convention():
    theta = np.radians([0.0, 30.0, -120.0, 179.0])
    r = (rot_x(theta) @ [0.0, 0.0, 1.0]) * 5.0
    np.testing.assert_allclose(scan_angle(r), theta, atol=1e-12)
    np.testing.assert_allclose(r[:, 0], 0.0, atol=1e-15)  # the scan plane is x = 0


def test_equation_1_by_hand():
    pose = Pose(np.array([[10.0, 20.0, 30.0]]), euler_zyx([[0.0, 0.0, np.pi / 2]]))
    sensor = SensorCalibration("S", [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    x = georeference([[0.0, 0.0, 5.0]], pose, sensor)
    # R maps body x to local y (heading 90 about z), body z stays z
    np.testing.assert_allclose(x, [[10.0, 21.0, 35.0]], atol=1e-12)


def test_inverse_then_forward_is_identity_with_corrections(setup):
    r, pose, sensor, corr, dp, dth = setup
    x = georeference(r, pose, sensor, corr, dp, dth)
    back = inverse_georeference(x, pose, sensor, corr, dp, dth)
    np.testing.assert_allclose(back, r, atol=1e-9)
    np.testing.assert_allclose(
        inverse_georeference(georeference(r, pose, sensor), pose, sensor), r, atol=1e-10
    )


def test_corrections_change_the_point_as_expected(setup):
    r, pose, sensor, _, _, _ = setup
    x0 = georeference(r, pose, sensor)
    x1 = georeference(r, pose, sensor, SensorCorrection(range_offset=0.01))
    np.testing.assert_allclose(np.linalg.norm(x1 - x0, axis=1), 0.01, atol=1e-12)
    x2 = georeference(r, pose, sensor, dp=[0.1, 0.0, 0.0])
    np.testing.assert_allclose(x2 - x0, np.tile([0.1, 0.0, 0.0], (len(r), 1)), atol=1e-12)


def _fd(f, x0, h):
    out = []
    for k in range(len(x0)):
        e = np.zeros(len(x0))
        e[k] = h
        out.append((f(x0 + e) - f(x0 - e)) / (2 * h))
    return np.stack(out, axis=-1)


def test_partials_match_finite_differences(setup):
    r, pose, sensor, corr, dp, dth = setup
    p = georeference_partials(r, pose, sensor, corr, dp, dth)
    np.testing.assert_allclose(p.point, georeference(r, pose, sensor, corr, dp, dth), atol=1e-12)

    def with_corr(**kw):
        base = dict(
            lever_arm=corr.lever_arm,
            boresight=corr.boresight,
            range_offset=corr.range_offset,
            scan_scale=corr.scan_scale,
        )
        base.update(kw)
        return georeference(r, pose, sensor, SensorCorrection(**base), dp, dth)

    fd = _fd(lambda v: with_corr(lever_arm=v), corr.lever_arm, 1e-3)  # linear: exact
    np.testing.assert_allclose(p.lever_arm, fd, atol=1e-8)
    fd = _fd(lambda v: with_corr(boresight=v), corr.boresight, 1e-7)
    np.testing.assert_allclose(p.boresight, fd, atol=1e-6)
    fd = _fd(lambda v: with_corr(range_offset=v[0]), np.array([corr.range_offset]), 1e-3)
    np.testing.assert_allclose(p.range_offset, fd[..., 0], atol=1e-8)
    fd = _fd(lambda v: with_corr(scan_scale=v[0]), np.array([corr.scan_scale]), 1e-7)
    np.testing.assert_allclose(p.scan_scale, fd[..., 0], atol=1e-5)
    # attitude corrections are per point: perturb all points' angle k together
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1e-7
        fd = (
            georeference(r, pose, sensor, corr, dp, dth + e)
            - georeference(r, pose, sensor, corr, dp, dth - e)
        ) / 2e-7
        np.testing.assert_allclose(p.attitude[:, :, k], fd, atol=1e-5)


def test_bad_calibration_values_are_refused():
    with pytest.raises(ValueError, match="S lever arm must be three finite numbers"):
        SensorCalibration("S", [0.0, np.nan, 0.0], [0.0, 0.0, 0.0])


def test_correction_shift_is_equation_2_minus_equation_1():
    """The shift applied to a delivered point equals georeferencing its recovered scanner vector
    with the corrections minus without, to a nanometre with the exact pose; with the rotation
    interpolated element by element (a vehicle turning at 30 deg/s, 200 Hz trajectory) to well
    under a micrometre."""
    from mmsqa.core.georeference import correction_shift
    from mmsqa.core.local_trajectory import LocalTrajectory

    rng = np.random.default_rng(5)
    t = 100.0 + np.arange(400) / 200.0
    ang = np.column_stack([0.02 * np.sin(t), 0.03 * np.cos(2 * t), np.radians(30.0) * (t - t[0])])
    traj = LocalTrajectory(
        t, np.column_stack([8.0 * (t - t[0]), np.sin(t), np.full(t.size, 2.0)]), euler_zyx(ang)
    )
    n = 2000
    tt = rng.uniform(t[0], t[-1], n)
    pose = traj.pose_at(tt)
    sensor = SensorCalibration("S", [0.9, -0.55, -0.45], np.radians([0.5, -10.0, 45.0]))
    theta = rng.uniform(-np.pi, np.pi, n)
    r = (rot_x(theta) @ [0.0, 0.0, 1.0]) * rng.uniform(2, 60, n)[:, None]
    x = georeference(r, pose, sensor)  # the delivered points
    corr = SensorCorrection([0.02, -0.01, 0.015], np.radians([0.05, -0.03, 0.04]), 0.004, 2e-4)
    dp = rng.normal(0, 0.1, (n, 3))
    for dth in (None, rng.normal(0, 1e-3, (n, 3))):
        want = georeference(r, pose, sensor, corr, dp, dth) - x
        exact = correction_shift(r, x, pose, sensor, corr, dp, dth)
        np.testing.assert_allclose(exact, want, atol=1e-9)
        near = correction_shift(r, x, traj.pose_near(tt), sensor, corr, dp, dth)
        np.testing.assert_allclose(near, want, atol=2e-7)
        assert np.abs(near - want).max() > 0  # the approximation is a real one
    np.testing.assert_allclose(traj.pose_near(tt).position, pose.position, atol=1e-12)


def test_the_production_inverse_is_the_model_inverse():
    """``scanner_vectors`` (the reader's path: no rotation matrices formed) gives what
    ``inverse_georeference`` gives at the trajectory's interpolated poses, to a nanometre."""
    from mmsqa.core.georeference import scanner_vectors
    from mmsqa.core.local_trajectory import LocalTrajectory

    rng = np.random.default_rng(8)
    t = 50.0 + np.arange(300) / 200.0
    ang = np.column_stack([0.01 * np.sin(t), 0.02 * np.cos(t), np.radians(20.0) * (t - t[0])])
    traj = LocalTrajectory(
        t, np.column_stack([10.0 * (t - t[0]), np.cos(t), np.full(t.size, 1.5)]), euler_zyx(ang)
    )
    tt = rng.uniform(t[0], t[-1], 1000)
    sensor = SensorCalibration("S", [0.8, 0.5, -0.4], np.radians([1.0, -12.0, 135.0]))
    r = (rot_x(rng.uniform(-np.pi, np.pi, 1000)) @ [0.0, 0.0, 1.0]) * rng.uniform(2, 50, 1000)[
        :, None
    ]
    x = georeference(r, traj.pose_at(tt), sensor)
    np.testing.assert_allclose(scanner_vectors(traj, sensor, tt, x), r, atol=1e-9)
    np.testing.assert_allclose(
        scanner_vectors(traj, sensor, tt, x),
        inverse_georeference(x, traj.pose_at(tt), sensor),
        atol=1e-9,
    )


def test_the_sensor_vector_names_its_parts():
    from mmsqa.core.georeference import BORESIGHT, LATENCY, LEVER_ARM, RANGE_OFFSET, SCAN_SCALE

    c = SensorCorrection([0.01, 0.02, 0.03], [1e-4, 2e-4, 3e-4], 0.004, 5e-5, 0.003)
    v = c.vector()
    assert v.shape == (9,)
    np.testing.assert_array_equal(v[BORESIGHT], c.boresight)
    np.testing.assert_array_equal(v[LEVER_ARM], c.lever_arm)
    assert (v[RANGE_OFFSET], v[SCAN_SCALE], v[LATENCY]) == (0.004, 5e-5, 0.003)
    back = SensorCorrection.from_vector(v)
    np.testing.assert_array_equal(back.vector(), v)
    # a corrections file of before the latency: eight numbers, no latency
    assert SensorCorrection.from_vector(v[:8]).latency == 0.0


def _turning_trajectory():
    """A vehicle at 8 m/s turning at 30 deg/s and rocking, 200 Hz."""
    from mmsqa.core.local_trajectory import LocalTrajectory

    t = 100.0 + np.arange(400) / 200.0
    ang = np.column_stack([0.02 * np.sin(t), 0.03 * np.cos(2 * t), np.radians(30.0) * (t - t[0])])
    return LocalTrajectory(
        t, np.column_stack([8.0 * (t - t[0]), np.sin(t), np.full(t.size, 2.0)]), euler_zyx(ang)
    )


def test_a_latency_moves_a_point_as_the_pose_a_moment_later_would():
    """First order in the latency: the point georeferenced at the pose ``dt`` later, against the
    point now plus ``dt`` times the velocity of a point fixed to the vehicle, for 5 ms on a
    turning vehicle at 60 m range: within 0.3 mm, the second order of the turn
    (``w^2 r dt^2 / 2`` = 0.2 mm; the shift itself is centimetres)."""
    rng = np.random.default_rng(11)
    traj = _turning_trajectory()
    n = 500
    tt = rng.uniform(100.2, 101.7, n)
    sensor = SensorCalibration("S", [0.9, -0.55, -0.45], np.radians([0.5, -10.0, 45.0]))
    theta = rng.uniform(-np.pi, np.pi, n)
    r = (rot_x(theta) @ [0.0, 0.0, 1.0]) * 60.0
    dt = 0.005
    now = georeference(r, traj.pose_at(tt), sensor)
    later = georeference(r, traj.pose_at(tt + dt), sensor)
    model = georeference(
        r,
        traj.pose_at(tt),
        sensor,
        SensorCorrection(latency=dt),
        point_velocity=traj.point_velocity(tt, now),
    )
    assert np.median(np.linalg.norm(later - now, axis=1)) > 0.04
    np.testing.assert_allclose(model, later, atol=3e-4)
    with pytest.raises(ValueError, match="point_velocity"):
        georeference(r, traj.pose_at(tt), sensor, SensorCorrection(latency=dt))


def test_the_latency_derivative_and_shift(setup):
    """d x / d latency is the point velocity (the model is linear in it), against finite
    differences; the correction shift with a latency is equation (2) minus equation (1)."""
    from mmsqa.core.georeference import correction_shift

    r, pose, sensor, corr, dp, dth = setup
    u = np.random.default_rng(2).normal(0, 8.0, (len(r), 3))
    late = SensorCorrection(
        corr.lever_arm, corr.boresight, corr.range_offset, corr.scan_scale, 0.004
    )
    p = georeference_partials(r, pose, sensor, late, dp, dth, point_velocity=u)
    np.testing.assert_allclose(p.point, georeference(r, pose, sensor, late, dp, dth, u), atol=1e-12)

    def at(dt):
        c = SensorCorrection(corr.lever_arm, corr.boresight, corr.range_offset, corr.scan_scale, dt)
        return georeference(r, pose, sensor, c, dp, dth, u)

    np.testing.assert_allclose(p.latency, (at(0.005) - at(0.003)) / 0.002, atol=1e-8)
    x = georeference(r, pose, sensor)
    shift = correction_shift(r, x, pose, sensor, late, dp, dth, u)
    np.testing.assert_allclose(shift, p.point - x, atol=1e-9)
