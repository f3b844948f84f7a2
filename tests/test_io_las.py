"""LAS/LAZ reading and writing through laspy: versions, point formats, CRS, atomic output."""

import laspy
import numpy as np
import pyproj
import pytest
from conftest import shared_file

from mmsqa.core.frames import PointCrs
from mmsqa.errors import CrsError, InputError, OutputError
from mmsqa.io.las import LasSink, LasSource, xyz_of


def test_leeward_crs_from_user_defined_geotiff_keys():
    with LasSource.open(shared_file("leeward", "points.las")) as src:
        crs = src.crs()
        assert src.point_count == 1325
        assert not src.adjusted_standard_time
        t = np.concatenate([np.asarray(c.gps_time) for c in src.chunks(500)])
    assert crs.crs.equals(pyproj.CRS("EPSG:32611"), ignore_axis_order=True)
    assert crs.z_to_metre == 1.0
    assert t.min() == pytest.approx(400825.106, abs=1e-3) and t.max() == pytest.approx(
        400825.899, abs=1e-3
    )


def test_autzen_has_no_crs_and_that_is_a_clear_error():
    with LasSource.open(shared_file("pdal", "autzen-thin.las")) as src:
        with pytest.raises(
            CrsError, match=r"autzen-thin.las: the file declares no CRS .* Set \[project\] crs"
        ):
            src.crs()
        feet = PointCrs.from_crs(pyproj.CRS("EPSG:2992"))
        assert src.crs(feet) is feet
        pts = next(src.chunks())
        ids = np.unique(np.asarray(pts.point_source_id))
    assert ids.min() == 7326 and ids.max() == 7334 and len(ids) == 9
    xyz = xyz_of(pts)
    ecef = feet.to_ecef(xyz[:, 0], xyz[:, 1], xyz[:, 2])
    lat = np.degrees(np.arcsin(ecef[:, 2] / np.linalg.norm(ecef, axis=1)))
    assert 43.8 < lat.mean() < 44.3  # Eugene, Oregon (geocentric latitude)


@pytest.mark.parametrize(
    ("version", "fmt"),
    [
        ("1.2", 0),
        ("1.2", 1),
        ("1.2", 2),
        ("1.2", 3),
        ("1.3", 4),
        ("1.3", 5),
        ("1.4", 6),
        ("1.4", 7),
        ("1.4", 8),
        ("1.4", 9),
        ("1.4", 10),
    ],
)
@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_every_version_and_point_format_reads_and_writes(tmp_path, version, fmt, suffix):
    src = laspy.read(shared_file("leeward", "points.las"))
    conv = laspy.convert(src, point_format_id=fmt, file_version=version)
    conv.add_extra_dim(laspy.ExtraBytesParams("quality", np.float32))
    conv.quality = np.linspace(0, 1, len(conv.points), dtype=np.float32)
    path = tmp_path / f"in{suffix}"
    conv.write(path)
    out = tmp_path / f"out{suffix}"
    with LasSource.open(path) as s:
        assert s.point_count == 1325
        if fmt in (0, 2):
            with pytest.raises(InputError, match=f"point format {fmt} has no GPS time"):
                s.require_gps_time()
        with LasSink(out, s.header) as sink:
            for chunk in s.chunks(400):
                sink.write(chunk)
    a, b = laspy.read(path), laspy.read(out)
    assert a.header.version == b.header.version and a.header.point_format.id == fmt
    assert list(a.point_format.dimension_names) == list(b.point_format.dimension_names)
    for name in a.point_format.dimension_names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert [v.record_id for v in a.header.vlrs] == [v.record_id for v in b.header.vlrs]


def test_sink_leaves_nothing_on_failure(tmp_path):
    path = shared_file("leeward", "points.las")
    out = tmp_path / "out.laz"
    with LasSource.open(path) as s, pytest.raises(RuntimeError):
        with LasSink(out, s.header) as sink:
            sink.write(next(s.chunks(100)))
            raise RuntimeError("crash midway")
    assert list(tmp_path.iterdir()) == []


def test_sink_refuses_to_overwrite_an_input(tmp_path):
    src = tmp_path / "in.las"
    src.write_bytes(shared_file("leeward", "points.las").read_bytes())
    with LasSource.open(src) as s:
        with pytest.raises(OutputError, match="refusing to overwrite an input file"):
            with LasSink(src, s.header, protect=(src,)):
                pass
    assert src.read_bytes() == shared_file("leeward", "points.las").read_bytes()


def test_not_a_las_file(tmp_path):
    bad = tmp_path / "bad.las"
    bad.write_bytes(b"not a las file at all" * 20)
    with pytest.raises(InputError, match="bad.las: is not a readable LAS/LAZ file"):
        LasSource.open(bad)


def test_missing_las_file(tmp_path):
    with pytest.raises(InputError, match="the point-cloud file does not exist"):
        LasSource.open(tmp_path / "gone.laz")


def test_truncated_laz_is_reported(tmp_path):
    src = laspy.read(shared_file("leeward", "points.las"))
    full = tmp_path / "full.laz"
    src.write(full)
    cut = tmp_path / "cut.laz"
    cut.write_bytes(full.read_bytes()[: int(full.stat().st_size * 0.6)])
    with pytest.raises(InputError, match="cut.laz"):
        with LasSource.open(cut) as s:
            for _ in s.chunks(100):
                pass


def test_a_full_disk_leaves_no_file_under_the_final_name(tmp_path):
    """A file-size limit (EFBIG, as a full disk gives ENOSPC) while a LAZ file is written: a
    clear OutputError naming the file, and nothing under its name, no temporary file left."""
    import subprocess
    import sys

    code = f"""
import resource, signal, sys
import numpy as np, laspy
from mmsqa.io.las import LasSink
from mmsqa.errors import OutputError
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of the signal
header = laspy.LasHeader(point_format=6, version="1.4")
header.scales = [0.001] * 3
pts = laspy.ScaleAwarePointRecord.zeros(300_000, header=header)
rng = np.random.default_rng(1)
pts.x, pts.y, pts.z = (rng.uniform(0, 100, 300_000) for _ in range(3))
resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
try:
    with LasSink({str(tmp_path / "out.laz")!r}, header, threads=False) as sink:
        sink.write(pts)
except OutputError as exc:
    print("OutputError:", exc)
    sys.exit(0)
sys.exit(1)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert (
        "out.laz: the file could not be written" in done.stdout
        and "nothing was left under this name" in done.stdout
    )
    assert not (tmp_path / "out.laz").exists() and not list(tmp_path.glob("*.part"))
