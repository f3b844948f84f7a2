"""SBET and SMRMSG readers/writers against the real files in ../shared/data."""

import csv

import numpy as np
import pytest
from conftest import shared_file

from mmsqa.core.trajectory import ARCMIN
from mmsqa.errors import InputError
from mmsqa.io.sbet import RECORD_SIZE, read_sbet, write_sbet
from mmsqa.io.smrmsg import read_smrmsg, write_smrmsg


def test_leeward_sbet_values():
    t = read_sbet(shared_file("leeward", "sbet.out"))
    assert len(t) == 200
    assert t.span[0] == pytest.approx(400825.0013, abs=1e-4)
    assert t.span[1] == pytest.approx(400825.9965, abs=1e-4)
    assert np.degrees(t.lat.mean()) == pytest.approx(37.764, abs=1e-3)
    assert np.degrees(t.lon.mean()) == pytest.approx(-119.024, abs=1e-3)
    assert t.height.mean() == pytest.approx(6990, abs=20)  # airborne, ~7 km
    assert np.degrees(t.wander.mean()) == pytest.approx(1.02, abs=0.01)
    assert np.median(np.diff(t.time)) == pytest.approx(0.005, abs=1e-6)  # 200 Hz


def test_two_point_sbet():
    t = read_sbet(shared_file("pdal", "2-points.sbet"))
    assert len(t) == 2


def test_truncated_sbet_is_refused_with_a_clear_message():
    path = shared_file("pdal", "badfile.sbet")
    with pytest.raises(
        InputError, match=r"badfile.sbet: file size 271 bytes is not a whole number of 136-byte"
    ):
        read_sbet(path)


def test_missing_sbet(tmp_path):
    with pytest.raises(InputError, match="the trajectory file does not exist"):
        read_sbet(tmp_path / "none.sbet")


def test_sbet_with_non_increasing_time_is_refused(tmp_path):
    src = shared_file("leeward", "sbet.out")
    raw = np.fromfile(src, dtype="<f8").reshape(-1, 17)
    raw[10, 0] = raw[9, 0]
    bad = tmp_path / "dup.sbet"
    raw.tofile(bad)
    with pytest.raises(InputError, match=r"times do not increase at record 10"):
        read_sbet(bad)


def test_sbet_with_nan_is_refused(tmp_path):
    raw = np.fromfile(shared_file("leeward", "sbet.out"), dtype="<f8").reshape(-1, 17)
    raw[5, 7] = np.nan
    bad = tmp_path / "nan.sbet"
    raw.tofile(bad)
    with pytest.raises(InputError, match=r"field roll is not finite at record 6"):
        read_sbet(bad)


def test_not_an_sbet_is_refused(tmp_path):
    bad = tmp_path / "big.sbet"
    np.full(17 * 3, 1e9).tofile(bad)
    with pytest.raises(InputError, match="times are not GPS seconds of week"):
        read_sbet(bad)


def test_sbet_round_trip(tmp_path):
    t = read_sbet(shared_file("leeward", "sbet.out"))
    write_sbet(tmp_path / "copy.sbet", t)
    assert (tmp_path / "copy.sbet").stat().st_size == 200 * RECORD_SIZE
    assert (tmp_path / "copy.sbet").read_bytes() == shared_file("leeward", "sbet.out").read_bytes()


def test_smrmsg_matches_the_csv_export():
    acc = read_smrmsg(shared_file("pdal", "smrmsg.smrmsg"))
    with shared_file("pdal", "smrmsg.txt").open() as fh:
        rows = list(csv.reader(fh))
    ref = np.array(rows[1:], dtype=float)
    assert acc.time.size == ref.shape[0] == 21902
    np.testing.assert_allclose(acc.time, ref[:, 0], atol=5e-7)
    np.testing.assert_allclose(acc.position_rms, ref[:, 1:4], atol=5e-7)
    np.testing.assert_allclose(acc.velocity_rms, ref[:, 4:7], atol=5e-7)
    np.testing.assert_allclose(acc.attitude_rms / ARCMIN, ref[:, 7:10], atol=5e-7)
    assert acc.total_position_rms[0] == pytest.approx(
        np.sqrt(0.056279**2 + 0.057791**2 + 0.070774**2), abs=1e-5
    )


def test_smrmsg_round_trip_and_truncation(tmp_path):
    src = shared_file("pdal", "smrmsg.smrmsg")
    acc = read_smrmsg(src)
    write_smrmsg(tmp_path / "a.smrmsg", acc)
    np.testing.assert_allclose(
        np.fromfile(tmp_path / "a.smrmsg"), np.fromfile(src), rtol=1e-15, atol=1e-12
    )
    (tmp_path / "cut.smrmsg").write_bytes(src.read_bytes()[:-3])
    with pytest.raises(InputError, match="not a whole number of 80-byte SMRMSG records"):
        read_smrmsg(tmp_path / "cut.smrmsg")
