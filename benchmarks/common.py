"""What every benchmark shares: the city mission, simulated once, and phases run in a fresh
process so that each phase's peak memory is its own."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CITY = HERE / "data" / "city"


def ensure_mission(mission: Path) -> None:
    """Simulate the city preset into ``mission`` unless a mission is there already."""
    if not (mission / "project.toml").exists():
        from mmsqa.simulate.mission import simulate

        print(f"simulating the city mission into {mission} (once) ...", flush=True)
        simulate(mission, seed=1, preset_name="city")


def run_phase(script: str, name: str, mission: Path, *extra: str) -> dict:
    """Run ``script --phase name --mission mission *extra`` and return the JSON it prints last."""
    cmd = [sys.executable, script, "--phase", name, "--mission", str(mission), *extra]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def plain_read(
    mission: Path, chunk: int = 1_000_000, dims: tuple[str, ...] = ("x", "y", "z", "gps_time")
) -> dict:
    """The floor: read every LAZ file of ``mission`` with plain laspy (lazrs on all cores), in
    chunks, touching the dimensions ``dims`` the measured stage needs."""
    import laspy

    from mmsqa.mission import load_mission

    n = 0
    t0 = time.perf_counter()
    for _, path in load_mission(mission).all_files():
        with laspy.open(path, laz_backend=laspy.LazBackend.LazrsParallel) as reader:
            for pts in reader.chunk_iterator(chunk):
                _ = [pts[d] for d in dims]
                n += len(pts)
    return {"points": n, "seconds": time.perf_counter() - t0}
