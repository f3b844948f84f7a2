"""What every benchmark shares: the city mission, simulated once, and phases run in a fresh
process so that each phase's peak memory is its own."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CITY = HERE / "data" / "city"


def ensure_mission(mission: Path, preset: str = "city") -> None:
    """Simulate ``preset`` into ``mission`` unless a mission is there already (the simulator
    writes in chunks of scan time: a mission of any size is never held in memory)."""
    if not (mission / "project.toml").exists():
        from mmsqa.simulate.mission import simulate

        print(f"simulating the {preset} mission into {mission} (once) ...", flush=True)
        simulate(mission, seed=1, preset_name=preset)


def run_phase(script: str, name: str, mission: Path, *extra: str) -> dict:
    """Run ``script --phase name --mission mission *extra`` in a fresh process and return the
    JSON it prints last."""
    cmd = [sys.executable, script, "--phase", name, "--mission", str(mission), *extra]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def plain_read(
    mission: Path, chunk: int = 1_000_000, dims: tuple[str, ...] = ("x", "y", "z", "gps_time")
) -> dict:
    """The floor: read every LAZ file of ``mission`` with plain laspy (lazrs on all cores), in
    chunks, touching the dimensions ``dims`` the measured stage needs."""
    import laspy

    from mmsqa.project.mission import load_mission

    n = 0
    t0 = time.perf_counter()
    for path in load_mission(mission).paths():
        with laspy.open(path, laz_backend=laspy.LazBackend.LazrsParallel) as reader:
            for pts in reader.chunk_iterator(chunk):
                _ = [pts[d] for d in dims]
                n += len(pts)
    return {"points": n, "seconds": time.perf_counter() - t0}


def _pss_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/smaps_rollup") as fh:
            for line in fh:
                if line.startswith("Pss:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        for task in os.listdir(f"/proc/{p}/task") if os.path.isdir(f"/proc/{p}/task") else []:
            try:
                with open(f"/proc/{p}/task/{task}/children") as fh:
                    todo += [int(c) for c in fh.read().split()]
            except OSError:
                pass
    return out


class PeakMemory:
    """The peak of the memory this process and all its worker processes really use together:
    the sum of their proportional set sizes (Linux /proc), sampled every ``every`` seconds.
    A forked worker's RSS counts the parent's pages it shares; PSS splits shared pages among
    the processes that share them, so the sum is the machine's memory in use. Also the peak of
    this process alone, per ``stage`` (set it as the work moves on)."""

    def __init__(self, every: float = 0.2) -> None:
        self.every, self.peak_mb = every, 0.0
        self.stage = ""
        self.main_mb: dict[str, float] = {}  #: stage -> peak PSS of this process alone [MB]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self) -> None:
        while not self._stop.is_set():
            me = os.getpid()
            sizes = {p: _pss_kb(p) / 1024 for p in _descendants(me)}
            self.peak_mb = max(self.peak_mb, sum(sizes.values()))
            self.main_mb[self.stage] = max(self.main_mb.get(self.stage, 0.0), sizes.get(me, 0.0))
            self._stop.wait(self.every)

    def follow(self, logger: str = "mmsqa.pipeline") -> None:
        """Take the stage from the INFO messages of ``logger`` (the pipeline's)."""
        import logging

        meter = self

        class _Stage(logging.Handler):
            def emit(self, record: logging.LogRecord) -> None:
                text = record.getMessage()
                if not text.startswith("stage times"):  # the run's last line, not a stage
                    meter.stage = text.split(",")[0]

        log = logging.getLogger(logger)
        log.setLevel(logging.INFO)
        log.addHandler(_Stage(logging.INFO))

    def __enter__(self) -> PeakMemory:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
