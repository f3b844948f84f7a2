"""Benchmark: `mmsqa run` on a whole mission against the floor of reading and writing its LAZ.

For each of two set-ups, single-process (one worker, the LAZ codec on one thread) and all cores
(one worker per core, or as many as ``--memory`` allows; the codec on all cores), it prints the
total time of the run (segment, planes, adjust, apply, report), its points per second, the time
of plain laspy LAZ read plus write of the same files in the same set-up (in chunks, to a
temporary folder), measured just before the run and again just after it (this machine's speed
drifts by a third within minutes), the ratio of the run to their mean, and the peak memory of the run with its workers
together (summed proportional set size, sampled; see common.PeakMemory), each phase in a fresh
process.

    python benchmarks/bench_run.py [--preset city|day|dense] [--memory 4GB] [--only single|all]

The mission is simulated once into benchmarks/data/PRESET: city 55 M points; day, the city driven
8 times, 111 M; dense, the city at twice the line rate, 111 M on the city's trajectory.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import HERE, PeakMemory, ensure_mission, run_phase


def _floor(mission: Path, workers: int, memory: str) -> dict:
    import laspy

    from mmsqa.project.mission import load_mission

    backend = laspy.LazBackend.LazrsParallel if workers != 1 else laspy.LazBackend.Lazrs
    m = load_mission(mission)
    n = 0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        for path in m.paths():
            with laspy.open(path, laz_backend=backend) as reader:
                with laspy.open(
                    Path(out) / path.name,
                    mode="w",
                    header=reader.header,
                    do_compress=True,
                    laz_backend=backend,
                ) as writer:
                    for pts in reader.chunk_iterator(1_000_000):
                        writer.write_points(pts)
                        n += len(pts)
    return {"points": n, "seconds": time.perf_counter() - t0, "workers": 0}


def _run(mission: Path, workers: int, memory: str) -> dict:
    from mmsqa.pipeline import run
    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.executing import executor_for

    m = load_mission(mission)
    ex = executor_for(m, workers or None, None, memory or None)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out, PeakMemory() as mem:
        mem.follow()
        result = run(m, out, executor=ex)
        seconds = time.perf_counter() - t0
        points = (
            result.tie_planes.points
        )  # every point read (and corrected, unless the run was red)
        s = result.summary
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return {
        "points": points,
        "seconds": seconds,
        "peak_worker_mb": child,
        "workers": ex.workers,
        "peak_total_mb": mem.peak_mb,
        "main_mb": {k: v for k, v in mem.main_mb.items() if k},
        "control_before": s.separations["control"]["rms_before"],
        "control_after": s.separations["control"]["rms_after"],
        "verdict": s.verdict.status,
        "stages": result.seconds,
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--preset", choices=["city", "day", "dense"], default="city")
    ap.add_argument("--mission", type=Path, help="default: benchmarks/data/PRESET")
    ap.add_argument("--memory", default="", help="memory budget of the all-cores run, e.g. 4GB")
    ap.add_argument("--only", choices=["single", "all"], help="one set-up only")
    ap.add_argument("--phase", choices=["floor", "run"], help=argparse.SUPPRESS)
    ap.add_argument("--workers", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    mission = args.mission or HERE / "data" / args.preset
    if args.phase:
        import json

        result = {"floor": _floor, "run": _run}[args.phase](mission, args.workers, args.memory)
        result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps(result))
        return
    ensure_mission(mission, args.preset)
    print(f"mission              {mission}")
    setups = [("single process", 1, ""), ("all cores", 0, args.memory)]
    if args.only:
        setups = setups[:1] if args.only == "single" else setups[1:]
    for label, workers, memory in setups:
        extra = ["--workers", str(workers), "--memory", memory]
        before = run_phase(__file__, "floor", mission, *extra)
        ours = run_phase(__file__, "run", mission, *extra)
        after = run_phase(__file__, "floor", mission, *extra)
        # the floor on either side of the run: its mean is what the ratio is taken to
        floor = {
            **before,
            "seconds": 0.5 * (before["seconds"] + after["seconds"]),
            "peak_rss_mb": max(before["peak_rss_mb"], after["peak_rss_mb"]),
        }
        budget = f" (budget {memory})" if memory else ""
        print(f"--- {label}: {ours['workers']} worker(s){budget}")
        print(f"points               {ours['points']:,}")
        print(
            f"plain read + write   {floor['seconds']:7.1f} s   {floor['points'] / floor['seconds'] / 1e6:6.2f} M points/s   "
            f"peak {floor['peak_rss_mb']:6.0f} MB (mean of {before['seconds']:.1f} s before the run, "
            f"{after['seconds']:.1f} s after)"
        )
        print(
            f"mmsqa run            {ours['seconds']:7.1f} s   {ours['points'] / ours['seconds'] / 1e6:6.2f} M points/s   "
            f"peak {ours['peak_total_mb']:6.0f} MB in all (PSS of main + workers; RSS {ours['peak_rss_mb']:.0f} MB "
            f"main, {ours['peak_worker_mb']:.0f} MB largest child, shared pages counted in each)"
        )
        lo, hi = sorted(ours["seconds"] / f["seconds"] for f in (before, after))
        print(
            f"ratio                {ours['seconds'] / floor['seconds']:7.2f} times the floor "
            f"({lo:.2f} to {hi:.2f} against either)"
        )
        print(
            "stages               "
            + ", ".join(
                f"{k} {v:.1f} s ({v / floor['seconds']:.2f})" for k, v in ours["stages"].items()
            )
        )
        print(
            "main process, peak PSS per stage: "
            + ", ".join(f"{k} {v:.0f} MB" for k, v in ours["main_mb"].items())
        )
        print(
            f"control separation   {ours['control_before'] * 100:.1f} cm RMS before, "
            f"{ours['control_after'] * 100:.1f} cm after; verdict {ours['verdict']}"
        )


if __name__ == "__main__":
    main()
