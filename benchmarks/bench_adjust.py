"""Benchmark: build and solve a large block adjustment.

A synthetic corridor mission large enough to load the solver as a day of mobile mapping would:
``--passes`` passes of ``--pass-seconds`` in alternating directions along a straight corridor,
two scanners, ``--planes`` tie planes (walls both sides, ground, cross walls), each seen by two
passes and both sensors, ``--samples`` points per patch, segments of ``--segment`` seconds (several
hundred), a GNSS outage in every pass, 0.05 deg / 2 cm calibration errors and 5 mm range noise.
The points are made with the georeferencing model itself (true scanner vectors from the true
trajectory and calibration, delivered points from the recorded ones), so the benchmark also
prints how well the truth is recovered.

Prints the time to build the problem, the time per Gauss-Newton iteration (the normal equations
on ``--workers`` processes, one per core by default), the number of iterations, the time of the
covariance and the peak memory.

    python benchmarks/bench_adjust.py [--planes 10000] [--passes 8] [--segment 2.5] [--workers N]
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from mmsqa.adjustment.data import AdjustmentData
from mmsqa.adjustment.settings import AdjustConfig
from mmsqa.core.georeference import SensorCalibration, georeference, inverse_georeference
from mmsqa.core.local_trajectory import LocalTrajectory, Pose
from mmsqa.core.rotation import euler_zyx
from mmsqa.core.trajectory import TrajectoryAccuracy
from mmsqa.segmentation.segments import Segment, Segmentation

SPEED = 8.0  #: [m/s]
GAP = 20.0  #: [s] laser off between passes


def _mission(args: argparse.Namespace, rng: np.random.Generator):
    length = SPEED * args.pass_seconds
    t, pos, heading, intervals = [], [], [], []
    t0 = 0.0
    for k in range(args.passes):
        tt = t0 + np.arange(0.0, args.pass_seconds + 1e-9, 0.01)
        u = (tt - t0) * SPEED
        x = u if k % 2 == 0 else length - u
        y = np.full_like(u, -1.75 if k % 2 == 0 else 1.75)
        t.append(tt)
        pos.append(np.column_stack([x, y, np.full_like(u, 2.0)]))
        heading.append(np.full_like(u, np.pi / 2 if k % 2 == 0 else -np.pi / 2))
        intervals.append((float(tt[0]) + 0.5, float(tt[-1]) - 0.5))
        t0 = tt[-1] + GAP
    time_ = np.concatenate(t)
    # between passes the vehicle parks at the end: keep the trajectory continuous in time
    order = np.argsort(time_)
    p_true = np.concatenate(pos)[order]
    hd = np.concatenate(heading)[order]
    # rotation local <- body: body x forward, y right, z down; heading clockwise from north
    r_ned_body = euler_zyx(np.column_stack([np.zeros_like(hd), np.zeros_like(hd), hd]))
    ned_to_enu = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    rot = ned_to_enu @ r_ned_body
    # recorded = true + error: a bias, a slow wander and an outage bump in every pass
    err = rng.normal(0, 0.02, 3) + 0.01 * np.sin(time_[:, None] / 70.0 + rng.uniform(0, 6, 3))
    rms = np.tile([0.012, 0.012, 0.02], (time_.size, 1))
    for a, b in intervals:
        mid = rng.uniform(a + 20, b - 20)
        u = np.clip((time_ - (mid - 6)) / 12.0, 0, 1)
        bump = np.sin(np.pi * u) ** 2
        err += np.outer(bump, rng.normal(0, 1, 3) / np.sqrt(3) * 0.3)
        rms = np.maximum(rms, np.outer(np.sin(np.pi * u), [0.18, 0.18, 0.15]))
    true_traj = LocalTrajectory(time_, p_true, rot)
    rec_traj = LocalTrajectory(time_, p_true + err, rot)
    acc_t = np.arange(time_[0], time_[-1], 1.0)
    acc = TrajectoryAccuracy(
        acc_t, np.column_stack([np.interp(acc_t, time_, rms[:, k]) for k in (1, 0, 2)])
    )
    true_cal = {
        "S1": SensorCalibration("S1", [0.9, -0.55, -0.45], np.radians([0.0, -10.0, 45.0])),
        "S2": SensorCalibration("S2", [0.9, 0.55, -0.45], np.radians([0.0, -10.0, 135.0])),
    }
    nominal = {
        s: SensorCalibration(
            s,
            c.lever_arm + 0.02 * rng.choice([-1, 1], 3),
            c.boresight + np.radians(0.05) * rng.choice([-1, 1], 3),
        )
        for s, c in true_cal.items()
    }
    segments = []
    for k, (a, b) in enumerate(intervals, start=1):
        edges = np.linspace(a, b, int(np.ceil((b - a) / args.segment)) + 1)
        segments += [
            Segment(k, float(x), float(y)) for x, y in zip(edges[:-1], edges[1:], strict=True)
        ]
    seg = Segmentation(tuple(intervals), tuple(segments))
    return true_traj, rec_traj, acc, true_cal, nominal, seg, length


def _planes(args, rng, true_traj, rec_traj, true_cal, nominal, seg, length):
    """Tie planes and their sampled points, each seen by two passes and both sensors."""
    files = [(s, k + 1) for k in range(args.passes) for s in ("S1", "S2")]
    xyz, tt, rr, ff, pp = [], [], [], [], []
    for j in range(args.planes):
        kind = rng.choice(["wall", "ground", "cross"], p=[0.5, 0.35, 0.15])
        x0 = rng.uniform(20, length - 20)
        if kind == "wall":
            side = rng.choice([-1.0, 1.0])
            centre, normal = (
                np.array([x0, side * rng.uniform(6, 12), rng.uniform(2, 6)]),
                np.array([0, side, 0.0]),
            )
        elif kind == "ground":
            centre, normal = np.array([x0, rng.uniform(-6, 6), 0.0]), np.array([0, 0, 1.0])
        else:
            centre, normal = (
                np.array([x0, rng.uniform(-10, 10), rng.uniform(1, 4)]),
                np.array([1.0, 0, 0]),
            )
        u = np.cross(normal, [0, 0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0, 0])
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        passes = rng.choice(args.passes, 2, replace=False)
        for k in passes:
            a, b = seg.intervals[k]
            # the time the vehicle passes the plane
            tc = a + (x0 / SPEED if k % 2 == 0 else (length - x0) / SPEED)
            for s in ("S1", "S2"):
                m = args.samples
                t = np.clip(tc + rng.uniform(-1.0, 1.0, m), a, b)
                pts = (
                    centre
                    + np.outer(rng.uniform(-1.5, 1.5, m), u)
                    + np.outer(rng.uniform(-1.5, 1.5, m), v)
                )
                pose_t, pose_r = true_traj.pose_at(t), rec_traj.pose_at(t)
                r = inverse_georeference(pts, pose_t, true_cal[s])
                r *= (1.0 + rng.normal(0, 0.005, m) / np.linalg.norm(r, axis=1))[:, None]
                delivered = georeference(r, pose_r, nominal[s])
                xyz.append(delivered)
                tt.append(t)
                rr.append(
                    inverse_georeference(
                        delivered, Pose(pose_r.position, pose_r.rotation), nominal[s]
                    )
                )
                ff.append(np.full(m, files.index((s, k + 1))))
                pp.append(np.full(m, j))
    z3, z0 = np.zeros((0, 3)), np.zeros(0)
    return AdjustmentData(
        file_sensor=np.array([f[0] for f in files]),
        file_pass=np.array([f[1] for f in files]),
        file_noise=np.zeros(len(files)),  # not measured: the point sigma is the setting's
        tie_xyz=np.concatenate(xyz),
        tie_t=np.concatenate(tt),
        tie_r=np.concatenate(rr),
        tie_file=np.concatenate(ff),
        tie_plane=np.concatenate(pp),
        tie_index=np.zeros(sum(map(len, tt)), np.int64),
        look_control=np.zeros(0, np.int64),
        look_file=np.zeros(0, np.int64),
        look_kind=np.zeros(0, np.int64),
        look_centre=z3,
        look_normal=z3,
        look_time=z0,
        look_covariance=np.zeros((0, 3, 3)),
        control_xyz=z3,
        control_t=z0,
        control_r=z3,
        control_look=np.zeros(0, np.int64),
        control_ids=np.array([], dtype=str),
        control_role=np.array([], dtype=str),
        control_kind=np.array([], dtype=str),
        control_local=z3,
        control_sigma=np.zeros((0, 2)),
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--planes", type=int, default=10_000)
    ap.add_argument("--passes", type=int, default=8)
    ap.add_argument("--pass-seconds", type=float, default=180.0)
    ap.add_argument("--segment", type=float, default=2.5, help="segment length [s]")
    ap.add_argument("--samples", type=int, default=24, help="points per patch")
    ap.add_argument("--workers", type=int, default=0, help="processes (default: one per core)")
    ap.add_argument(
        "--no-robust", action="store_true", help="[adjust] robust_precision = false (its cost)"
    )
    args = ap.parse_args()
    from mmsqa.adjustment import solve as solve_module
    from mmsqa.adjustment.estimate import adjust_block
    from mmsqa.runtime.parallel import default_workers, process_map

    rng = np.random.default_rng(1)
    t0 = time.perf_counter()
    true_traj, rec_traj, acc, true_cal, nominal, seg, length = _mission(args, rng)
    data = _planes(args, rng, true_traj, rec_traj, true_cal, nominal, seg, length)
    t_make = time.perf_counter() - t0
    cfg = AdjustConfig(attitude=False, robust_precision=not args.no_robust)
    calls = []
    inner = solve_module.normal_equations

    def timed(prob, theta, **kw):
        t = time.perf_counter()
        out = inner(prob, theta, **kw)
        calls.append(time.perf_counter() - t)
        return out

    from mmsqa.adjustment import sparse

    inverse, inner_inverse = [], sparse.Factor.covariance

    def timed_inverse(self, columns=None):
        t = time.perf_counter()
        out = inner_inverse(self, columns)
        inverse.append((time.perf_counter() - t, self.size, self.fill))
        return out

    from mmsqa.adjustment import estimate

    robust, inner_robust = [], estimate.robust_factors

    def timed_robust(*a, **kw):
        t = time.perf_counter()
        out = inner_robust(*a, **kw)
        robust.append(time.perf_counter() - t)
        return out

    solve_module.normal_equations = timed
    sparse.Factor.covariance = timed_inverse
    estimate.robust_factors = timed_robust
    t0 = time.perf_counter()
    workers = args.workers or default_workers()
    res = adjust_block(data, seg, rec_traj, acc, nominal, cfg, process_map(workers), workers)
    total = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lay = res.layout
    err = []
    for s, name in enumerate(lay.sensors):
        c = lay.sensor_correction(res.theta, s)
        err.append(c.lever_arm - (true_cal[name].lever_arm - nominal[name].lever_arm))
    print(
        f"tie planes         {len(np.unique(data.tie_plane)):,} ({len(data.tie_t):,} sampled points)"
    )
    print(f"segments           {len(seg.segments)} in {len(seg.intervals)} laser-on intervals")
    print(
        f"parameters         {lay.size:,} global (+ {3 * len(np.unique(data.tie_plane)):,} plane parameters eliminated)"
    )
    print(f"making the data    {t_make:7.1f} s")
    print(
        f"adjustment         {total:7.1f} s in total, {len(res.iterations)} iterations, "
        f"{len(res.removed)} removal groups, converged: {res.converged}"
    )
    kinds: dict[str, int] = {}
    for r in res.removed:
        kinds[r.kind] = kinds.get(r.kind, 0) + 1
    print(f"removed            {kinds}")
    for r in res.removed[:5]:
        print(f"                   e.g. {r.what}: {r.reason}")
    print(
        f"per iteration      {np.median(calls):7.2f} s (forming the reduced normal equations; median)"
    )
    sec, size, fill = inverse[0]
    print(
        f"covariance         {sec:7.2f} s (selected inverse of {size:,} parameters; factor "
        f"{fill:,} entries, {fill / (size * (size - 1) / 2):.1%} of a dense triangle)"
    )
    if robust:
        print(
            f"robust precision   {robust[0]:7.2f} s (one formation with the scores per time block; "
            f"largest widening {np.sqrt(res.precision_factors.max()):.2f})"
        )
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(
        f"peak memory        {peak:7.0f} MB main, {child:.0f} MB largest worker (RSS, shared pages counted)"
    )
    print(f"sigma0             {res.sigma0:7.3f}")
    err = np.array(err)
    print(
        f"lever-arm error    {np.abs(err[:, :2]).max() * 1000:7.2f} mm horizontal (largest, both sensors), "
        f"{abs(err[0, 2] - err[1, 2]) * 1000:.2f} mm in the vertical difference of the sensors"
    )


if __name__ == "__main__":
    main()
