"""Simulate a whole mission and write it in exactly the formats a real survey delivers.

Output folder::

    project.toml              the project file (inputs, CRS)
    calibration.toml          the nominal mounting calibration (with its errors)
    trajectory.sbet           the recorded trajectory (with its errors)
    trajectory.smrmsg         its reported accuracy
    control.csv               surveyed control and check points (with survey noise)
    lidar/passNN_S.laz        LAS 1.4 / format 6, adjusted standard GPS time, WKT CRS
    truth/                    what really happened: truth.toml, calibration.toml, trajectory.sbet,
                              control.csv, surfaces.csv and lidar/passNN_S.laz with the true
                              coordinates, the scanner vector, the surface id and the range noise

The LAS points are georeferenced the way the real system does it: with the recorded trajectory and
the nominal calibration. Scanning is streamed chunk by chunk, so missions of any size fit in memory.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime as dt
import io
import logging
import os
import shutil
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import laspy
import numpy as np

from .. import __version__
from ..core.frames import LocalFrame, PointCrs, crs_from_user, ecef_to_geodetic
from ..core.georeference import SensorCalibration
from ..core.gpstime import ADJUSTED_OFFSET, SECONDS_PER_WEEK, gps_seconds_from_utc
from ..core.local_trajectory import LocalTrajectory
from ..core.rotation import euler_zyx
from ..core.trajectory import Trajectory, TrajectoryAccuracy
from ..errors import OutputError
from ..io.atomic import atomic_write_text
from ..io.calibration import write_calibration
from ..io.control import ControlSet, write_control
from ..io.las import LasSink
from ..io.sbet import write_sbet
from ..io.serialize import write_toml
from ..io.smrmsg import write_smrmsg
from ..project.provenance import provenance
from ..runtime.progress import progress
from .corridor import TARGET_RADIUS, Corridor, build_corridor
from .errors import family_errors
from .motion import drive
from .perturb import TrajectoryErrors, trajectory_errors
from .presets import SimulationConfig, preset
from .sampling import _scan_chunk
from .scanner import fire

__all__ = ["simulate", "SimulationResult", "TRUTH_DIMS"]

log = logging.getLogger(__name__)

#: extra dimensions of the truth LAZ files
TRUTH_DIMS = (
    ("surface_id", np.int32, "id of the scene surface hit (truth/surfaces.csv)"),
    ("target_id", np.int32, "index of the target disc hit, -1 for none"),
    ("scanner_x", np.float64, "scanner-frame vector x [m]"),
    ("scanner_y", np.float64, "scanner-frame vector y [m]"),
    ("scanner_z", np.float64, "scanner-frame vector z [m]"),
    ("range_noise", np.float32, "range noise added to the true range [m]"),
)


@dataclass(frozen=True)
class SimulationResult:
    folder: Path
    project: Path
    point_count: int
    files: int
    seconds_of_scanning: float


def _las_header(crs: PointCrs, offset: np.ndarray, scale: float, truth: bool) -> laspy.LasHeader:
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.offsets = offset
    header.scales = np.array([scale] * 3)
    header.global_encoding.gps_time_type = laspy.header.GpsTimeType.STANDARD
    header.add_crs(crs.crs)
    header.system_identifier = "mmsqa simulated MMS"
    header.generating_software = f"mmsqa {__version__}"
    if truth:
        header.add_extra_dims(
            [
                laspy.ExtraBytesParams(name, dtype, description=doc[:31])
                for name, dtype, doc in TRUTH_DIMS
            ]
        )
    return header


def _calibrations(
    cfg: SimulationConfig, rng: np.random.Generator
) -> tuple[
    dict[str, SensorCalibration], dict[str, SensorCalibration], dict[str, dict[str, list[float]]]
]:
    true, nominal, errors = {}, {}, {}
    for spec in cfg.scanners:
        t = SensorCalibration(spec.name, np.array(spec.lever_arm), np.radians(spec.boresight_deg))
        d_bore = np.radians(np.broadcast_to(cfg.boresight_error_deg, 3)) * rng.choice(
            [-1.0, 1.0], 3
        )
        d_lever = cfg.lever_arm_error * rng.choice([-1.0, 1.0], 3)
        true[spec.name] = t
        # nominal = true + error; the adjustment must find the correction = -error
        nominal[spec.name] = SensorCalibration(
            spec.name, t.lever_arm + d_lever, t.boresight + d_bore
        )
        errors[spec.name] = {
            "lever_arm_m": d_lever.tolist(),
            "boresight_deg": np.degrees(d_bore).tolist(),
            # stamped - measured: the adjustment's latency correction is its negative
            "time_stamp_error_s": spec.time_stamp_error,
        }
    return true, nominal, errors


def _accuracy(
    cfg: SimulationConfig, errs: TrajectoryErrors, t_sow: np.ndarray
) -> TrajectoryAccuracy:
    step = 1.0 / cfg.accuracy_rate
    t_acc = np.arange(np.ceil(t_sow[0]), t_sow[-1], step)
    pos = np.column_stack([np.interp(t_acc, t_sow, errs.rms[:, k]) for k in range(3)])
    grow = (pos.sum(1) / np.sum(cfg.base_rms))[:, None]
    vel = np.array([0.004, 0.004, 0.006]) * grow
    att = np.column_stack([np.interp(t_acc, t_sow, errs.attitude_rms[:, k]) for k in range(3)])
    return TrajectoryAccuracy(t_acc, pos, vel, att)


def _write_project(out: Path, cfg: SimulationConfig, sensors: list[str]) -> Path:
    text = f"""# mmsqa project: a mission simulated by `mmsqa simulate` (preset {cfg.preset}).
# Paths are relative to this file. The truth is in truth/ and is not an input.

[project]
name = "simulated-{cfg.preset}"
output = "qa"

[trajectory]
file = "trajectory.sbet"
format = "sbet"
accuracy = "trajectory.smrmsg"

[calibration]
file = "calibration.toml"

[control]
file = "control.csv"

[qa]  # the contract the simulated survey is judged against (ASPRS Edition 2 classes)
horizontal_rmse = {cfg.qa_horizontal_rmse}
vertical_rmse = {cfg.qa_vertical_rmse}
relative_rmse = {cfg.qa_relative_rmse}
"""
    for name in sensors:
        text += f'\n[[sensors]]\nname = "{name}"\nfiles = ["lidar/*_{name}.laz"]\n'
    path = out / "project.toml"
    atomic_write_text(path, text)
    return path


def _select_control(
    cfg: SimulationConfig,
    corridor: Corridor,
    rng: np.random.Generator,
    crs: PointCrs,
    frame: LocalFrame,
) -> tuple[ControlSet, ControlSet, list[int]]:
    cands = corridor.control
    planes = [c for c in cands if c[0] == "plane"]
    targets = [c for c in cands if c[0] == "target"]

    def pick(items: list[Any], n: int) -> list[Any]:
        return [items[i] for i in sorted(rng.choice(len(items), min(n, len(items)), replace=False))]

    chosen = pick(planes, cfg.control_planes) + pick(targets, cfg.control_targets)
    n = len(chosen)
    # exactly this share of check points (at least two), the rest control
    roles = np.full(n, "control", dtype=object)
    roles[rng.permutation(n)[: max(2, round(cfg.check_fraction * n))]] = "check"
    roles = roles.astype(str)
    true_local = np.array([c[2] for c in chosen])
    noisy_local = true_local + rng.normal(0.0, cfg.survey_sigma, true_local.shape)
    to_crs = lambda p: crs.from_ecef(frame.to_ecef(p))  # noqa: E731
    ids = tuple(f"{'T' if c[0] == 'target' else 'P'}{i + 1:03d}" for i, c in enumerate(chosen))
    kinds = np.array([c[0] for c in chosen])
    sig = np.full(n, cfg.survey_sigma)
    # the targets' shapes and sizes in the control file, where they are not all the default discs
    targets_of = corridor.scene.targets
    shape = np.array(
        [
            ("square" if targets_of[c[3]][3] is not None else "disc")
            if c[0] == "target" and cfg.target_shape != "disc"
            else ""
            for c in chosen
        ]
    )
    size = np.where(shape != "", 2 * TARGET_RADIUS, np.nan)
    surveyed = ControlSet(ids, to_crs(noisy_local), kinds, roles, sig, sig, None, shape, size)
    truth = ControlSet(ids, to_crs(true_local), kinds, roles, sig, sig, None, shape, size)
    return surveyed, truth, [c[1] for c in chosen]


def simulate(
    out: str | Path,
    seed: int = 1,
    preset_name: str = "small",
    config: SimulationConfig | None = None,
    show_progress: bool = True,
    replace: bool = False,
) -> SimulationResult:
    """Simulate a mission into folder ``out`` (absent or empty; with ``replace``, a mission
    simulated before is replaced). The mission is built in a temporary folder beside ``out`` and
    renamed into place when complete: a failed or interrupted run leaves nothing half-written."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        if not replace:
            raise OutputError(
                f"{out}: the folder is not empty; choose a new folder for the simulated mission, "
                "or replace a mission simulated before with --replace"
            )
        if not (out / "truth" / "truth.toml").is_file():
            raise OutputError(f"{out}: not a mission simulated by mmsqa; refusing to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    try:
        result = _simulate_into(work, seed, preset_name, config, show_progress)
        old = None
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, old)
        os.replace(work, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return dataclasses.replace(result, folder=out, project=out / result.project.name)


def _simulate_into(
    out: Path, seed: int, preset_name: str, config: SimulationConfig | None, show_progress: bool
) -> SimulationResult:
    cfg = config or preset(preset_name)
    rng = np.random.default_rng(seed)
    crs = PointCrs.from_crs(crs_from_user(cfg.crs))
    frame = LocalFrame.at(
        crs.geodetic, np.radians(cfg.origin_lat), np.radians(cfg.origin_lon), cfg.origin_height
    )
    corridor = build_corridor(cfg, rng)
    motion = drive(cfg, corridor)
    scene = corridor.scene

    gps0 = gps_seconds_from_utc(dt.datetime.fromisoformat(cfg.start_utc))
    week = int(gps0 // SECONDS_PER_WEEK)
    sow = gps0 - week * SECONDS_PER_WEEK + motion.time
    wander = 0.4 + 1e-4 * motion.time

    lat, lon, h = ecef_to_geodetic(frame.geocentric, crs.geodetic, frame.to_ecef(motion.position))
    plain = Trajectory(sow, lat, lon, h, motion.roll, motion.pitch, motion.heading)
    true_sbet = Trajectory.from_local(
        plain.in_frame(frame, crs.geodetic), frame, crs.geodetic, wander
    )
    true_local = true_sbet.in_frame(frame, crs.geodetic)
    # the direction of travel, for the error processes that follow the track
    velocity = np.gradient(true_local.position[:, :2], motion.time, axis=0)
    speed = np.linalg.norm(velocity, axis=1, keepdims=True)
    travel = np.where(speed > 0.1, velocity / np.maximum(speed, 1e-9), [1.0, 0.0])
    # a family's errors come from a stream of their own, so that with one seed every family
    # (and the floor, "none") has the same scene, calibration, control and noise: paired
    errs = (
        trajectory_errors(cfg, motion.time, motion.passes, rng)
        if cfg.error_process == "bump"
        else family_errors(
            cfg, motion.time, motion.passes, travel, np.random.default_rng([seed, 36])
        )
    )
    rec_sbet = Trajectory.from_local(
        LocalTrajectory(
            sow,
            true_local.position + errs.position,
            euler_zyx(errs.attitude) @ true_local.rotation
            if errs.attitude.any()
            else true_local.rotation,
        ),
        frame,
        crs.geodetic,
        wander,
    )
    rec_local = rec_sbet.in_frame(frame, crs.geodetic)
    accuracy = _accuracy(cfg, errs, sow)
    calib_true, calib_nominal, calib_errors = _calibrations(cfg, rng)

    # files a survey delivers
    (out / "lidar").mkdir(parents=True, exist_ok=True)
    (out / "truth" / "lidar").mkdir(parents=True, exist_ok=True)
    write_sbet(out / "trajectory.sbet", rec_sbet)
    write_smrmsg(out / "trajectory.smrmsg", accuracy)
    write_calibration(
        out / "calibration.toml",
        calib_nominal,
        "nominal values, as used to georeference the LAS files",
    )
    surveyed, control_truth, control_surfaces = _select_control(cfg, corridor, rng, crs, frame)
    write_control(out / "control.csv", surveyed)

    # the scanning, streamed pass by pass, sensor by sensor, chunk by chunk
    centre = crs.from_ecef(frame.to_ecef(np.zeros((1, 3))))[0]
    offset = np.round(centre / 1000.0) * 1000.0
    las_header = _las_header(crs, offset, 0.001, truth=False)
    truth_header = _las_header(crs, offset, 0.00001, truth=True)
    to_crs = lambda p: crs.from_ecef(frame.to_ecef(p))  # noqa: E731
    week_start_adjusted = week * SECONDS_PER_WEEK - ADJUSTED_OFFSET
    total = 0
    bar = progress(
        total=len(cfg.scanners)
        * sum(int(np.ceil((pe - ps) / cfg.chunk_seconds)) for ps, pe in motion.passes),
        desc="scanning",
        unit="chunk",
        disable=not show_progress,
    )
    for j, spec in enumerate(cfg.scanners):
        phase = np.radians(0.37 * (j + 1))
        for k, (ps, pe) in enumerate(motion.passes, start=1):
            name = f"pass{k:02d}_{spec.name}.laz"
            with (
                LasSink(out / "lidar" / name, las_header) as sink,
                LasSink(out / "truth" / "lidar" / name, truth_header) as truth_sink,
            ):
                for a in np.arange(ps, pe, cfg.chunk_seconds):
                    ta, tb = sow[0] + a, sow[0] + min(a + cfg.chunk_seconds, pe)
                    total += _scan_chunk(
                        spec,
                        j,
                        k,
                        fire(spec, ta, tb, phase),
                        scene,
                        rng,
                        true_local,
                        rec_local,
                        calib_true[spec.name],
                        calib_nominal[spec.name],
                        to_crs,
                        week_start_adjusted,
                        sink,
                        truth_sink,
                    )
                    bar.update(1)
    bar.close()

    # the truth
    truth = out / "truth"
    write_sbet(truth / "trajectory.sbet", true_sbet)
    write_calibration(truth / "calibration.toml", calib_true, "true values")
    write_control(truth / "control.csv", control_truth)
    _write_surfaces(truth / "surfaces.csv", scene.surface_table())
    summary = {
        "simulation": {
            "seed": seed,
            "preset": cfg.preset,
            "mmsqa": __version__,
            "gps_week": week,
            "points": total,
            "config": asdict(cfg),
        },
        "frame": {
            "origin_lat_deg": cfg.origin_lat,
            "origin_lon_deg": cfg.origin_lon,
            "origin_height_m": cfg.origin_height,
        },
        "passes": [
            {"number": k, "start": float(sow[0] + a), "end": float(sow[0] + b), "direction": d}
            for k, ((a, b), d) in enumerate(zip(motion.passes, motion.directions, strict=True), 1)
        ],
        "episodes": [
            {
                "kind": e.kind,
                "start": float(sow[0] + e.start),
                "end": float(sow[0] + e.end),
                "peak_m": e.peak,
                "direction_enu": list(e.direction),
                "attitude_peak_deg": list(e.attitude_deg),
            }
            for e in errs.episodes
        ],
        "calibration_errors": {"comment": "nominal - true", **calib_errors},
        "provenance": provenance(),
        "control_surfaces": dict(zip(control_truth.ids, map(int, control_surfaces), strict=True)),
    }
    write_toml(truth / "truth.toml", summary)
    project = _write_project(out, cfg, [s.name for s in cfg.scanners])
    log.info("simulated %d points into %s", total, out)
    return SimulationResult(
        out, project, total, len(cfg.scanners) * cfg.passes, sum(b - a for a, b in motion.passes)
    )


def _write_surfaces(path: Path, rows: list[dict]) -> None:
    """Surface table; centres and normals in the simulator's ENU frame (truth.toml [frame])."""
    fields = ["id", "kind", "cx", "cy", "cz", "nx", "ny", "nz", "half_u", "half_v"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: (f"{v:.6f}" if isinstance(v, float) else v) for k, v in row.items()})
    atomic_write_text(path, buf.getvalue())
