import datetime as dt

import numpy as np
import pytest

from mmsqa.core.gpstime import (
    SECONDS_PER_WEEK,
    gps_seconds_from_utc,
    unwrap_week_seconds,
    utc_from_gps_seconds,
    week_seconds_from_adjusted,
)


def test_gps_seconds_of_a_known_date():
    # 2026-06-17 08:00:00 UTC is Wednesday of GPS week 2423, 288018 s into the week (18 leap s)
    s = gps_seconds_from_utc(dt.datetime(2026, 6, 17, 8, 0, 0))
    assert int(s // SECONDS_PER_WEEK) == 2423
    assert s % SECONDS_PER_WEEK == pytest.approx(3 * 86400 + 8 * 3600 + 18)
    assert utc_from_gps_seconds(s) == dt.datetime(2026, 6, 17, 8, 0, 0, tzinfo=dt.UTC)


def test_unwrap_across_week_rollover():
    t = np.array([604798.0, 604799.0, 0.0, 1.0])
    np.testing.assert_array_equal(unwrap_week_seconds(t), [604798, 604799, 604800, 604801])


def test_adjusted_to_week_seconds():
    week, sow = 2423, 288100.5
    adjusted = np.array([week * SECONDS_PER_WEEK + sow - 1e9])
    t, w = week_seconds_from_adjusted(adjusted, span=(288000.0, 288200.0))
    assert w == week
    assert t[0] == pytest.approx(sow)


def test_adjusted_times_after_rollover_use_the_trajectory_week():
    # trajectory starts on Saturday night of week 2423 and runs past the rollover
    week = 2423
    span = (604700.0, 605000.0)  # unwrapped seconds of week 2423
    adjusted = np.array([(week + 1) * SECONDS_PER_WEEK + 50.0 - 1e9])
    t, w = week_seconds_from_adjusted(adjusted, span=span)
    assert w == week
    assert t[0] == pytest.approx(604850.0)
