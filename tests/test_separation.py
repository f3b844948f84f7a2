"""Swath separation on smooth surfaces: known shifts between two passes recovered cell by cell,
the planarity mask, the images as GeoTIFF in the project CRS, feet, and the settings' errors."""

from __future__ import annotations

import laspy
import numpy as np
import pyproj
import pytest

from mmsqa.errors import ConfigError
from mmsqa.qa.cells import grid_frame
from mmsqa.qa.gather import file_cells
from mmsqa.qa.separation import NODATA, separations, write_geotiff
from mmsqa.qa.settings import SeparationConfig

CFG = SeparationConfig()
E0, N0, H0 = 691_800.0, 5_336_100.0, 100.0  # metres of EPSG:25832


def _street(rng, dz=0.0, dx=0.0, noise=0.001, unit=1.0):
    """A 20 m x 10 m road rising 2 % to the east, a 5 m facade at 15 m east facing west, and a
    3 m x 3 m bush (points scattered 30 cm) on the road: ``dz`` lifts the road, ``dx`` moves the
    facade east [m]; coordinates divided by ``unit`` (metres per CRS unit)."""
    n = 80_000
    x, y = rng.uniform(0, 20, n), rng.uniform(0, 10, n)
    road = np.column_stack([x, y, 0.02 * x + dz + rng.normal(0, noise, n)])
    m = 40_000
    fy, fz = rng.uniform(0, 10, m), rng.uniform(0.5, 5.5, m)
    facade = np.column_stack([15.0 + dx + rng.normal(0, noise, m), fy, fz + 0.3])
    facade = facade[facade[:, 1] > 0.0]
    k = 6_000
    bush = np.column_stack([rng.uniform(4, 7, k), rng.uniform(4, 7, k), rng.uniform(0.2, 1.5, k)])
    road = road[
        ~((road[:, 0] > 3.5) & (road[:, 0] < 7.5) & (road[:, 1] > 3.5) & (road[:, 1] < 7.5))
    ]
    road = road[road[:, 0] < 14.9]  # the facade stands at the road's end
    pts = np.vstack([road, facade, bush]) + [E0, N0, H0]
    return pts / [unit, unit, unit]


def _write(path, xyz, crs, source=None):
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = np.array([0.0001, 0.0001, 0.0001])
    header.offsets = np.floor(xyz.min(axis=0))
    header.add_crs(crs)
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz.T
    las.gps_time = np.zeros(len(xyz))
    if source is not None:
        las.point_source_id = source
    las.write(path)
    return path


def _measure(tmp_path, crs, unit=1.0, cfg=CFG):
    rng = np.random.default_rng(5)
    a = _write(tmp_path / "a.las", _street(rng, unit=unit), crs)
    b = _write(tmp_path / "b.las", _street(rng, dz=0.03, dx=0.02, unit=unit), crs)
    mins = np.min([laspy.read(p).header.mins for p in (a, b)], axis=0)
    maxs = np.max([laspy.read(p).header.maxs for p in (a, b)], axis=0)
    frame = grid_frame(mins, maxs, cfg, crs, unit)
    cells = [*file_cells(a, 0, "S1", 1, frame, cfg), *file_cells(b, 1, "S1", 2, frame, cfg)]
    return separations(cells, frame, cfg, "before"), frame


def test_known_shifts_between_two_passes_are_the_separations_on_ground_and_facade(tmp_path):
    res, _ = _measure(tmp_path, pyproj.CRS("EPSG:25832"))
    by = {p.surface: p for p in res.pairs}
    assert set(by) == {"ground", "facade"} and all(p.pair == "1-2" for p in res.pairs)
    ground, facade = by["ground"], by["facade"]
    # the road rises 2 %: 3 cm up is 3 cm x cos(1.15 deg) along its normal
    assert ground.mean == pytest.approx(0.03 * np.cos(np.arctan(0.02)), abs=3e-4)
    assert ground.rms == pytest.approx(ground.mean, abs=3e-4)
    assert facade.mean == pytest.approx(0.02, abs=3e-4)  # its normal points east
    # the road's cells but not the bush's (13.5 m2 of 150 m2 is gone) nor the facade's edges
    road_cells = (14.9 * 10 - 16) / CFG.cell**2
    assert 0.85 * road_cells < ground.cells <= road_cells
    assert 0.8 * 10 * 5 / CFG.cell**2 < facade.cells <= 10 * 6 / CFG.cell**2


def test_pairs_measured_on_threads_are_those_measured_one_after_another(tmp_path):
    crs = pyproj.CRS("EPSG:25832")
    rng = np.random.default_rng(9)
    paths = [
        _write(tmp_path / f"{k}.las", _street(rng, dz=0.01 * k, dx=0.005 * k), crs)
        for k in range(4)
    ]  # six pass pairs: more than the threads run ahead
    mins = np.min([laspy.read(p).header.mins for p in paths], axis=0)
    maxs = np.max([laspy.read(p).header.maxs for p in paths], axis=0)
    frame = grid_frame(mins, maxs, CFG, crs, 1.0)
    cells = [c for k, p in enumerate(paths) for c in file_cells(p, k, "S1", k + 1, frame, CFG)]
    one, two = (separations(cells, frame, CFG, "before", threads) for threads in (1, 2))
    assert len({p.pair for p in one.pairs}) == 6
    assert one.pairs == two.pairs
    for k, image in one.images.images.items():
        assert np.array_equal(image, two.images.images[k], equal_nan=True)


def test_a_bush_is_no_smooth_surface(tmp_path):
    res, frame = _measure(tmp_path, pyproj.CRS("EPSG:25832"))
    img = res.images.images["ground"]
    px = res.images.pixel
    col = int((E0 + 5.5 - res.images.west) / px)
    row = int((res.images.north - (N0 + 5.5)) / px)
    assert np.isnan(img[row - 2 : row + 3, col - 2 : col + 3]).all()  # the bush
    row = int((res.images.north - (N0 + 2.0)) / px)
    assert img[row, col] == pytest.approx(0.03, abs=1e-3)  # the road beside it


def test_the_images_are_geotiffs_in_the_project_crs(tmp_path):
    import rasterio

    crs = pyproj.CRS("EPSG:25832")
    res, _ = _measure(tmp_path, crs)
    path = write_geotiff(tmp_path / "g.tif", res.images.images["ground"], res.images, crs.to_wkt())
    with rasterio.open(path) as src:
        assert pyproj.CRS.from_wkt(src.crs.to_wkt()).equals(crs)
        assert src.nodata == NODATA and src.dtypes == ("float32",)
        data = src.read(1)
        # a road pixel's centre, found from the file's own transform
        row, col = src.index(E0 + 10.2, N0 + 2.2)
        assert data[row, col] == pytest.approx(0.03, abs=1e-3)
        assert (data == NODATA).sum() > 0 and src.res == (CFG.cell, CFG.cell)


def test_coordinates_in_feet_give_separations_in_metres(tmp_path):
    """The same street in a CRS in US survey feet (Oregon GIC Lambert, as the airborne data of
    ../shared/data): separations and cells in metres, the image's pixel in feet."""
    crs = pyproj.CRS("EPSG:2992")  # NAD83 / Oregon GIC Lambert (ft)
    foot = crs.axis_info[0].unit_conversion_factor
    res, frame = _measure(tmp_path, crs, unit=foot)
    ground = next(p for p in res.pairs if p.surface == "ground")
    assert ground.mean == pytest.approx(0.03 * np.cos(np.arctan(0.02)), abs=3e-4)
    assert res.images.pixel == pytest.approx(CFG.cell / foot)
    assert frame.unit in ("US survey foot", "foot")


def test_two_flight_lines_in_one_file_are_told_apart_by_their_point_source_id(tmp_path):
    """One file holding two passes (point_source_id 7326 and 7327, as airborne strips come):
    split by that dimension they are a pass pair, and the separation is the shift between them."""
    crs = pyproj.CRS("EPSG:25832")
    rng = np.random.default_rng(5)
    one, two = _street(rng), _street(rng, dz=0.03, dx=0.02)
    source = np.concatenate([np.full(len(one), 7326), np.full(len(two), 7327)]).astype(np.uint16)
    path = _write(tmp_path / "lines.las", np.vstack([one, two]), crs, source)
    las = laspy.read(path)
    frame = grid_frame(las.header.mins, las.header.maxs, CFG, crs, 1.0)
    cells = file_cells(path, 0, "S1", 0, frame, CFG, split="point_source_id")
    assert [c.pass_number for c in cells] == [7326, 7327]
    # the 20 m x 10 m street in the 5 m cells of the footprint, give or take a row of them
    assert 200.0 <= cells[0].footprint <= 400.0
    assert cells[0].density == pytest.approx(len(one) / cells[0].footprint)  # points per m2
    res = separations(cells, frame, CFG, "before")
    ground = next(p for p in res.pairs if p.surface == "ground")
    assert ground.pair == "7326-7327" and ground.mean == pytest.approx(0.03, abs=1e-3)
    assert res.passes == ("7326 (S1)", "7327 (S1)") and res.files == 1


def test_passes_told_apart_by_a_dimension_the_file_lacks_is_a_clear_error(tmp_path):
    from mmsqa.errors import InputError

    crs = pyproj.CRS("EPSG:25832")
    path = _write(tmp_path / "a.las", _street(np.random.default_rng(1)), crs)
    las = laspy.read(path)
    frame = grid_frame(las.header.mins, las.header.maxs, CFG, crs, 1.0)
    with pytest.raises(
        InputError,
        match=r"a.las: has no scanner_channel dimension to tell its passes apart \(point format 1\)",
    ):
        file_cells(path, 0, "S1", 0, frame, CFG, split="scanner_channel")


def test_a_geographic_crs_has_no_separation():
    with pytest.raises(ValueError, match="is not projected: a separation is a length"):
        grid_frame(np.zeros(3), np.ones(3), CFG, pyproj.CRS("EPSG:4326"), 1.0)


@pytest.mark.parametrize(
    "text, message",
    [
        ("cell = -0.5", r"separation.cell must be positive, not -0.5"),
        ("min_points = 2", r"separation.min_points must be at least 3 \(a plane\), not 2"),
        ("max_angle = 95.0", r"separation.max_angle must lie between 0 and 90 deg, not 95.0"),
        ("ground_angle = 50.0", r"separation.ground_angle must lie between 0 and 45 deg"),
        (
            "bands = [0.16, 0.08]",
            r"separation.bands must be positive and ascending, not \[0.16, 0.08\]",
        ),
    ],
)
def test_separation_settings_that_cannot_work_are_refused(small_mission, tmp_path, text, message):
    from mmsqa.project.loader import load_project

    project = tmp_path / "project.toml"
    project.write_text((small_mission / "project.toml").read_text() + f"\n[separation]\n{text}\n")
    with pytest.raises(ConfigError, match=message):
        load_project(project)


@pytest.mark.parametrize("room", [16384, 8])  # the hash table's room: ample, then grown often
def test_cell_sums_added_chunk_by_chunk_are_those_of_merging_by_sorting(monkeypatch, room):
    from mmsqa.qa.cells import _PAIRS, _Sums

    monkeypatch.setattr(_Sums, "START", room)
    rng = np.random.default_rng(5)
    sums = _Sums()
    keys_all, cnt, s, ss = np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 6))
    for chunk in range(6):  # overlapping and new cells, as a file's chunks bring them
        keys = rng.integers(100 * chunk, 100 * chunk + 250, 5000)
        rel = rng.uniform(0, 1, (5000, 3))
        sums.add(keys, rel)
        # the merge by np.unique of old and new keys that the searchsorted merge replaced
        new, inv = np.unique(keys, return_inverse=True)
        m = new.size
        part = (
            np.bincount(inv, minlength=m).astype(float),
            np.column_stack([np.bincount(inv, rel[:, a], m) for a in range(3)]),
            np.column_stack([np.bincount(inv, rel[:, a] * rel[:, b], m) for a, b in _PAIRS]),
        )
        keys_all, where = np.unique(np.concatenate([keys_all, new]), return_inverse=True)
        cnt, s, ss = (
            np.column_stack(
                [
                    np.bincount(
                        where, np.concatenate([o, p]).reshape(len(where), -1)[:, k], keys_all.size
                    )
                    for k in range(p.reshape(m, -1).shape[1])
                ]
            ).reshape((keys_all.size, *o.shape[1:]))
            for o, p in zip((cnt, s, ss), part, strict=True)
        )
        assert np.array_equal(sums.keys, keys_all)
        assert (
            np.array_equal(sums.cnt, cnt)
            and np.array_equal(sums.s, s)
            and np.array_equal(sums.ss, ss)
        )


def test_cell_keys_of_points_inside_and_beyond_the_grid_are_those_of_the_plain_formula():
    from mmsqa.qa.cells import _PACK, GridFrame

    frame = GridFrame(np.array([100.0, 200.0, 10.0]), 0.5, 1.0, 1.0, np.array([40, 30, 20]))
    rng = np.random.default_rng(11)
    for lo, hi in (([101, 201, 11], [119, 214, 19]), ([90, 190, 0], [130, 225, 30])):
        xyz = rng.uniform(lo, hi, (5000, 3))  # inside the grid, then beyond it on every side
        d = xyz - frame.origin
        ijk = np.clip(np.floor(d / frame.cell).astype(np.int64), 0, frame.size - 1)
        keys, rel = frame.keys(xyz)
        assert np.array_equal(keys, (ijk[:, 0] * _PACK + ijk[:, 1]) * _PACK + ijk[:, 2])
        assert np.array_equal(rel, d - ijk * frame.cell)
    keys, rel = frame.keys(np.zeros((0, 3)))
    assert keys.shape == (0,) and rel.shape == (0, 3)
