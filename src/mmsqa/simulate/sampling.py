"""One chunk of a simulated pass scanned: every beam's return on the scene, the delivered point
(georeferenced with the delivered trajectory and calibration) and its truth, and the beam
numbers of a multi-beam sensor."""

from __future__ import annotations

from collections.abc import Callable

import laspy
import numpy as np
from numpy.typing import NDArray

from ..core.georeference import SensorCalibration, georeference
from ..core.local_trajectory import LocalTrajectory, Pose
from ..io.las import LasSink
from .presets import ScannerSpec
from .scanner import Pulses, beam_directions, unit_beams
from .scene import Scene

__all__ = []


def _scan_chunk(
    spec: ScannerSpec,
    j: int,
    k: int,
    pulses: Pulses,
    scene: Scene,
    rng: np.random.Generator,
    true_local: LocalTrajectory,
    rec_local: LocalTrajectory,
    calib_true: SensorCalibration,
    calib_nominal: SensorCalibration,
    to_crs: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    week_start_adjusted: float,
    sink: LasSink,
    truth_sink: LasSink,
) -> int:
    """Scan one chunk of pulses; write the delivered and the true points; return their number."""
    pose = true_local.pose_at(pulses.time)
    origins, dirs = beam_directions(pose, calib_true, pulses.theta, pulses.elevation)
    hits = scene.cast(origins, dirs, spec.max_range, k, rng)
    keep = np.isfinite(hits.range)
    n = int(keep.sum())
    if n == 0:
        return 0
    t, theta, rng_true = pulses.time[keep], pulses.theta[keep], hits.range[keep]
    noise = rng.normal(0.0, spec.range_noise, n)
    r = unit_beams(theta, pulses.elevation[keep]) * (rng_true + noise)[:, None]
    x_true = georeference(r, Pose(pose.position[keep], pose.rotation[keep]), calib_true)
    # the system georeferences at the time the point was stamped with
    stamped = t + spec.time_stamp_error
    x_rec = georeference(r, rec_local.pose_at(stamped), calib_nominal)
    intensity = hits.reflectivity[keep] * np.sqrt(10.0 / np.maximum(rng_true, 10.0))
    intensity = np.clip(intensity * (1 + 0.05 * rng.standard_normal(n)), 0, 1) * 65535
    for target, xyz, is_truth in ((sink, x_rec, False), (truth_sink, x_true, True)):
        rec = laspy.ScaleAwarePointRecord.zeros(n, header=target.header)
        c = to_crs(xyz)
        rec.x, rec.y, rec.z = c[:, 0], c[:, 1], c[:, 2]
        rec.gps_time = stamped + week_start_adjusted
        rec.intensity = intensity.astype(np.uint16)
        rec.return_number = np.ones(n, np.uint8)
        rec.number_of_returns = np.ones(n, np.uint8)
        rec.scanner_channel = np.full(n, j, np.uint8)
        if spec.beams_deg:  # the beam ("ring") of a multi-beam sensor, as its exports carry it
            rec.user_data = _beam_index(spec, pulses.elevation[keep])
        rec.scan_angle = np.round(np.degrees(theta) / 0.006).astype(np.int16)
        rec.point_source_id = np.full(n, k, np.uint16)
        if is_truth:
            rec.surface_id = hits.surface_id[keep]
            rec.target_id = hits.target_id[keep]
            rec.scanner_x, rec.scanner_y, rec.scanner_z = r[:, 0], r[:, 1], r[:, 2]
            rec.range_noise = noise.astype(np.float32)
        target.write(rec)
    return n


def _beam_index(spec: ScannerSpec, elevation: NDArray[np.float64]) -> NDArray[np.uint8]:
    beams = np.radians(np.asarray(spec.beams_deg))
    return np.abs(elevation[:, None] - beams[None, :]).argmin(axis=1).astype(np.uint8)
