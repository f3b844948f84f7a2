"""Benchmark: read a mission, align times, invert the georeferencing of every point.

Prints points per second for plain laspy LAZ reading of the same files (the floor; lazrs
decompresses on all cores) and for the mmsqa stream (read + time conversion + CRS to the local
frame + trajectory interpolation + inverse georeferencing), in one process and with one process per
core over the files, the ratios, and the peak memory of each, measured in separate processes.

    python benchmarks/bench_inverse.py [--mission FOLDER] [--chunk N]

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


def _mmsqa(mission: Path, chunk: int) -> dict:
    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.pointstream import stream_points

    m = load_mission(mission)
    _ = m.local_trajectory  # built once per mission, as in every stage
    n = 0
    t0 = time.perf_counter()
    for sensor, path in m.all_files():
        for batch in stream_points(m, sensor, path, chunk):
            n += len(batch.scanner)
    return {"points": n, "seconds": time.perf_counter() - t0}


def _one_file(job: tuple[str, str, str, int]) -> int:
    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.pointstream import stream_points

    mission, sensor, path, chunk = job
    m = load_mission(mission)
    return sum(len(b.scanner) for b in stream_points(m, sensor, Path(path), chunk, workers=1))


def _mmsqa_parallel(mission: Path, chunk: int) -> dict:
    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.parallel import default_workers, map_processes

    m = load_mission(mission)
    jobs = [(str(mission), s, str(p), chunk) for s, p in m.all_files()]
    t0 = time.perf_counter()
    n = sum(map_processes(_one_file, jobs))
    seconds = time.perf_counter() - t0
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return {"points": n, "seconds": seconds, "workers": default_workers(), "peak_worker_mb": child}


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--mission", type=Path, default=CITY)
    ap.add_argument("--chunk", type=int, default=1_000_000)
    ap.add_argument("--phase", choices=["plain", "mmsqa", "parallel"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.phase:
        run = {"plain": plain_read, "mmsqa": _mmsqa, "parallel": _mmsqa_parallel}[args.phase]
        result = run(args.mission, args.chunk)
        result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps(result))
        return
    ensure_mission(args.mission)
    plain = run_phase(__file__, "plain", args.mission, "--chunk", str(args.chunk))
    ours = run_phase(__file__, "mmsqa", args.mission, "--chunk", str(args.chunk))
    par = run_phase(__file__, "parallel", args.mission, "--chunk", str(args.chunk))
    rate_plain = plain["points"] / plain["seconds"]
    rate_ours = ours["points"] / ours["seconds"]
    print(f"mission            {args.mission}")
    print(f"points             {ours['points']:,}")
    print(
        f"plain laspy read   {rate_plain / 1e6:8.2f} M points/s   {plain['seconds']:7.1f} s   "
        f"peak {plain['peak_rss_mb']:7.0f} MB"
    )
    print(
        f"mmsqa read+inverse {rate_ours / 1e6:8.2f} M points/s   {ours['seconds']:7.1f} s   "
        f"peak {ours['peak_rss_mb']:7.0f} MB"
    )
    rate_par = par["points"] / par["seconds"]
    print(
        f"mmsqa, {par['workers']} processes  {rate_par / 1e6:8.2f} M points/s   {par['seconds']:7.1f} s   "
        f"peak {par['peak_worker_mb']:7.0f} MB per process"
    )
    print(f"ratio              {rate_ours / rate_plain:8.2f} of plain reading speed (one process)")
    print(f"ratio              {rate_par / rate_plain:8.2f} of plain reading speed (all cores)")


if __name__ == "__main__":
    main()
