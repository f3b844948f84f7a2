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
#: the boresights against what the data determine (the INS's held attitude error in them) and
#: by the data's standard deviation alone, without the INS's stated attitude accuracy
RELATIVE = "boresight in the INS's attitude"
#: the calibration by the stochastic model's standard deviations, before the robust precision
#: widened them (mmsqa.adjustment.sandwich): what main gave before it
MODEL = {"boresight": "boresight (model)", "lever arm": "lever arm (model)"}


def normalised_errors(
    project: Path, truth: Path, settings: dict[str, dict[str, object]] | None = None
) -> dict[str, list[float]]:
    from mmsqa.adjustment.rounds import tie_and_adjust
    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.executors import LocalExecutor, closing
    from mmsqa.segmentation.stage import segment

    mission = load_mission(project)
    if settings:
        mission = mission.with_settings(**settings)
    seg = segment(mission).segmentation
    with closing(LocalExecutor(2)) as ex:
        adj = tie_and_adjust(mission, seg, executor=ex).adjustment
    return errors_of(mission, seg, adj, truth)


def errors_of(mission, seg, adj, truth: Path) -> dict[str, list[float]]:
    """Every estimate with a truth the data can see, divided by its standard deviation."""
    from scipy.spatial.transform import Rotation

    from mmsqa.core.rotation import euler_zyx
    from mmsqa.io.calibration import read_calibration
    from mmsqa.io.sbet import read_sbet

    corr = adj.corrections
    true_cal = read_calibration(truth / "calibration.toml")
    out: dict[str, list[float]] = {g: [] for g in GROUPS}
    out[RELATIVE] = []
    first = corr.sensors[0]
    frame, geo = mission.frame, mission.point_crs.geodetic
    true_traj = read_sbet(truth / "trajectory.sbet").in_frame(frame, geo)
    absorbed = _absorbed_attitude(mission, seg, adj, true_traj)
    data_std = np.sqrt(adj.covariance.diagonal)
    widened = np.ones(adj.layout.size)
    if adj.precision_factors is not None:
        widened[adj.layout.calibration_index] = adj.precision_factors
    model_var = np.append(adj.covariance.diagonal / widened + adj.layout.absorbed_variance(), 0)
    model_std = np.sqrt(model_var)
    for g in MODEL.values():
        out[g] = []
    for s, name in enumerate(corr.sensors):
        nominal, true = mission.calibration[name], true_cal[name]
        want = Rotation.from_matrix(true.matrix @ nominal.matrix.T).as_rotvec()
        got = Rotation.from_matrix(euler_zyx(corr.sensor[s, 0:3])).as_rotvec()
        bore = (got - want) / corr.sensor_std[s, 0:3]
        out["boresight"] += list(bore)
        # what the data determine: the boresight with the INS's held attitude error in it
        out[RELATIVE] += list((got - want - absorbed) / data_std[adj.layout.sensor_index[s, 0:3]])
        lever = true.lever_arm - nominal.lever_arm
        arm = (corr.sensor[s, 3:5] - lever[:2]) / corr.sensor_std[s, 3:5]
        out["lever arm"] += list(arm)
        at = adj.layout.sensor_index[s]
        out[MODEL["boresight"]] += list((got - want) / model_std[at[0:3]])
        out[MODEL["lever arm"]] += list((corr.sensor[s, 3:5] - lever[:2]) / model_std[at[3:5]])
        for axis, v in zip(("roll", "pitch", "heading", "x", "y"), [*bore, *arm], strict=True):
            out.setdefault(f"{name} {axis}", []).append(float(v))
        if name != first:
            ref = true_cal[first].lever_arm[2] - mission.calibration[first].lever_arm[2]
            dz = corr.sensor[s, 5] - corr.sensor[0, 5] - (lever[2] - ref)
            # the standard deviation of the difference, from the covariance
            a, b = adj.layout.sensor_index[s, 5], adj.layout.sensor_index[0, 5]
            var = adj.covariance.entries(np.array([a, b, a]), np.array([a, b, b]))
            out["lever arm"].append(dz / np.sqrt(var[0] + var[1] - 2 * var[2]))
            f = np.sqrt(widened[[a, b]])
            model = var / np.array([f[0] ** 2, f[1] ** 2, f[0] * f[1]])
            out[MODEL["lever arm"]].append(dz / np.sqrt(model[0] + model[1] - 2 * model[2]))
            out.setdefault(f"{name} z - {first} z", []).append(float(out["lever arm"][-1]))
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


def _absorbed_attitude(mission, seg, adj, true_traj) -> np.ndarray:
    """(3,) [rad] the recorded attitude's error about the body axes, averaged over the laser-on
    time where the adjustment holds the attitude: what the boresights take (a common body-frame
    rotation cannot be told from a boresight); the true correction is ``want - this``."""
    from scipy.spatial.transform import Rotation

    t = np.concatenate([np.arange(a, b, 0.1) for a, b in seg.intervals])
    for st in adj.layout.attitude_plan.stretches:  # estimated there: the corrections take it
        t = t[(t < st.start) | (t > st.end)]
    if t.size == 0:
        return np.zeros(3)
    rec = mission.local_trajectory.pose_at(t).rotation
    true = true_traj.pose_at(t).rotation
    # R_rec dB B = R_true B_true: dB = (R_rec^T R_true) B_true B^T
    body = Rotation.from_matrix(np.einsum("nji,njk->nik", rec, true)).as_rotvec()
    return body.mean(axis=0)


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


#: the geometries of the family runs: changes to the small preset's simulation
GEOMETRIES: dict[str, dict[str, object]] = {
    "both-sides": {},  # facades on both sides of every street
    "one-side": {"open_side": True},  # one side open: a park, a river bank
    "long-straight": {"legs": ((220.0, 0.0, 0.008),)},  # no turn, no cross street
    "curves": {"legs": ((60.0, 40.0, 0.010), (60.0, -50.0, 0.005), (60.0, 45.0, 0.0))},
}


def accuracy_of(folder: Path, work: Path, settings: dict[str, dict[str, object]]) -> dict:
    """One simulated mission run as `mmsqa run` adjusts and applies it: the normalised errors,
    every point's RMS 3-D error before and after, the along-track, cross-track and vertical
    RMS after, and inside the GNSS outage against outside it on the same pass; the 1-s bins
    of the along-track, cross-track and vertical squares (``track``) for other measures."""
    import tomllib

    from mmsqa.adjustment.rounds import tie_and_adjust
    from mmsqa.apply.stage import apply_corrections
    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.executors import LocalExecutor, closing
    from mmsqa.segmentation.stage import segment
    from mmsqa.simulate.evaluate import point_errors, track_errors

    mission = load_mission(folder / "project.toml")
    if settings:
        mission = mission.with_settings(**settings)
    seg = segment(mission).segmentation
    with closing(LocalExecutor(2)) as ex:
        adj = tie_and_adjust(mission, seg, executor=ex).adjustment
        apply_corrections(mission, adj.corrections, work / "corrected", executor=ex)
    lidar = work / "corrected" / "lidar"
    total = point_errors(mission, lidar)
    track = track_errors(mission, lidar)
    truth = tomllib.loads((folder / "truth" / "truth.toml").read_text())
    out = {
        "errors": errors_of(mission, seg, adj, folder / "truth"),
        "before": total.before,
        "after": total.after,
        "along_cross_up": track.rms(-np.inf, np.inf),
        "outage_in": float("nan"),
        "outage_out": float("nan"),
    }
    out["track"] = {k: getattr(track, k).tolist() for k in ("start", "count", "squares")}
    outage = [e for e in truth["episodes"] if e["kind"] == "outage"]
    if outage:
        e = outage[0]
        (ps,) = [q for q in truth["passes"] if q["start"] <= e["start"] <= q["end"]] or [None]
        if ps is not None:
            # the outage proper, GNSS off: the episode's end includes the drift's recovery
            # tail; the simulator draws the outage this long (errors._outage)
            length = min(
                truth["simulation"]["config"]["outage_duration"], 0.6 * (ps["end"] - ps["start"])
            )
            a, b = e["start"], min(e["start"] + length, ps["end"])
            out["outage_in"] = track.rms(a, b)[0]
            out["outage_out"] = track.rms_outside(ps["start"], ps["end"], a, b)[0]
    return out


def family_table(results: dict[tuple[str, str], list[dict]]) -> str:
    """Per geometry and family: accuracy (every point's RMS 3-D, its floor, along / across /
    vertical, the outage's along-track against the rest of its pass) and precision (RMS of the
    normalised errors per group, and the share beyond 2.5)."""
    rows = [
        "| geometry | family | seeds | RMS 3-D before [mm] | after [mm] | floor [mm] "
        "| along / cross / vertical [mm] | outage along in/out | boresight | lever arm "
        "| trajectory | beyond 2.5 | boresight in the INS's attitude "
        "| boresight / lever arm (model) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (geometry, family), runs in results.items():
        floor = results.get((geometry, "none"), [])
        acu = np.array([r["along_cross_up"] for r in runs])
        ratio = np.array([r["outage_in"] / r["outage_out"] for r in runs])
        ratio = ratio[np.isfinite(ratio)]
        groups = {g: np.concatenate([np.asarray(r["errors"][g]) for r in runs]) for g in GROUPS}
        pooled = np.concatenate(list(groups.values()))
        rms = {
            g: float(np.sqrt(np.mean(v**2))) if v.size else float("nan") for g, v in groups.items()
        }
        rows.append(
            f"| {geometry} | {family} | {len(runs)} "
            f"| {1000 * np.mean([r['before'] for r in runs]):.1f} "
            f"| {1000 * np.mean([r['after'] for r in runs]):.1f} "
            f"| {1000 * np.mean([r['after'] for r in floor]) if floor else float('nan'):.1f} "
            f"| {' / '.join(f'{1000 * v:.1f}' for v in np.sqrt(np.mean(acu**2, axis=0)))} "
            f"| {np.median(ratio) if ratio.size else float('nan'):.2f} "
            f"| {rms['boresight']:.2f} | {rms['lever arm']:.2f} | {rms['trajectory']:.2f} "
            f"| {np.mean(np.abs(pooled) > 2.5):.1%} "
            f"| {_rms(runs, RELATIVE):.2f} "
            f"| {_rms(runs, MODEL['boresight']):.2f} / {_rms(runs, MODEL['lever arm']):.2f} |"
        )
    pooled = [
        np.concatenate([np.asarray(r["errors"][g]) for g in GROUPS])
        for (_, family), runs in results.items()
        if family != "none"
        for r in runs
    ]
    if pooled:
        share = np.mean(np.abs(np.concatenate(pooled)) > 2.5)
        rows.append(f"\nbeyond 2.5, pooled over the families (the floor aside): {share:.1%}")
    return "\n".join(rows)


def _rms(runs: list[dict], group: str) -> float:
    v = np.concatenate([np.asarray(r["errors"].get(group, []), np.float64) for r in runs])
    return float(np.sqrt(np.mean(v**2))) if v.size else float("nan")


def run_families(args: argparse.Namespace, settings: dict[str, dict[str, object]]) -> None:
    """The family runs: every seed, and for each every geometry, every family and the floor
    (seeds outermost, so that a run cut short holds every family at the seeds it reached)."""
    from mmsqa.simulate.mission import simulate
    from mmsqa.simulate.presets import preset

    families = [f for f in args.families.split(",") if f]
    if "none" not in families:
        families.append("none")  # the floor: the same seeds with no trajectory error
    results: dict[tuple[str, str], list[dict]] = {}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for geometry in args.geometries.split(","):
            for family in families:
                config = preset(args.preset).with_(error_process=family, **GEOMETRIES[geometry])
                runs = results.setdefault((geometry, family), [])
                with tempfile.TemporaryDirectory(prefix="mmsqa-mc-") as tmp:
                    folder = Path(tmp) / "m"
                    if args.keep:  # the same missions for every model tried
                        folder = args.keep / f"{args.preset}-{geometry}-{family}-{seed}"
                    if not (folder / "project.toml").exists():
                        simulate(
                            folder, seed=seed, config=config, show_progress=False, replace=True
                        )
                    one = accuracy_of(folder, Path(tmp) / "run", settings)
                one["seed"] = seed
                runs.append(one)
                print(
                    f"{geometry} {family} seed {seed}: {1000 * one['before']:.1f} -> "
                    f"{1000 * one['after']:.1f} mm RMS 3-D, along/cross/up "
                    + " / ".join(f"{1000 * v:.1f}" for v in one["along_cross_up"])
                    + f" mm, outage along in {1000 * one['outage_in']:.1f} out "
                    f"{1000 * one['outage_out']:.1f} mm",
                    flush=True,
                )
                if args.json:
                    args.json.write_text(
                        json.dumps({f"{g}|{f}": v for (g, f), v in results.items()})
                    )
    print(family_table(results))


def read_results(path: Path) -> dict[tuple[str, str], list[dict]]:
    """The family runs a ``--json`` file holds, keyed as :func:`run_families` keys them."""
    raw = json.loads(path.read_text())
    return {tuple(k.split("|", 1)): v for k, v in raw.items()}  # type: ignore[misc]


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
        help="keep the simulated missions in DIR/<preset>-<seed> (with --families "
        "DIR/<preset>-<geometry>-<family>-<seed>) and reuse those already there "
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
    p.add_argument(
        "--families",
        default="",
        help="comma-separated error processes (mmsqa.simulate.errors.FAMILIES): run each with "
        "apply and report every point's accuracy; the floor (none) is added",
    )
    p.add_argument(
        "--geometries",
        default="both-sides",
        help=f"comma-separated geometries for --families: {', '.join(GEOMETRIES)}",
    )
    p.add_argument(
        "--table",
        type=Path,
        nargs="+",
        metavar="JSON",
        help="print the family table of --json files written by earlier --families runs (the "
        "runs of several, e.g. of other seeds, together)",
    )
    args = p.parse_args()
    if args.table:
        merged: dict[tuple[str, str], list[dict]] = {}
        for path in args.table:
            for key, runs in read_results(path).items():
                merged.setdefault(key, []).extend(runs)
        print(family_table(merged))
        return
    from mmsqa.simulate.mission import simulate
    from mmsqa.simulate.presets import preset

    config = preset(args.preset).with_(**_pairs(args.sim))
    settings: dict[str, dict[str, object]] = {}
    for key, value in _pairs(args.set).items():
        section, _, name = key.partition(".")
        settings.setdefault(section, {})[name] = value

    if args.families:
        run_families(args, settings)
        return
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
