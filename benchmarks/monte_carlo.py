"""Does the reported precision describe the errors? Monte Carlo over simulated missions.

For every seed a mission is simulated, segmented, its tie planes extracted and adjusted (as `mmsqa
run` does, coarse to fine), and every estimate that has a truth the data can see is divided by its
reported standard deviation:

* the boresight corrections (as rotations about the body axes: the true one is
  ``B_true B_nominal^T``);
* the horizontal lever-arm corrections, and the vertical ones relative to the first sensor (the
  vertical lever arm common to all sensors is the trajectory height's);
* the trajectory position correction every 2 s of every laser-on interval (true minus recorded
  position, the common vertical lever arm taken into the height).

Prints, per group and in all, the RMS of the normalised errors (1 when the standard deviations
describe the errors) and the share beyond 2.5 (1.2 % for a normal distribution), as a Markdown
table; ``--json`` writes every normalised error. Not a timed test: a benchmark of honesty.

    python benchmarks/monte_carlo.py --preset small --seeds 20
    python benchmarks/monte_carlo.py --sim wander=0 --set segment.max_duration=10
    python benchmarks/monte_carlo.py --preset city --seeds 3 --keep /tmp/mc-sims
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

GROUPS = ("boresight", "lever arm", "trajectory")


def normalised_errors(
    project: Path, truth: Path, settings: dict[str, dict[str, object]] | None = None
) -> dict[str, list[float]]:
    from scipy.spatial.transform import Rotation

    from mmsqa.adjustment.rounds import tie_and_adjust
    from mmsqa.io.calibration import read_calibration
    from mmsqa.io.sbet import read_sbet
    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.executors import LocalExecutor, closing
    from mmsqa.segmentation.stage import segment

    mission = load_mission(project)
    if settings:
        mission = mission.with_settings(**settings)
    seg = segment(mission).segmentation
    with closing(LocalExecutor(2)) as ex:
        adj = tie_and_adjust(mission, seg, executor=ex).adjustment
    corr = adj.corrections
    true_cal = read_calibration(truth / "calibration.toml")
    out: dict[str, list[float]] = {g: [] for g in GROUPS}
    first = corr.sensors[0]
    for s, name in enumerate(corr.sensors):
        nominal, true = mission.calibration[name], true_cal[name]
        want = Rotation.from_matrix(true.matrix @ nominal.matrix.T).as_rotvec()
        from mmsqa.core.rotation import euler_zyx

        got = Rotation.from_matrix(euler_zyx(corr.sensor[s, 0:3])).as_rotvec()
        bore = (got - want) / corr.sensor_std[s, 0:3]
        out["boresight"] += list(bore)
        lever = true.lever_arm - nominal.lever_arm
        arm = (corr.sensor[s, 3:5] - lever[:2]) / corr.sensor_std[s, 3:5]
        out["lever arm"] += list(arm)
        for axis, v in zip(("roll", "pitch", "heading", "x", "y"), [*bore, *arm], strict=True):
            out.setdefault(f"{name} {axis}", []).append(float(v))
        if name != first:
            ref = true_cal[first].lever_arm[2] - mission.calibration[first].lever_arm[2]
            dz = corr.sensor[s, 5] - corr.sensor[0, 5] - (lever[2] - ref)
            # the standard deviation of the difference, from the covariance
            a, b = adj.layout.sensor_index[s, 5], adj.layout.sensor_index[0, 5]
            var = adj.covariance.entries(np.array([a, b, a]), np.array([a, b, b]))
            out["lever arm"].append(dz / np.sqrt(var[0] + var[1] - 2 * var[2]))
            out.setdefault(f"{name} z - {first} z", []).append(float(out["lever arm"][-1]))
    frame, geo = mission.frame, mission.point_crs.geodetic
    true_traj = read_sbet(truth / "trajectory.sbet").in_frame(frame, geo)
    t = np.concatenate([np.arange(a + 1.0, b - 1.0, 2.0) for a, b in seg.intervals])
    common = np.mean(
        [true_cal[n].lever_arm[2] - mission.calibration[n].lever_arm[2] for n in corr.sensors]
    )
    want_p = true_traj.pose_at(t).position - mission.local_trajectory.pose_at(t).position
    # a vertical lever arm common to the sensors moves the points as a height would (body z
    # down, level vehicle): the trajectory correction takes it
    want_p[:, 2] -= common
    err = (corr.position_at(t) - want_p) / corr.position_std_at(t)
    out["trajectory"] += list(err.ravel())
    return out


def _row(name: str, e: np.ndarray) -> str:
    return (
        f"| {name} | {e.size} | {np.sqrt(np.mean(e**2)):.2f} | {np.mean(np.abs(e) > 2.5):.1%} "
        f"| {np.mean(e):+.2f} |"
    )


def table(errors: dict[str, list[float]]) -> str:
    """Per group, then per parameter, then all groups together: count, RMS, share beyond 2.5,
    mean of the normalised errors."""
    rows = [
        "| group | normalised errors | RMS | share beyond 2.5 | mean |",
        "|---|---|---|---|---|",
    ]
    rows += [
        _row(g, np.asarray(errors[g])) for g in [*GROUPS, *(k for k in errors if k not in GROUPS)]
    ]
    rows.append(_row("all", np.concatenate([np.asarray(errors[g]) for g in GROUPS])))
    return "\n".join(rows)


def _pairs(items: list[str]) -> dict[str, object]:
    """``["a=1", "b=[0, 0]"]`` -> ``{"a": 1, "b": [0, 0]}`` (values are JSON; lists become
    tuples, as the simulation settings hold them)."""
    out: dict[str, object] = {}
    for item in items:
        key, _, value = item.partition("=")
        v = json.loads(value)
        out[key.strip()] = tuple(v) if isinstance(v, list) else v
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="small")
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--first-seed", type=int, default=1000, help="seeds no test is tuned to")
    p.add_argument("--json", type=Path)
    p.add_argument(
        "--keep",
        type=Path,
        metavar="DIR",
        help="keep the simulated missions in DIR/<preset>-<seed> and reuse those already there "
        "(a city mission takes about 20 minutes to simulate); without it they are deleted",
    )
    p.add_argument(
        "--sim",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change the preset's simulation setting KEY (a JSON value), e.g. --sim drift=0",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="a project setting (a JSON value), e.g. --set adjust.variance_components=false",
    )
    args = p.parse_args()
    from mmsqa.simulate.mission import simulate
    from mmsqa.simulate.presets import preset

    config = preset(args.preset).with_(**_pairs(args.sim))
    settings: dict[str, dict[str, object]] = {}
    for key, value in _pairs(args.set).items():
        section, _, name = key.partition(".")
        settings.setdefault(section, {})[name] = value

    errors: dict[str, list[float]] = {g: [] for g in GROUPS}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        if args.keep:
            folder = args.keep / f"{args.preset}-{seed}"
            if args.sim:  # a changed simulation is another mission
                folder = folder.with_name(folder.name + "-" + "-".join(sorted(args.sim)))
            if not (folder / "project.toml").exists():
                simulate(folder, seed=seed, config=config, show_progress=False, replace=True)
            one = normalised_errors(folder / "project.toml", folder / "truth", settings)
        else:
            with tempfile.TemporaryDirectory(prefix="mmsqa-mc-") as tmp:
                sim = simulate(Path(tmp) / "m", seed=seed, config=config, show_progress=False)
                one = normalised_errors(sim.project, sim.folder / "truth", settings)
        for g, v in one.items():
            errors.setdefault(g, []).extend(v)
        rms = {g: float(np.sqrt(np.mean(np.square(one[g])))) for g in GROUPS}
        print(f"seed {seed}: " + ", ".join(f"{g} {v:.2f}" for g, v in rms.items()), flush=True)
    print(table(errors))
    if args.json:
        args.json.write_text(json.dumps(errors))


if __name__ == "__main__":
    main()
