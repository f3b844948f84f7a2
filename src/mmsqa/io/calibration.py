"""Mounting calibration file (TOML), one table per sensor::

    [sensors.S1]
    lever_arm_m = [0.90, -0.55, -0.45]     # body frame: x forward, y right, z down [m]
    boresight_deg = [0.0, -10.0, 45.0]     # omega, phi, kappa [deg]: B = Rz(kappa) Ry(phi) Rx(omega)

The scanner frame and the boresight convention are those of :mod:`mmsqa.core.georeference`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core.georeference import SensorCalibration
from ..errors import ConfigError
from ..project.loader import read_toml
from .atomic import atomic_write_text

__all__ = ["read_calibration", "write_calibration"]

_KEYS = ("lever_arm_m", "boresight_deg")


def read_calibration(path: str | Path) -> dict[str, SensorCalibration]:
    path = Path(path)
    data = read_toml(path)
    extra = sorted(set(data) - {"sensors"})
    if extra:
        raise ConfigError(
            path,
            f"unknown key {extra[0]!r} at the top level",
            "Only [sensors.NAME] tables belong here",
        )
    sensors = data.get("sensors")
    if not isinstance(sensors, dict) or not sensors:
        raise ConfigError(path, "no [sensors.NAME] tables", "Add one table per scanner")
    out = {}
    for name, table in sensors.items():
        if not isinstance(table, dict):
            raise ConfigError(path, f"sensors.{name} must be a table")
        unknown = sorted(set(table) - set(_KEYS))
        if unknown:
            raise ConfigError(
                path,
                f"unknown key {unknown[0]!r} in [sensors.{name}]",
                f"Valid keys: {', '.join(_KEYS)}",
            )
        values = {}
        for key in _KEYS:
            v = table.get(key)
            if (
                not isinstance(v, list)
                or len(v) != 3
                or not all(
                    isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c)
                    for c in v
                )
            ):
                raise ConfigError(
                    path, f"sensors.{name}.{key} must be a list of three finite numbers, got {v!r}"
                )
            values[key] = np.array(v, dtype=np.float64)
        out[name] = SensorCalibration(
            name, values["lever_arm_m"], np.radians(values["boresight_deg"])
        )
    return out


def write_calibration(
    path: str | Path, sensors: dict[str, SensorCalibration], comment: str = ""
) -> None:
    lines = [
        "# Mounting calibration: lever arm in the body frame (x forward, y right, z down) [m];",
        "# boresight omega, phi, kappa [deg], B = Rz(kappa) Ry(phi) Rx(omega)",
    ] + [f"# {c}" for c in comment.splitlines()]
    for name, s in sensors.items():
        la = ", ".join(f"{v:.6f}" for v in s.lever_arm)
        bd = ", ".join(f"{v:.9f}" for v in np.degrees(s.boresight))
        lines += ["", f"[sensors.{name}]", f"lever_arm_m = [{la}]", f"boresight_deg = [{bd}]"]
    atomic_write_text(path, "\n".join(lines) + "\n")
