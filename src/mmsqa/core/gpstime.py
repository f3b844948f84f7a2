"""GPS time systems and their conversion to the trajectory's time base.

Time bases met in survey data:

* **GPS seconds of week** (SBET, SMRMSG, LAS with global-encoding bit 0 clear): seconds since the
  start of the GPS week (Sunday 00:00:00 GPS), 0 <= t < 604800.
* **Adjusted standard GPS time** (LAS 1.3/1.4 with global-encoding bit 0 set): seconds since the GPS
  epoch 1980-01-06 00:00:00 minus 1e9.

Inside mmsqa every time is in **trajectory seconds**: GPS seconds of the week in which the
trajectory starts, unwrapped across a week boundary (so they may exceed 604800 and stay monotonic).
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = [
    "SECONDS_PER_WEEK",
    "ADJUSTED_OFFSET",
    "GPS_EPOCH",
    "LEAP_SECONDS",
    "gps_seconds_from_utc",
    "utc_from_gps_seconds",
    "unwrap_week_seconds",
    "week_seconds_from_adjusted",
    "check_increasing",
]

SECONDS_PER_WEEK = 604800.0
#: Adjusted standard GPS time = GPS seconds since epoch - ADJUSTED_OFFSET.
ADJUSTED_OFFSET = 1.0e9
GPS_EPOCH = _dt.datetime(1980, 1, 6, tzinfo=_dt.UTC)
#: GPS - UTC [s], constant since 2017-01-01 (no leap second announced since).
LEAP_SECONDS = 18


def gps_seconds_from_utc(when: _dt.datetime) -> float:
    """GPS seconds since the GPS epoch for a UTC datetime after 2017-01-01."""
    if when.tzinfo is None:
        when = when.replace(tzinfo=_dt.UTC)
    if when < _dt.datetime(2017, 1, 1, tzinfo=_dt.UTC):
        raise ValueError("gps_seconds_from_utc only knows the leap seconds since 2017-01-01")
    return (when - GPS_EPOCH).total_seconds() + LEAP_SECONDS


def utc_from_gps_seconds(seconds: float) -> _dt.datetime:
    """Inverse of :func:`gps_seconds_from_utc` (valid after 2017-01-01)."""
    return GPS_EPOCH + _dt.timedelta(seconds=float(seconds) - LEAP_SECONDS)


def unwrap_week_seconds(t: ArrayLike) -> NDArray[np.float64]:
    """Make seconds-of-week monotonic across a week rollover (a drop of about one week)."""
    t = np.asarray(t, dtype=np.float64).copy()
    if t.size > 1:
        drops = np.diff(t) < -0.5 * SECONDS_PER_WEEK
        if drops.any():
            t[1:] += SECONDS_PER_WEEK * np.cumsum(drops)
    return t


def week_seconds_from_adjusted(
    adjusted: ArrayLike, span: tuple[float, float] | None = None, gps_week: int | None = None
) -> tuple[NDArray[np.float64], int]:
    """Convert adjusted standard GPS time to trajectory seconds.

    ``gps_week`` is the week in which the trajectory starts. When it is not known, the week is the
    one that puts the times inside ``span`` (the trajectory's time span in seconds of week), trying
    the week of the first time and the week before it (a trajectory that starts before a rollover).
    Returns the converted times and the week used.
    """
    standard = np.asarray(adjusted, dtype=np.float64) + ADJUSTED_OFFSET
    if gps_week is None:
        first = float(standard.min()) if standard.size else 0.0
        week0 = int(first // SECONDS_PER_WEEK)
        candidates = [week0, week0 - 1]
        gps_week = week0
        if span is not None and standard.size:
            for week in candidates:
                lo = float(standard.min()) - week * SECONDS_PER_WEEK
                if span[0] - 1.0 <= lo <= span[1] + 1.0:
                    gps_week = week
                    break
    return standard - gps_week * SECONDS_PER_WEEK, gps_week


def check_increasing(time: NDArray[np.float64], source: Path | None, what: str) -> None:
    """An error naming ``source`` unless ``time`` holds at least two finite times that
    increase (the records of a trajectory or its accuracy, ``what``)."""
    if time.ndim != 1 or time.size < 2:
        raise InputError(source, f"the {what} has {time.size} records; at least 2 are needed")
    if not np.isfinite(time).all():
        raise InputError(source, f"the {what} has non-finite times", "Remove the broken records")
    steps = np.diff(time)
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0))
        raise InputError(
            source,
            f"the {what} times do not increase at record {i + 1} ({time[i]:.6f} s -> "
            f"{time[i + 1]:.6f} s)",
            "Sort the records by time and remove duplicates",
        )
