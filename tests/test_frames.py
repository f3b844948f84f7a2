import numpy as np
import pyproj
import pytest

from mmsqa.core.frames import (
    LocalFrame,
    PointCrs,
    crs_from_user,
    ecef_to_geodetic,
    geodetic_to_ecef,
)
from mmsqa.errors import CrsError


def _frame(code="EPSG:25832", lat=48.15, lon=11.58, h=565.0):
    crs = PointCrs.from_crs(pyproj.CRS(code))
    return crs, LocalFrame.at(crs.geodetic, np.radians(lat), np.radians(lon), h)


def test_local_frame_is_enu_at_the_centre():
    crs, frame = _frame()
    lat0, lon0 = np.radians(48.15), np.radians(11.58)
    d = 1e-5  # rad, about 64 m north / 42 m east
    pts = geodetic_to_ecef(
        crs.geodetic,
        frame.geocentric,
        [lat0, lat0 + d, lat0],
        [lon0, lon0, lon0 + d],
        [565.0, 565.0, 575.0],
    )
    local = frame.from_ecef(pts)
    np.testing.assert_allclose(local[0], 0.0, atol=1e-8)
    assert local[1, 1] > 63.0 and abs(local[1, 0]) < 1e-6  # north is +y
    assert local[2, 0] > 42.0 and local[2, 2] > 9.99  # east is +x, up is +z
    np.testing.assert_allclose(frame.to_ecef(local), pts, atol=1e-8)


def test_geodetic_round_trip_is_exact():
    crs, frame = _frame()
    rng = np.random.default_rng(0)
    local = rng.uniform(-2000, 2000, (100, 3))
    lat, lon, h = ecef_to_geodetic(frame.geocentric, crs.geodetic, frame.to_ecef(local))
    back = frame.from_ecef(geodetic_to_ecef(crs.geodetic, frame.geocentric, lat, lon, h))
    np.testing.assert_allclose(back, local, atol=1e-7)


def test_projected_round_trip_through_ecef():
    crs, frame = _frame()
    xyz = np.array([[691850.0, 5336170.0, 566.0], [692850.0, 5337170.0, 600.0]])
    back = crs.from_ecef(crs.to_ecef(xyz[:, 0], xyz[:, 1], xyz[:, 2]))
    np.testing.assert_allclose(back, xyz, atol=1e-6)


def test_feet_are_honoured_horizontally_and_vertically():
    feet = PointCrs.from_crs(pyproj.CRS("EPSG:2992"))  # NAD83 / Oregon GIC Lambert (ft)
    assert feet.z_to_metre == pytest.approx(0.3048)
    e0 = feet.to_ecef([637000.0], [851000.0], [400.0])
    e_up = feet.to_ecef([637000.0], [851000.0], [500.0])  # 100 ft higher
    e_east = feet.to_ecef([637100.0], [851000.0], [400.0])  # 100 ft east
    assert np.linalg.norm(e_up - e0) == pytest.approx(30.48, abs=1e-6)
    assert np.linalg.norm(e_east - e0) == pytest.approx(30.48, rel=1e-3)  # projection scale ~1
    np.testing.assert_allclose(feet.from_ecef(e_up), [[637000.0, 851000.0, 500.0]], atol=1e-6)


def test_frame_rotation_between_vehicle_and_centre_is_the_curvature():
    crs, frame = _frame()
    # 1 km east the local level tilts by about 1 km / 6380 km = 1.57e-4 rad
    lat, lon = np.radians(48.15), np.radians(11.58) + 1000.0 / (6.39e6 * np.cos(np.radians(48.15)))
    r = frame.local_from_ned(lat, lon)
    down_in_local = r[:, 2]
    tilt = np.arccos(-down_in_local[2])
    assert tilt == pytest.approx(1.57e-4, rel=0.02)


def test_unknown_crs_is_a_clear_error():
    with pytest.raises(CrsError, match="cannot understand the CRS 'EPSG:999999'"):
        crs_from_user("EPSG:999999", "project.toml")


def test_geocentric_crs_is_refused_as_point_crs():
    with pytest.raises(CrsError, match="geocentric CRS"):
        PointCrs.from_crs(pyproj.CRS("EPSG:4978"))


def test_fast_crs_to_local_equals_pyproj():
    crs, frame = _frame()
    rng = np.random.default_rng(5)
    n = 200_000
    for extent in (150.0, 3000.0):  # one chunk of a street, and a whole town
        x = 691850 + rng.uniform(-extent, extent, n)
        y = 5336170 + rng.uniform(-extent / 3, extent / 3, n)
        z = 565 + rng.uniform(-5, 30, n)
        fast = crs.to_local(frame, x, y, z)
        exact = frame.from_ecef(crs.to_ecef(x, y, z))
        assert np.abs(fast - exact).max() < 1e-7


def test_fast_crs_to_local_falls_back_to_pyproj_when_the_fit_is_poor(monkeypatch):
    import mmsqa.core.frames as frames

    crs, frame = _frame()
    rng = np.random.default_rng(6)
    x = 691850 + rng.uniform(-500, 500, 10_000)
    y = 5336170 + rng.uniform(-500, 500, 10_000)
    z = np.full(10_000, 565.0)
    monkeypatch.setattr(frames, "FIT_TOLERANCE", 0.0)  # no fit is good enough
    calls = []
    real = PointCrs.to_ecef
    monkeypatch.setattr(
        PointCrs, "to_ecef", lambda self, *a: calls.append(len(a[0])) or real(self, *a)
    )
    out = crs.to_local(frame, x, y, z)
    assert calls[-1] == 10_000  # every point went through pyproj
    np.testing.assert_allclose(out, frame.from_ecef(real(crs, x, y, z)), atol=1e-9)


def test_coordinates_pyproj_cannot_transform_are_named():
    feet = PointCrs.from_crs(pyproj.CRS("EPSG:2992"), source="autzen.las")
    with pytest.raises(CrsError, match=r"autzen.las: 1 of 2 points could not be transformed"):
        feet.to_ecef([637000.0, np.nan], [851000.0, 851000.0], [400.0, 400.0])


def test_a_crs_without_a_geodetic_datum_is_refused():
    """A vertical CRS alone has no datum to put points on the ellipsoid with."""
    import pyproj

    from mmsqa.core.frames import geodetic_of

    with pytest.raises(CrsError, match="has no geodetic datum.*projected or geographic CRS"):
        geodetic_of(pyproj.CRS.from_epsg(5703))  # NAVD88 height
    assert geodetic_of(pyproj.CRS.from_epsg(25832)).is_geographic
