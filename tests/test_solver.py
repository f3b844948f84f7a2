"""The adjustment's core on a tiny synthetic problem that needs no simulated mission: a vehicle
drives a straight street east and back west, one scanner with a boresight error sees the ground
and facades of several orientations; the tie planes are built by hand as the planes stage would
deliver them. Fast, exact in its truth, and independent of the simulator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mmsqa.adjustment.data import AdjustmentData
from mmsqa.adjustment.estimate import adjust_block, build_problem
from mmsqa.adjustment.settings import AdjustConfig
from mmsqa.adjustment.solve import normal_equations
from mmsqa.core.georeference import SensorCalibration, georeference, scanner_vectors
from mmsqa.core.local_trajectory import LocalTrajectory
from mmsqa.segmentation.segments import Segment, Segmentation

SPEED = 5.0  #: [m/s]
NOISE = 0.002  #: [m] point noise
PASSES = ((0.0, 20.0, +1.0, 0.0), (30.0, 50.0, -1.0, 3.0))  #: start, end [s], direction, y [m]
TRUE = SensorCalibration("S1", [0.5, 0.3, -0.4], np.radians([0.3, -0.2, 90.0]))
ERROR = np.radians([0.3, -0.25, 0.35])  #: nominal minus true boresight, about the body axes


def _trajectory() -> LocalTrajectory:
    """East at y = 0, then (after 10 s laser off) west at y = 3, level, 2 m above the ground."""
    t = np.arange(0.0, 50.0001, 0.01)
    x = np.where(t <= 25.0, SPEED * np.minimum(t, 20.0), 100.0 - SPEED * np.clip(t - 30.0, 0, None))
    y = np.where(t <= 25.0, 0.0, 3.0)
    east = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # body x forward, y right, z down
    west = np.array([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])
    rot = np.where((t <= 25.0)[:, None, None], east, west)
    return LocalTrajectory(t, np.column_stack([x, y, np.zeros_like(t)]), rot)


def _planes() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(centre, in-plane u, in-plane v) of the ground pieces and the facades on both sides."""
    out = []
    for x0 in (15.0, 45.0, 75.0):
        out.append((np.array([x0, 1.5, -2.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0])))
        for side, y0 in ((1, 9.0), (-1, -7.0)):
            for k, turn in enumerate((-25.0, 0.0, 25.0)):
                a = np.radians(turn)
                u = np.array([np.cos(a), side * np.sin(a), 0.0])  # along the facade
                out.append((np.array([x0 - 8.0 + 8.0 * k, y0, 0.5]), u, np.array([0, 0, 1.0])))
    return out


def _data(
    seed: int = 1, shifted: int | None = None, shared: float = 0.0
) -> tuple[AdjustmentData, LocalTrajectory, SensorCalibration]:
    """Tie-plane samples as the planes stage delivers them: points georeferenced with the
    nominal (wrong) calibration, plus noise, and their scanner vectors recovered with it.
    ``shifted``: a tie plane whose patch in pass 2 is moved 6 cm off (a wrong match);
    ``shared``: every patch moved along its normal by an error of this sigma [m], common to its
    points."""
    rng = np.random.default_rng(seed)
    traj = _trajectory()
    nominal = SensorCalibration("S1", TRUE.lever_arm, TRUE.boresight)
    nominal = dataclasses.replace(nominal, boresight=_compose(ERROR, TRUE.boresight))
    cols: dict[str, list] = {k: [] for k in ("xyz", "t", "r", "file", "plane", "index")}
    for j, (centre, u, v) in enumerate(_planes()):
        for f, (a, b, direction, _) in enumerate(PASSES):
            p = (
                centre
                + np.outer(rng.uniform(-3, 3, 40), u)
                + np.outer(rng.uniform(-1.5, 1.5, 40), v)
            )
            # seen when the vehicle is within 4 m of the point along the street
            along = p[:, 0] + rng.uniform(-4, 4, 40)
            t = a + (along if direction > 0 else 100.0 - along) / SPEED
            keep = (t > a) & (t < b)
            p, t = p[keep], t[keep]
            pose = traj.pose_at(t)
            r_true = np.einsum("nji,nj->ni", pose.rotation, p - pose.position) - TRUE.lever_arm
            r_true = r_true @ TRUE.matrix
            x = georeference(r_true, pose, nominal) + rng.normal(0, NOISE, (len(t), 3))
            if shared:
                x += rng.normal(0, shared) * np.cross(u, v)
            if shifted == j and f == 1:
                x += 0.06 * np.cross(u, v)
            cols["xyz"].append(x)
            cols["t"].append(t)
            cols["r"].append(scanner_vectors(traj, nominal, t, x))
            cols["file"].append(np.full(len(t), f))
            cols["plane"].append(np.full(len(t), j))
            cols["index"].append(np.arange(len(t)))
    z3, z1 = np.zeros((0, 3)), np.zeros(0)
    data = AdjustmentData(
        file_sensor=np.array(["S1", "S1"]),
        file_pass=np.array([1, 2]),
        file_noise=np.zeros(2),
        tie_xyz=np.concatenate(cols["xyz"]),
        tie_t=np.concatenate(cols["t"]),
        tie_r=np.concatenate(cols["r"]),
        tie_file=np.concatenate(cols["file"]),
        tie_plane=np.concatenate(cols["plane"]),
        tie_index=np.concatenate(cols["index"]),
        look_control=z1.astype(np.int64),
        look_file=z1.astype(np.int64),
        look_kind=z1.astype(np.int64),
        look_centre=z3,
        look_normal=z3,
        look_time=z1,
        look_covariance=np.zeros((0, 3, 3)),
        control_xyz=z3,
        control_t=z1,
        control_r=z3,
        control_look=z1.astype(np.int64),
        control_ids=np.zeros(0, str),
        control_role=np.zeros(0, str),
        control_kind=np.zeros(0, str),
        control_local=z3,
        control_sigma=np.zeros((0, 2)),
    )
    return data, traj, nominal


def _compose(delta: np.ndarray, boresight: np.ndarray) -> np.ndarray:
    """The boresight angles of euler_zyx(delta) @ euler_zyx(boresight)."""
    from mmsqa.core.rotation import euler_zyx, euler_zyx_from_matrix

    return euler_zyx_from_matrix(euler_zyx(delta) @ euler_zyx(boresight))


SEGMENTATION = Segmentation(
    ((0.0, 20.0), (30.0, 50.0)), (Segment(1, 0.0, 20.0), Segment(2, 30.0, 50.0))
)
CFG = AdjustConfig(
    lever_arm=False, position=False, point_sigma=NOISE, variance_components=False, patch_sigma=0.0
)


def _estimated_minus_wanted(result, nominal) -> np.ndarray:
    """The estimated boresight correction minus the one that takes nominal to true [deg]."""
    from mmsqa.core.rotation import euler_zyx

    got = Rotation.from_matrix(
        euler_zyx(result.corrections.sensor_correction("S1").boresight)
    ).as_rotvec()
    want = Rotation.from_matrix(TRUE.matrix @ nominal.matrix.T).as_rotvec()
    return np.degrees(got - want)


def test_the_boresight_error_is_recovered_to_its_precision():
    data, traj, nominal = _data()
    res = adjust_block(data, SEGMENTATION, traj, None, {"S1": nominal}, CFG)
    err = _estimated_minus_wanted(res, nominal)
    std = np.degrees(res.sensor_data_std()[0, 0:3])
    assert res.converged and len(res.iterations) <= 6
    assert np.all(std < 0.01) and np.all(np.abs(err) < 4 * std), (err, std)
    # sigma0 times the a-priori point sigma is the noise along the normals
    assert 0.7 < res.sigma0 < 1.3
    r = res.residuals()["tie plane points"]
    assert r["before"] > 5 * NOISE and r["after"] < 1.3 * NOISE
    assert res.removals("tie plane") == ()


def test_the_solution_is_a_stationary_point_of_the_cost():
    """At the solution the reduced normal equations' right-hand side (the gradient, plane
    parameters eliminated) vanishes against the curvature: Gauss-Newton has converged."""
    data, traj, nominal = _data(seed=2)
    res = adjust_block(data, SEGMENTATION, traj, None, {"S1": nominal}, CFG)
    prob = build_problem(data, SEGMENTATION, traj, None, {"S1": nominal}, CFG)
    ne = normal_equations(prob, res.theta)
    step = np.linalg.solve(ne.matrix.toarray(), ne.rhs)
    assert np.abs(step).max() < 1e-3 * np.radians(CFG.boresight_sigma)


def test_a_wrong_match_is_removed_with_its_reason():
    data, traj, nominal = _data(seed=3, shifted=4)
    res = adjust_block(data, SEGMENTATION, traj, None, {"S1": nominal}, CFG)
    removed = res.removals("tie plane")
    assert [r.what for r in removed] == ["tie plane 4"]
    # with two passes either patch is the one off the other's plane: 3 cm each way
    assert "mm off the plane of the others" in removed[0].reason
    assert np.all(np.abs(_estimated_minus_wanted(res, nominal)) < 0.01)


@pytest.mark.parametrize("workers", [1, 2])
def test_the_map_does_not_change_the_result(workers, monkeypatch):
    """The blocks of planes go through the ``map`` the caller gives (here forced for a tiny
    problem); the result is the same bit for bit."""
    from mmsqa.adjustment import solve as solve_module
    from mmsqa.runtime.parallel import process_map

    monkeypatch.setattr(solve_module, "BLOCK", 200)
    monkeypatch.setattr(solve_module, "PARALLEL_FROM", 0)
    data, traj, nominal = _data(seed=4)
    calls = []

    def counted(fn, items):
        calls.append(len(items))
        return (process_map(workers) or (lambda f, xs: [f(x) for x in xs]))(fn, items)

    mapped = adjust_block(data, SEGMENTATION, traj, None, {"S1": nominal}, CFG, counted, workers)
    plain = adjust_block(data, SEGMENTATION, traj, None, {"S1": nominal}, CFG)
    assert calls and min(calls) > 1
    np.testing.assert_array_equal(mapped.theta, plain.theta)
    np.testing.assert_array_equal(mapped.std, plain.std)


def test_the_variance_components_are_the_noise_put_in():
    """Points with 2 mm of noise each and 3 mm that the points of each patch share: both are
    estimated, and sigma0 is about 1 with them."""
    data, traj, nominal = _data(seed=5, shared=0.003)
    cfg = dataclasses.replace(CFG, variance_components=True, patch_sigma=0.001)
    res = adjust_block(data, SEGMENTATION, traj, None, {"S1": nominal}, cfg)
    assert res.variance is not None
    # the noise along the normal of an isotropic 2 mm error is 2 mm
    assert res.variance.point == pytest.approx(NOISE, rel=0.1)
    assert res.variance.patch == pytest.approx(0.003, rel=0.35)
    assert 0.8 < res.sigma0 < 1.25


@pytest.mark.slow
def test_the_standard_deviations_describe_the_errors_when_patches_share_an_error():
    """Monte Carlo over 16 realisations: with the patches' shared error estimated, the boresight
    errors divided by their reported standard deviations have an RMS near 1; taken as
    independent points (no component; sigma0 scales the covariance), they are too small."""
    ratios, naive = [], []
    for seed in range(16):
        data, traj, nominal = _data(seed=100 + seed, shared=0.003)
        cfg = dataclasses.replace(CFG, variance_components=True, patch_sigma=0.001)
        for c, out in ((cfg, ratios), (CFG, naive)):
            res = adjust_block(data, SEGMENTATION, traj, None, {"S1": nominal}, c)
            std = np.degrees(res.sensor_data_std()[0, 0:3])
            out.extend(_estimated_minus_wanted(res, nominal) / std)
    rms = float(np.sqrt(np.mean(np.square(ratios))))
    assert 0.7 < rms < 1.4, rms
    assert float(np.sqrt(np.mean(np.square(naive)))) > 1.25 * rms
