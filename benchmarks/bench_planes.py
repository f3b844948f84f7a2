"""Benchmark: the planes stage (extraction per file and tile, matching, selection, control).

Prints points per second of the whole stage (all files, one process per core over the files),
its ratio to plain laspy LAZ reading of the same files (the floor; lazrs decompresses on all
cores), and the peak memory of each, measured in separate processes.

    python benchmarks/bench_planes.py [--mission FOLDER]

Without --mission, the city preset is simulated once into benchmarks/data/city.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import CITY, ensure_mission, plain_read, run_phase


def _planes(mission: Path) -> dict:
    from mmsqa.planes.stage import extract_tie_planes
    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.parallel import default_workers

    m = load_mission(mission)
    t0 = time.perf_counter()
    stage = extract_tie_planes(m)
    seconds = time.perf_counter() - t0
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return {
        "points": stage.points,
        "seconds": seconds,
        "workers": default_workers(),
        "peak_worker_mb": child,
        "patches": stage.patches,
        "ties": len(stage.ties),
        "candidates": stage.candidates,
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--mission", type=Path, default=CITY)
    ap.add_argument("--phase", choices=["plain", "planes"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.phase:
        result = {
            "plain": lambda m: plain_read(m, dims=("x", "y", "z", "gps_time", "intensity")),
            "planes": _planes,
        }[args.phase](args.mission)
        result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps(result))
        return
    ensure_mission(args.mission)
    plain = run_phase(__file__, "plain", args.mission)
    ours = run_phase(__file__, "planes", args.mission)
    rate_plain = plain["points"] / plain["seconds"]
    rate = ours["points"] / ours["seconds"]
    print(f"mission            {args.mission}")
    print(f"points             {ours['points']:,}")
    print(
        f"plain laspy read   {rate_plain / 1e6:8.2f} M points/s   {plain['seconds']:7.1f} s   "
        f"peak {plain['peak_rss_mb']:7.0f} MB"
    )
    print(
        f"mmsqa planes       {rate / 1e6:8.2f} M points/s   {ours['seconds']:7.1f} s   "
        f"peak {ours['peak_rss_mb']:7.0f} MB main, {ours['peak_worker_mb']:7.0f} MB per worker "
        f"({ours['workers']} workers)"
    )
    print(
        f"found              {ours['patches']:,} patches, {ours['candidates']:,} tie planes, "
        f"{ours['ties']:,} selected"
    )
    print(f"ratio              {rate / rate_plain:8.2f} of plain reading speed")


if __name__ == "__main__":
    main()
