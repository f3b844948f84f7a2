"""Trajectory data checks and interpolation."""

import numpy as np
import pytest

from mmsqa.core.local_trajectory import LocalTrajectory
from mmsqa.core.rotation import euler_zyx
from mmsqa.core.trajectory import Trajectory, TrajectoryAccuracy
from mmsqa.errors import InputError


def _local(n=50, rate=200.0):
    t = 1000.0 + np.arange(n) / rate
    pos = np.column_stack([10.0 * (t - t[0]), np.zeros(n), np.full(n, 2.0)])
    ang = np.column_stack([0.01 * np.sin(t), 0.02 * np.cos(3 * t), 0.5 + 0.2 * (t - t[0])])
    return LocalTrajectory(t, pos, euler_zyx(ang)), ang


def test_interpolation_hits_the_samples_and_is_slerp_between():
    traj, ang = _local()
    pose = traj.pose_at(traj.time[:-1])
    np.testing.assert_allclose(pose.rotation, traj.rotation[:-1], atol=1e-14)
    np.testing.assert_allclose(pose.position, traj.position[:-1], atol=1e-12)
    # half-way: the rotation is R_i exp(0.5 log(R_i^T R_{i+1}))
    from scipy.spatial.transform import Rotation, Slerp

    mid = 0.5 * (traj.time[:-1] + traj.time[1:])
    ref = Slerp(traj.time, Rotation.from_matrix(traj.rotation))(mid).as_matrix()
    np.testing.assert_allclose(traj.pose_at(mid).rotation, ref, atol=1e-14)
    np.testing.assert_allclose(
        traj.pose_at(traj.time[-1:]).rotation[0], traj.rotation[-1], atol=1e-14
    )


def test_times_outside_the_trajectory_are_refused():
    traj, _ = _local()
    from mmsqa.errors import TimeRangeError

    with pytest.raises(
        TimeRangeError, match=r"points.laz: 1 of 2 point times \(999.000 to 1000.100 s"
    ):
        traj.pose_at(np.array([999.0, 1000.1]), "points.laz")


def test_a_trajectory_needs_two_records():
    with pytest.raises(InputError, match="the trajectory has 1 records; at least 2 are needed"):
        Trajectory(*(np.zeros(1) for _ in range(7)))


def test_trajectory_fields_must_match_the_times():
    z = np.zeros(3)
    with pytest.raises(InputError, match=r"trajectory field lat has shape \(2,\)"):
        Trajectory(np.arange(3.0), np.zeros(2), z, z, z, z, z)


def test_accuracy_must_be_non_negative_and_three_columns():
    t = np.arange(3.0)
    with pytest.raises(InputError, match="position RMS has negative or non-finite values"):
        TrajectoryAccuracy(t, -np.ones((3, 3)))
    with pytest.raises(InputError, match=r"position RMS must have three columns \(N, E, D\)"):
        TrajectoryAccuracy(t, np.ones((3, 2)))


def test_accuracy_interpolation():
    acc = TrajectoryAccuracy(
        np.array([0.0, 1.0]), np.array([[0.01, 0.02, 0.03], [0.03, 0.04, 0.05]])
    )
    np.testing.assert_allclose(acc.position_rms_at([0.5]), [[0.02, 0.03, 0.04]])
    assert acc.total_position_rms[0] == pytest.approx(np.sqrt(0.0014))


def test_to_body_equals_the_pose_path():
    traj, _ = _local(400)
    rng = np.random.default_rng(4)
    t = np.sort(rng.uniform(traj.time[0], traj.time[-1], 5000))
    x = rng.normal(0, 30, (5000, 3))
    pose = traj.pose_at(t)
    expected = np.einsum("nji,nj->ni", pose.rotation, x - pose.position)
    np.testing.assert_allclose(traj.to_body(t, x), expected, atol=1e-12)


def test_pose_near_and_to_body_gather_element_by_element_the_numbers_of_whole_matrices():
    """Both gather the rotation's nine elements one by one (cheaper than (N, 3, 3) gathers):
    the numbers must be those of the matrices gathered whole, to the bit."""
    traj, _ = _local(400)
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(traj.time[0], traj.time[-1], 5000))
    i = np.clip(np.searchsorted(traj.time, t, side="right") - 1, 0, traj.time.size - 2)
    f = (t - traj.time[i]) / (traj.time[i + 1] - traj.time[i])
    r0 = traj.rotation[i]
    whole = r0 + f[:, None, None] * (traj.rotation[i + 1] - r0)
    assert np.array_equal(traj.pose_near(t).rotation, whole)
    # at the records (no turn left to slerp) to_body is R^T (x - p) with R gathered whole
    at, x = traj.time[:-1], rng.normal(0, 30, (traj.time.size - 1, 3))
    r, d = traj.rotation[:-1], x - traj.position[:-1]
    want = np.column_stack(
        [r[:, 0, k] * d[:, 0] + r[:, 1, k] * d[:, 1] + r[:, 2, k] * d[:, 2] for k in range(3)]
    )
    assert np.array_equal(traj.to_body(at, x), want)
