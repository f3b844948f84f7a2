"""Each sensor's noise, measured from its data, and the thresholds that follow from it.

The defaults of [planes] suit a survey-grade profile scanner (millimetres of noise). A sensor
with centimetres of noise (a spinning multi-beam sensor), or data georeferenced with a mounting
known only to a degree, makes every cell thicker than they allow: nothing is found. So before
the planes are extracted, every file is sampled at ``WINDOWS`` places spread over the whole
file (not its first points: those are often a turnaround), ``WINDOW_SECONDS`` of scanning each,
its points are binned into cells of ``cell_size`` as the extraction bins them, and the RMS of
each cell's points about its plane is counted (cells spread in two directions: surfaces, not
lines). The ``NOISE_QUANTILE`` quantile of those RMS values over all files of a sensor is its
noise ``s`` [m]: the thinner cells are the planar surfaces (vegetation and edges are thicker), and
a low quantile is what a plane of this sensor looks like.

With ``L`` the cell size and ``n`` the fewest points in a cell, every threshold is its setting
or what the noise needs, whichever is larger (the settings are the floors, for a scanner of a
few millimetres):

==========================  ==================================================
``cell_thickness``          ``5 s``
``max_thickness``           ``6 s``
``region_distance``         ``8 s``
``control_inlier``          ``6 s``
``max_angle``               ``6 a``, with ``a = s sqrt(12) / (L sqrt(n))`` [rad],
                            the normal's sigma of a cell of n points over L
``match_angle``             ``max_angle``
``match_consistency``       ``max_angle / 4``
adjust ``point_sigma``      ``2 s`` (:func:`mmsqa.adjustment.estimate.point_sigma`)
==========================  ==================================================

The factors were fitted on simulated missions of known range noise: a 5 mm profile scanner
measures s = 2 mm (its thresholds stay at the settings); a 15 mm multi-beam sensor measures
s = 4 mm on its true geometry and 9 mm with a mounting 1.5 degrees off, which the first round of
a coarse-to-fine run (:mod:`mmsqa.adjustment.rounds`) has to work with.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from functools import reduce
from typing import TYPE_CHECKING, Any

import laspy
import numpy as np

from ..io.las import LasSource, xyz_of
from ..project.mission import task_mission
from ..runtime.pointstream import corrected_local
from .extract import CellThickness, cell_moments
from .settings import PlanesConfig

if TYPE_CHECKING:
    from ..adjustment.corrections import Corrections

__all__ = [
    "NoiseJob",
    "SensorNoise",
    "probe_file",
    "sensor_noise",
    "derived_config",
    "matching_config",
]

WINDOWS = 8  #: places sampled per file
WINDOW_SECONDS = 0.5  #: scanning time per place [s] (several turns of a spinning sensor)
WINDOW_POINTS = 150_000  #: at most this many points per place
NOISE_QUANTILE = 0.25
FACTORS = {
    "cell_thickness": 5.0,
    "max_thickness": 6.0,
    "region_distance": 8.0,
    "control_inlier": 6.0,
}
ANGLE_FACTOR = 6.0
CONSISTENCY_SHARE = 0.25
PIECE = 8192  #: a window is read in pieces of this many points until it spans WINDOW_SECONDS


@dataclass(frozen=True)
class NoiseJob:
    """One file to sample (what goes to a worker)."""

    project: str
    file: int
    cell_size: float
    min_cell_points: int
    #: the points as corrected by these (a later round's geometry); None: as delivered
    corrections: Corrections | None = None
    #: the file's path, for messages (what a worker that died was working on)
    name: str = ""


def probe_file(job: NoiseJob) -> tuple[str, CellThickness]:
    """The RMS of the planar cells at ``WINDOWS`` places spread over one file (a worker task)."""

    mission = task_mission(job.project)
    sensor, path = mission.all_files()[job.file]
    counts = CellThickness()
    channel = mission.channel(sensor)
    with LasSource.open(path, only=("z", "gps_time"), threads=False) as src:
        if channel is not None:
            src.require_scanner_channel(sensor)
        n = src.point_count
        for k in range(WINDOWS):
            start = int((k + 0.5) * n / WINDOWS)
            pieces: list[laspy.ScaleAwarePointRecord] = []
            while sum(int(len(p)) for p in pieces) < WINDOW_POINTS:
                piece = src.window(start, PIECE) if not pieces else src.read(PIECE)
                if len(piece) == 0:
                    break
                pieces.append(piece)
                if piece.gps_time[-1] - pieces[0].gps_time[0] >= WINDOW_SECONDS:
                    break
            if not pieces:
                continue
            gps = np.concatenate([np.asarray(p.gps_time) for p in pieces])
            keep = gps <= gps[0] + WINDOW_SECONDS
            if channel is not None:  # a file of two scanners: this sensor's points
                keep &= np.concatenate([np.asarray(p.scanner_channel) for p in pieces]) == channel
            xyz = np.concatenate([xyz_of(p) for p in pieces])[keep]
            local = mission.point_crs.to_local(mission.frame, xyz[:, 0], xyz[:, 1], xyz[:, 2])
            if job.corrections is not None:
                t = mission.point_times(src, gps[keep])
                local = corrected_local(mission, sensor, t, local, job.corrections)
            cells = cell_moments(local, job.cell_size, job.min_cell_points)
            counts.add(cells.rms[cells.spread])
    return sensor, counts


@dataclass(frozen=True)
class SensorNoise:
    """What one sensor's data measured: its noise and the cells it rests on."""

    sensor: str
    noise: float  #: [m] the NOISE_QUANTILE quantile of its planar cells' RMS; NaN: no cell
    cells: int  #: planar cells measured
    files: int
    given: bool = False  #: the noise was given ([planes] noise), not measured

    def row(self, cfg: PlanesConfig) -> dict[str, Any]:
        """For the report: the noise and the thresholds it gave (lengths [m], angles [deg])."""
        d = derived_config(cfg, self.noise)
        return {
            "sensor": self.sensor,
            "noise_m": self.noise,
            "measured": not self.given,
            "cells": self.cells,
            "files": self.files,
            **{
                k: getattr(d, k)
                for k in (*FACTORS, "max_angle", "match_angle", "match_consistency")
            },
        }


def sensor_noise(
    probes: list[tuple[str, CellThickness]], cfg: PlanesConfig
) -> dict[str, SensorNoise]:
    """Merge the files' probes per sensor (or take the noise the settings give)."""
    by: dict[str, list[CellThickness]] = {}
    for sensor, counts in probes:
        by.setdefault(sensor, []).append(counts)
    out = {}
    for sensor, parts in by.items():
        merged = reduce(CellThickness.merged, parts, CellThickness())
        if cfg.noise > 0:
            out[sensor] = SensorNoise(sensor, cfg.noise, merged.cells, len(parts), given=True)
        else:
            out[sensor] = SensorNoise(
                sensor, merged.quantile(NOISE_QUANTILE), merged.cells, len(parts)
            )
    return out


def derived_config(cfg: PlanesConfig, noise: float) -> PlanesConfig:
    """``cfg`` with every threshold raised to what ``noise`` [m] needs (the table above); as it
    is when ``cfg.from_data`` is off or the noise could not be measured."""
    if not cfg.from_data or not np.isfinite(noise) or noise <= 0:
        return cfg
    lengths: dict[str, Any] = {k: max(getattr(cfg, k), f * noise) for k, f in FACTORS.items()}
    a = np.degrees(noise * np.sqrt(12.0) / (cfg.cell_size * np.sqrt(cfg.min_cell_points)))
    max_angle = max(cfg.max_angle, float(ANGLE_FACTOR * a))
    return dataclasses.replace(
        cfg,
        **lengths,
        max_angle=max_angle,
        match_angle=max(cfg.match_angle, max_angle),
        match_consistency=max(cfg.match_consistency, CONSISTENCY_SHARE * max_angle),
    )


def matching_config(cfg: PlanesConfig, noise: Mapping[str, SensorNoise]) -> PlanesConfig:
    """The thresholds that compare patches of different sensors: the loosest sensor's."""
    levels = [n.noise for n in noise.values() if np.isfinite(n.noise)]
    return derived_config(cfg, max(levels)) if levels else cfg
