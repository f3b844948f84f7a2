"""Benchmark: `mmsqa run` on a whole mission against the floor of reading and writing its LAZ.

Prints the total time of the run (segment, planes, adjust, apply, report), its points per
second, the time of plain laspy LAZ read plus write of the same files (lazrs on all cores, in
chunks, to a temporary folder), the ratio of the two (the issue's aim: under four times the
floor) and the peak memory of each, measured in separate processes.

    python benchmarks/bench_run.py [--mission FOLDER]

Without --mission, the city preset is simulated once into benchmarks/data/city.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import CITY, ensure_mission, run_phase  # noqa: E402


def _floor(mission: Path) -> dict:
    import laspy

    from mmsqa.mission import load_mission

    m = load_mission(mission)
    n = 0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        for _, path in m.all_files():
            with laspy.open(path, laz_backend=laspy.LazBackend.LazrsParallel) as reader:
                with laspy.open(Path(out) / path.name, mode="w", header=reader.header, do_compress=True,
                                laz_backend=laspy.LazBackend.LazrsParallel) as writer:  # fmt: skip
                    for pts in reader.chunk_iterator(1_000_000):
                        writer.write_points(pts)
                        n += len(pts)
    return {"points": n, "seconds": time.perf_counter() - t0}


def _run(mission: Path) -> dict:
    from mmsqa.mission import load_mission
    from mmsqa.pipeline import run

    m = load_mission(mission)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        result = run(m, out)
        seconds = time.perf_counter() - t0
        points = sum(f.points for f in result.applied.files)
        s = result.summary
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return {"points": points, "seconds": seconds, "peak_worker_mb": child,
            "control_before": s["separations"]["control"]["rms_before"],
            "control_after": s["separations"]["control"]["rms_after"]}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--mission", type=Path, default=CITY)
    ap.add_argument("--phase", choices=["floor", "run"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.phase:
        import json

        result = {"floor": _floor, "run": _run}[args.phase](args.mission)
        result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps(result))
        return
    ensure_mission(args.mission)
    floor = run_phase(__file__, "floor", args.mission)
    ours = run_phase(__file__, "run", args.mission)
    print(f"mission              {args.mission}")
    print(f"points               {ours['points']:,}")
    print(f"plain read + write   {floor['seconds']:7.1f} s   {floor['points'] / floor['seconds'] / 1e6:6.2f} M points/s   "
          f"peak {floor['peak_rss_mb']:6.0f} MB")  # fmt: skip
    print(f"mmsqa run            {ours['seconds']:7.1f} s   {ours['points'] / ours['seconds'] / 1e6:6.2f} M points/s   "
          f"peak {ours['peak_rss_mb']:6.0f} MB main, {ours['peak_worker_mb']:6.0f} MB per worker")  # fmt: skip
    print(
        f"ratio                {ours['seconds'] / floor['seconds']:7.2f} times the floor (aim: under 4)"
    )
    print(
        f"control separation   {ours['control_before'] * 100:.1f} cm RMS before, {ours['control_after'] * 100:.1f} cm after"
    )


if __name__ == "__main__":
    main()
