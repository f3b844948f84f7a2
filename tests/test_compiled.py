"""The compiled kernels (:mod:`mmsqa.compiled`) against the numpy forms they replaced: the same
numbers to the bit (the same operations in the same order; no AVX-512 libm here)."""

import numpy as np
import pytest

from mmsqa.compiled import numpy_forms
from mmsqa.core.georeference import SensorCalibration, scanner_vectors
from mmsqa.core.local_trajectory import LocalTrajectory
from mmsqa.core.rotation import euler_zyx


def _trajectory(n=400, rate=200.0):
    t = 1000.0 + np.arange(n) / rate
    pos = np.column_stack([10.0 * (t - t[0]), np.sin(t), np.full(n, 2.0)])
    # a turn of about 30 deg/s, and a stretch that does not turn (the small-angle branch)
    s = np.minimum(t - t[0], 1.0)
    ang = np.column_stack([0.01 * np.sin(s), 0.02 * np.cos(3 * s), 0.5 + 0.5 * s])
    return LocalTrajectory(t, pos, euler_zyx(ang))


def _points(traj, n=20_000, seed=3):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(traj.time[0], traj.time[-1], n))
    t[:5] = traj.time[:5]  # on the records themselves
    t[-1] = traj.time[-1]  # the very end: the last interval, fraction 1
    return t, rng.normal(0, 30, (n, 3))


def test_body_and_scanner_vectors_are_the_numpy_numbers():
    traj = _trajectory()
    assert (traj._angles < 1e-6).any() and (traj._angles > 1e-6).any()  # both branches
    t, x = _points(traj)
    body = numpy_forms.body_vectors(traj, t, x)
    assert np.array_equal(traj.to_body(t, x), body)
    calib = SensorCalibration("S", [0.3, -0.2, -1.1], np.radians([1.0, -2.0, 91.0]))
    v = body - calib.lever_arm
    b = calib.matrix
    want = np.column_stack(
        [v[:, 0] * b[0, k] + v[:, 1] * b[1, k] + v[:, 2] * b[2, k] for k in range(3)]
    )
    assert np.array_equal(scanner_vectors(traj, calib, t, x), want)
    # into a given array, a slice of a larger one (as the reader's blocks are)
    out = np.zeros((len(t) + 10, 3))
    scanner_vectors(traj, calib, t, x, out=out[5 : 5 + len(t)])
    assert np.array_equal(out[5 : 5 + len(t)], want) and not out[:5].any()


def test_near_poses_rotate_without_matrices_to_the_bit():
    traj = _trajectory()
    t, _ = _points(traj)
    i = np.clip(np.searchsorted(traj.time, t, side="right") - 1, 0, traj.time.size - 2)
    f = (t - traj.time[i]) / (traj.time[i + 1] - traj.time[i])
    r0 = traj.rotation[i]
    whole = r0 + f[:, None, None] * (traj.rotation[i + 1] - r0)
    position = traj.position[i] + f[:, None] * np.diff(traj.position, axis=0)[i]
    v = np.random.default_rng(8).normal(0, 0.01, (len(t), 3))
    near = traj.pose_near(t)
    # rotated first (no matrix formed), then formed: both as einsum of the whole matrices
    assert np.array_equal(near.rotate(v), np.einsum("nij,nj->ni", whole, v))
    assert np.array_equal(near.rotation, whole) and np.array_equal(near.position, position)
    # the position asked for alone (no matrix formed) is the same as the formed pose's
    alone = traj.pose_near(t)
    assert np.array_equal(alone.position, position) and alone._pose is None
    assert np.array_equal(near.rotate(v), np.einsum("nij,nj->ni", whole, v))


def test_locate_from_the_interval_before_is_the_binary_search():
    from mmsqa.compiled.trajectory import locate, locate_from

    traj = _trajectory(n=50)
    time = traj.time
    rng = np.random.default_rng(2)
    # in time order (the hint right), shuffled (mostly wrong), on the records, beyond both ends
    t = np.concatenate(
        [
            np.sort(rng.uniform(time[0] - 1, time[-1] + 1, 500)),
            time,
            rng.uniform(time[0] - 1, time[-1] + 1, 500),
        ]
    )
    i = 0
    for x in t:
        got = locate_from(time, x, i)
        assert got == locate(time, x)
        i = got[0]
    for hint in (0, 1, time.size - 3, time.size - 2, time.size - 1):  # every edge of the hint
        assert locate_from(time, time[-1] + 5.0, hint) == locate(time, time[-1] + 5.0)
        assert locate_from(time, time[0] - 5.0, hint) == locate(time, time[0] - 5.0)


def test_plain_shift_is_the_correction_shift_from_the_scanner_vectors():
    """The shift of boresight, lever-arm and position corrections in one pass: the numpy path's
    formula (vectors recovered, then equation 2 minus 1 at the near poses), its 3 x 3 products
    summed in the order of the axes (numpy's BLAS sums in its own): within 1e-13 m of the
    numpy numbers (shifts of centimetres, the difference of two mounts' vectors of up to a
    hundred metres: a few units in their last place)."""
    from mmsqa.core.georeference import SensorCorrection, correction_shift

    traj = _trajectory()
    t, x = _points(traj)
    calib = SensorCalibration("S", [0.3, -0.2, -1.1], np.radians([1.0, -2.0, 91.0]))
    corr = SensorCorrection([0.02, -0.01, 0.015], np.radians([0.05, -0.03, 0.04]))
    dp = np.random.default_rng(6).normal(0, 0.05, (len(t), 3))
    r = scanner_vectors(traj, calib, t, x)
    want = correction_shift(r, x, traj.pose_near(t), calib, corr, dp)
    mount = euler_zyx(corr.boresight) @ calib.matrix
    got = traj.plain_shift(t, x, calib.lever_arm, calib.matrix, corr.lever_arm, mount, dp)
    assert np.abs(got - want).max() < 1e-13
    assert np.abs(want).max() > 0.01  # centimetres moved
    empty = traj.plain_shift(
        np.zeros(0),
        np.zeros((0, 3)),
        calib.lever_arm,
        calib.matrix,
        corr.lever_arm,
        mount,
        np.zeros((0, 3)),
    )
    assert empty.shape == (0, 3)


def test_plain_shift_interpolates_the_position_correction_as_np_interp_does():
    """Nodes and values of the position correction given instead of its values at the points:
    the same bits as np.interp's values given (times on the nodes, between them, before and
    after them, out of order and repeated)."""
    traj = _trajectory()
    t, x = _points(traj)
    rng = np.random.default_rng(7)
    t = t.copy()
    t[::7] = rng.permutation(t[::7])  # out of order
    t[1::11] = t[0::11][: t[1::11].size]  # repeated
    calib = SensorCalibration("S", [0.3, -0.2, -1.1], np.radians([1.0, -2.0, 91.0]))
    mount = euler_zyx(np.radians([0.05, -0.03, 0.04])) @ calib.matrix
    da = np.array([0.02, -0.01, 0.015])
    inner = np.sort(rng.uniform(t.min() + 0.1, t.max() - 0.1, 300))
    grid = np.unique(np.concatenate([inner, t[::50]]))  # some times on the nodes
    values = rng.normal(0, 0.05, (grid.size, 3))
    values[5] = values[6]  # a flat piece
    dp = np.column_stack([np.interp(t, grid, values[:, k]) for k in range(3)])
    want = traj.plain_shift(t, x, calib.lever_arm, calib.matrix, da, mount, dp)
    got = traj.plain_shift(t, x, calib.lever_arm, calib.matrix, da, mount, (grid, values))
    assert (t < grid[0]).any() and (t > grid[-1]).any() and np.isin(t, grid).any()
    assert np.array_equal(got, want)
    values[40] = np.inf  # not finite: np.interp itself (its second try where a sum is NaN)
    dp = np.column_stack([np.interp(t, grid, values[:, k]) for k in range(3)])
    want = traj.plain_shift(t, x, calib.lever_arm, calib.matrix, da, mount, dp)
    got = traj.plain_shift(t, x, calib.lever_arm, calib.matrix, da, mount, (grid, values))
    assert not np.isfinite(want).all() and np.array_equal(got, want, equal_nan=True)


def test_turned_derivatives_are_einsums_numbers():
    from mmsqa.compiled.partials import turned_derivatives
    from mmsqa.core.rotation import euler_zyx_derivatives

    rng = np.random.default_rng(12)
    rot = euler_zyx(rng.normal(0, 1, (5000, 3)))
    d = euler_zyx_derivatives(np.radians([0.05, -0.03, 0.04]))
    v = rng.normal(0, 30, (5000, 3))
    out = np.empty((5000, 3, 3))
    turned_derivatives(rot, d, v, out)
    assert np.array_equal(out, np.einsum("nij,kjl,nl->nik", rot, d, v))
    # a rotation that is a view (every other one), as the adjustment's selections are not
    turned_derivatives(rot[::2], d, v[::2], out[:2500])
    assert np.array_equal(out[:2500], np.einsum("nij,kjl,nl->nik", rot[::2], d, v[::2]))


def test_unique_inverse_of_a_flattened_table_is_numpys():
    """The adjustment's parameter columns of a plane's points (M, K) flattened: np.unique of the
    table, its distinct columns and every entry's index among them."""
    from mmsqa.compiled.cells import unique_inverse

    cols = np.random.default_rng(13).integers(0, 40, (300, 17))
    uniq, inv = np.unique(cols, return_inverse=True)
    got_u, got_i = unique_inverse(np.ascontiguousarray(cols).ravel())
    assert np.array_equal(got_u, uniq) and np.array_equal(got_i, inv.ravel())


def test_the_points_near_control_are_those_of_the_numpy_grid():
    from mmsqa.planes.near import _near_control

    rng = np.random.default_rng(14)
    local = np.column_stack(
        [rng.uniform(-80, 120, 50_000), rng.uniform(-30, 20, 50_000), rng.normal(0, 2, 50_000)]
    )
    # inside the chunk, on its edges, beyond it (no square of the grid), on square boundaries
    control = np.array(
        [
            [10.0, 0.0, 0.0],
            [-80.0, -30.0, 1.0],
            [500.0, 0.0, 0.0],
            [119.99, 19.99, 0.0],
            [3.0, 3.0, 0.0],
            [-1e-9, 0.6, 0.0],
        ]
    )
    for reach in (0.6, 1.0, 3.0):
        got = _near_control(control, reach, local)
        assert got.size > 50 and np.array_equal(
            got, numpy_forms.near_squares(control, reach, local)
        )
    scattered = np.vstack([local[:10], [[1e6, 1e6, 0.0]]])  # a grid too large: every point
    assert np.array_equal(_near_control(control, 0.6, scattered), np.arange(11))
    assert np.array_equal(numpy_forms.near_squares(control, 0.6, scattered), np.arange(11))


def test_tile_keys_are_the_numpy_formula():
    from mmsqa.compiled.cells import tile_keys

    rng = np.random.default_rng(15)
    xyz = rng.uniform(-500, 500, (20_000, 3))
    xyz[:5, :2] = [[0.0, 0.0], [-1e-12, 25.0], [50.0, -50.0], [-25.0, 1e-300], [24.999999, 0]]
    for size in (25.0, 7.3):
        tile = np.floor(xyz[:, :2] / size).astype(np.int64)
        assert np.array_equal(tile_keys(xyz, size, 1_000_003), tile[:, 0] * 1_000_003 + tile[:, 1])


def test_xyz_of_is_laspys_scaled_coordinates():
    """The stored integers times the scales plus the offsets, as laspy's x, y, z give them (a
    record's fields are strided views), for a slice of a record too."""
    import laspy

    from mmsqa.io.las import xyz_of

    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([0.001, 0.0025, 0.0001])
    header.offsets = np.array([691_000.0, 5_336_000.5, -12.25])
    las = laspy.LasData(header)
    rng = np.random.default_rng(16)
    n = 10_000
    for dim in ("X", "Y", "Z"):
        las[dim] = rng.integers(-(2**31), 2**31 - 1, n, dtype=np.int64)
    pts = las.points
    for part in (pts, pts[3:5000:7]):
        want = np.column_stack([np.asarray(part.x), np.asarray(part.y), np.asarray(part.z)])
        assert np.array_equal(xyz_of(part), want)


def test_shifted_integers_are_numpys_rounding_and_laspys_scaling():
    from mmsqa.compiled.las import shifted_integers

    rng = np.random.default_rng(17)
    raw = rng.integers(-(2**31), 2**31 - 1, 50_000).astype(np.int32)
    scale, offset = 0.25, 691_000.5  # a binary scale: exact halves below
    d = rng.normal(0, 0.05, raw.size)
    d[:1000] = (np.arange(1000) - 500 + 0.5) * scale  # ties: half to even, as np.round
    stored, scaled = np.empty(raw.size, np.int64), np.empty(raw.size)
    shifted_integers(raw, d, scale, offset, stored, scaled)
    want = np.round(raw.astype(np.int64) + d / scale).astype(np.int64)
    assert np.array_equal(stored, want) and np.array_equal(scaled, want * scale + offset)
    ties = raw[:1000].astype(np.int64) + d[:1000] / scale
    assert np.all(ties % 1.0 == 0.5) and np.all(stored[:1000] % 2 == 0)  # each to the even one


def test_the_kernels_take_no_points():
    traj = _trajectory()
    empty = np.zeros((0, 3))
    assert traj.to_body(np.zeros(0), empty).shape == (0, 3)
    near = traj.pose_near(np.zeros(0))
    assert near.rotate(empty).shape == (0, 3) and near.rotation.shape == (0, 3, 3)


def test_unique_inverse_is_numpys():
    from mmsqa.compiled.cells import unique_inverse

    rng = np.random.default_rng(11)
    # runs of equal keys (points of one cell after another), wide and negative keys, collisions
    keys = np.repeat(rng.integers(-(1 << 40), 1 << 40, 3000), rng.integers(1, 30, 3000))
    keys = np.concatenate([keys, rng.integers(0, 50, 5000), [0, 0, -1]])
    for k in (keys, keys[:1], keys[:0], np.zeros(7, np.int64)):
        u, inv = unique_inverse(k)
        want_u, want_inv = np.unique(k, return_inverse=True)
        assert np.array_equal(u, want_u) and np.array_equal(inv, want_inv)


def test_binned_sums_are_bincounts_to_the_bit():
    from mmsqa.compiled.cells import binned_sums

    rng = np.random.default_rng(12)
    m = 500
    inv = rng.integers(0, m, 100_000)
    inv[:5] = m - 1  # the last cell; some cells empty
    xyz = rng.normal(1000.0, 40.0, (inv.size, 3))
    origin = np.array([950.0, 900.0, -20.0])
    cnt, s, ss = binned_sums(inv, m, xyz, origin)
    p = xyz - origin
    assert np.array_equal(cnt, np.bincount(inv, minlength=m).astype(np.float64))
    assert np.array_equal(s, np.column_stack([np.bincount(inv, p[:, a], m) for a in range(3)]))
    pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    want = np.column_stack([np.bincount(inv, p[:, a] * p[:, b], m) for a, b in pairs])
    assert np.array_equal(ss, want)


def test_grid_keys_are_the_numpy_keys_and_clip_to_the_grid():
    from mmsqa.compiled.cells import grid_keys

    rng = np.random.default_rng(13)
    origin, cell = np.array([500_000.0, 4_000_000.0, -10.0]), 0.5
    size = np.array([4000, 3000, 200], np.int64)
    xyz = origin + rng.uniform(-5.0, 2100.0, (50_000, 3)) * [1.0, 0.8, 0.06]  # some beyond
    pack = 1 << 21
    keys, rel = grid_keys(xyz, origin, cell, size, pack)
    d = xyz - origin
    ijk = np.clip(np.floor(d / cell).astype(np.int64), 0, size - 1)
    assert (np.floor(d / cell) < 0).any() and (np.floor(d / cell) > size - 1).any()
    assert np.array_equal(keys, (ijk[:, 0] * pack + ijk[:, 1]) * pack + ijk[:, 2])
    assert np.array_equal(rel, d - ijk * cell)


def test_fit_plane_is_the_numpy_fit():
    """Compiled, the plane of the sums has numpy's numbers: numba's eigh is LAPACK's as numpy's
    is. Thin and thick planes at any orientation, vertical and horizontal ones (the sign
    convention's branches), sums of integers."""
    from mmsqa.planes.fit import fit_plane

    rng = np.random.default_rng(18)
    cases = []
    for k in range(3000):
        spread = [5.0, 3.0, 10.0 ** rng.uniform(-4, 0)]
        p = rng.normal(size=(int(rng.integers(3, 200)), 3)) * spread
        p = p @ euler_zyx(rng.uniform(-np.pi, np.pi, 3)).T if k % 3 else p  # some level
        p = p[:, [0, 2, 1]] if k % 7 == 0 else p  # some vertical
        p = p + rng.normal(0, 300, 3)
        cases.append((float(len(p)), p.sum(0), p.T @ p))
    cases.append((4, np.array([4.0, 8, 12]), np.full((3, 3), 50.0)))  # integers, an int count
    for n, s, ss in cases:
        got, want = fit_plane(n, s, ss), numpy_forms.plane_fit(n, s, ss)
        for name in ("centroid", "normal", "eigenvalues"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), name


def _road_and_wall(rng, n, slope, crown, wall_y, bend):
    """A 20 x 12 m road whose cross slope changes sign at y = ``crown``, and a 4 m wall along
    it at y = ``wall_y``, bent by ``bend`` [m] over its length (3 mm of noise on each)."""
    x, y = rng.uniform(0, 20, n), rng.uniform(0, 12, n)
    road = np.column_stack([x, y, slope * np.abs(y - crown) + rng.normal(0, 0.003, n)])
    wall = np.column_stack(
        [rng.uniform(0, 20, n // 3), np.full(n // 3, wall_y), rng.uniform(0, 4, n // 3)]
    )
    wall[:, 1] += bend * wall[:, 0] ** 2 / 20 + rng.normal(0, 0.003, n // 3)
    return road, wall


def _planar_cells(xyz, thickness):
    """The half-metre cells of ``xyz`` and the planar ones among them, as planes.extract takes
    them: (moments, planar cells, their normals and centroids, the growing order, and their
    planar neighbours (first, nbrs))."""
    from mmsqa.planes.extract import _planar_neighbours, cell_moments

    cm = cell_moments(xyz, 0.5, 10)
    planar = (cm.rms < thickness) & cm.spread
    cells = np.flatnonzero(cm.ok)[planar]
    normals = np.ascontiguousarray(cm.v[planar][:, :, 0])
    order = np.argsort(cm.w[planar][:, 0])
    first, nbrs = _planar_neighbours(cm.ukeys[cells], cm.dims)
    return cm, cells, normals, cm.centroid[planar], order, first, nbrs


def test_grown_regions_are_those_of_the_python_loop():
    from mmsqa.compiled.regions import grow_regions

    rng = np.random.default_rng(14)
    # a road with a crown (two cross slopes), a wall, a gently curved kerb and clutter
    road, wall = _road_and_wall(rng, 60_000, 0.02, 6.0, 12.0, 0.002)
    clutter = rng.uniform([0, 0, 0], [20, 12, 3], (6_000, 3))
    xyz = np.vstack([road, wall, clutter])
    cm, cells, normals, centroid, order, first, nbrs = _planar_cells(xyz, 0.01)
    cos_max = np.cos(np.radians(5.0))
    args = (order, first, nbrs, normals, centroid, cells, cm.cnt, cm.s, cm.ss, cos_max, 0.05)
    region, joined, starts = grow_regions(*args)
    want_region, want_regions = numpy_forms.grow_regions(*args)
    assert len(want_regions) > 3 and max(len(r) for r in want_regions) > 100
    assert region.tolist() == want_region
    assert [
        joined[a:b].tolist() for a, b in zip(starts[:-1], starts[1:], strict=True)
    ] == want_regions


@pytest.mark.parametrize(("samples", "ordered"), [(1, False), (2, False), (40, False), (40, True)])
def test_finished_regions_are_those_of_the_numpy_steps(samples, ordered):
    from mmsqa.compiled.cells import grouped_order
    from mmsqa.compiled.regions import finish_regions, grow_regions

    rng = np.random.default_rng(16)
    # a road with a crown (trimmed at it), a wall, a thick rough slab (too thick) and clutter
    n = 60_000
    road, wall = _road_and_wall(rng, n, 0.06, 8.0, 12.1, 0.0)
    slab = np.column_stack(
        [rng.uniform(0, 6, n // 4), rng.uniform(14, 20, n // 4), 2.0 + rng.normal(0, 0.02, n // 4)]
    )
    clutter = rng.uniform([0, 14, 3], [20, 20, 6], (n // 10, 3))
    xyz = np.vstack([road, wall, slab, clutter]) + [300.0, -200.0, 40.0]
    t = np.round(rng.uniform(0, 2, len(xyz)), 3)  # many equal times: the sample's stable order
    if ordered:  # as a file's points mostly come: the kernel takes them as they are
        t = np.sort(t)
    cm, cells, normals, centroid, order, first, nbrs = _planar_cells(xyz, 0.03)
    region, joined, starts = grow_regions(
        order,
        first,
        nbrs,
        normals,
        centroid,
        cells,
        cm.cnt,
        cm.s,
        cm.ss,
        np.cos(np.radians(8.0)),
        0.08,
    )
    cell_region = np.full(cm.ukeys.size, -1)
    cell_region[cells] = region
    by_region, at = grouped_order(cell_region[cm.inv], starts.size - 1)
    common = (
        joined,
        starts,
        cells,
        cm.cnt,
        cm.s,
        cm.ss,
        normals,
        centroid,
        by_region,
        at,
        cm.inv,
        xyz,
        t,
    )
    want = numpy_forms.finish_regions(*common, 4, 8.0, 0.08, 50, 0.006, samples)
    got = finish_regions(*common, 4, np.cos(np.radians(8.0 / 3.0)), 0.04, 50, 0.006, samples)
    found, count, sums, outer, t_min, t_max, kept, kept_at, picks, pick_at = got
    # some regions trimmed, some too thick, some patches
    assert 3 <= len(want) < starts.size - 1
    assert any(len(w[6]) < starts[w[0] + 1] - starts[w[0]] for w in want)
    assert found.tolist() == [w[0] for w in want] and count.tolist() == [w[1] for w in want]
    for i, (_, _, ws, wss, wt0, wt1, wkept, wpick) in enumerate(want):
        # the points' sums in order here, BLAS's there: to rounding
        np.testing.assert_allclose(sums[i], ws, rtol=1e-13)
        np.testing.assert_allclose(outer[i], wss, rtol=1e-13)
        assert (t_min[i], t_max[i]) == (wt0, wt1)
        assert kept[kept_at[i] : kept_at[i + 1]].tolist() == wkept.tolist()
        assert picks[pick_at[i] : pick_at[i + 1]].tolist() == wpick.tolist()


def test_plane_normal_is_fit_plane():
    from mmsqa.compiled.regions import plane_normal
    from mmsqa.planes.fit import fit_plane

    rng = np.random.default_rng(15)
    for normal in ([0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0], [-1.0, 0, 0], [0.3, -0.5, 0.8]):
        p = rng.normal(0, 1, (200, 3))
        p -= np.outer(p @ normal, normal) / np.dot(normal, normal)  # onto the plane
        p += rng.normal(0, 0.01, (200, 3)) + [5.0, -3.0, 2.0]
        n, s, ss = 200.0, p.sum(axis=0), p.T @ p
        centre, got = plane_normal(n, s, ss)
        fit = fit_plane(n, s, ss)
        assert np.array_equal(got, fit.normal) and np.array_equal(centre, fit.centroid)


def test_the_best_plane_try_is_the_numpy_loops():
    from mmsqa.compiled.ransac import best_plane_try

    rng = np.random.default_rng(16)
    ground = np.column_stack([rng.uniform(-3, 3, (2000, 2)), rng.normal(0, 0.004, 2000)])
    kerb = np.column_stack(
        [rng.uniform(-3, 3, 600), rng.uniform(1.0, 3, 600), 0.15 + rng.normal(0, 0.004, 600)]
    )
    wall = np.column_stack(
        [
            rng.uniform(-3, 3, 800),
            np.full(800, 3.0) + rng.normal(0, 0.004, 800),
            rng.uniform(0, 3, 800),
        ]
    )
    xyz = np.vstack([ground, kerb, wall])
    triples = np.array([rng.choice(len(xyz), 3, replace=False) for _ in range(60)])
    triples[0] = [0, 0, 1]  # a degenerate try (two points the same)
    for through, reach in (
        (None, np.inf),
        (np.array([0.5, 2.0, 0.15]), 0.4),
        (np.array([0.5, -1.0, 0.0]), 0.05),
    ):
        want = numpy_forms.best_plane_try(xyz, triples, through, reach, 0.02, 0.5)
        at = np.full(3, np.nan) if through is None else through
        got = best_plane_try(xyz, triples, at, reach, 0.02, 0.5)
        assert want.any() and np.array_equal(got, want)


def test_shared_cells_count_as_the_box_and_the_tree_do():
    """Also at the reach exactly, and with the grid's squares."""
    from scipy.spatial import cKDTree

    from mmsqa.compiled.overlap import shared_cells

    rng = np.random.default_rng(17)
    reach = 0.75 * 0.5
    for k in range(40):
        small = rng.uniform(0, 10, (rng.integers(1, 300), 2))
        big = rng.uniform(3 + k % 7, 15, (rng.integers(1, 900), 2))
        big[0] = small[0] + [reach, 0.0]  # exactly at the reach: not within (strict)
        big[-1] = small[-1] + [0.0, np.nextafter(reach, 0.0)]  # just within, where 2+ cells
        inside = np.all(
            (small >= big.min(axis=0) - reach) & (small <= big.max(axis=0) + reach), axis=1
        )
        hits = (
            cKDTree(big).query(small[inside], distance_upper_bound=reach)[0] if inside.any() else []
        )
        want = int(np.isfinite(hits).sum())
        for brute_pairs in (10**9, 0):  # every pair compared; the pairs in the grid's squares
            got, n, shared = shared_cells(small, big, reach, brute_pairs)
            assert np.array_equal(got, inside) and (n, shared) == (int(inside.sum()), want)


def test_symmetric_eigh_is_numpys_to_rounding():
    """compiled.eigen.symmetric_eigh against numpy.linalg.eigh on thin cells in every
    orientation (the swath separation's), random, degenerate, diagonal and zero matrices: the
    same eigenvalues to 1e-14 of the largest (the thin cells' smallest to 1e-9 of itself), the
    same eigenvectors up to their sign where the eigenvalues are apart, and A = V W V^T."""
    from mmsqa.compiled.eigen import symmetric_eigh

    rng = np.random.default_rng(1)
    m = 20_000
    q, _ = np.linalg.qr(rng.normal(size=(m, 3, 3)))
    spread = np.array([0.15, 0.12, 0.002]) ** 2 * rng.uniform(0.2, 1, (m, 3))
    cov = np.einsum("mij,mj,mkj->mik", q, spread, q)  # thin cells, any orientation
    thin = slice(0, m)
    extra = rng.normal(size=(500, 3, 3))
    cov = np.concatenate(
        [
            cov,
            extra @ extra.transpose(0, 2, 1),  # random
            np.broadcast_to(np.eye(3) * 0.01, (5, 3, 3)),  # degenerate
            np.broadcast_to(np.diag([3.0, 1.0, 2.0]), (1, 3, 3)),  # diagonal
            np.zeros((1, 3, 3)),
        ]
    )
    w, v = symmetric_eigh(cov)
    w0, v0 = np.linalg.eigh(cov)
    largest = np.abs(w0).max(axis=1)
    assert (np.abs(w - w0).max(axis=1) <= 1e-14 * largest + 1e-300).all()
    assert (np.abs(w[thin, 0] - w0[thin, 0]) <= 1e-9 * w0[thin, 0]).all()
    back = np.einsum("mij,mj,mkj->mik", v, w, v)
    assert (np.abs(back - cov).max(axis=(1, 2)) <= 1e-14 * largest + 1e-300).all()
    assert np.abs(np.einsum("mji,mjk->mik", v, v) - np.eye(3)).max() < 1e-14
    apart = np.arange(m)  # the thin cells' normals: their own vector, up to its sign
    assert (np.abs(np.einsum("mi,mi->m", v[apart, :, 0], v0[apart, :, 0])) > 1 - 1e-13).all()
    assert w[-2].tolist() == [1.0, 2.0, 3.0] and w[-1].tolist() == [0.0, 0.0, 0.0]
    assert symmetric_eigh(np.zeros((0, 3, 3)))[0].shape == (0, 3)


def test_cell_keys_grouped_order_and_column_sums_are_numpys():
    """The plane extraction's cell keys, its points region by region and its patches' sums:
    compiled.cells against the numpy steps they replaced, to the bit."""
    from mmsqa.compiled.cells import cell_keys, column_sums, grouped_order

    rng = np.random.default_rng(8)
    xyz = rng.uniform(0, 1, (50_000, 3)) * [40.0, 30.0, 8.0] + [4.5e5, 5.4e6, 12.0]
    origin, size = xyz.min(axis=0), 0.35
    key3 = np.floor((xyz - origin) / size).astype(np.int64)
    dims = key3.max(axis=0) + 3
    flat = (key3[:, 0] + 1) * dims[1] * dims[2] + (key3[:, 1] + 1) * dims[2] + (key3[:, 2] + 1)
    got, got_dims = cell_keys(xyz, origin, size)
    assert got_dims.tolist() == dims.tolist() and np.array_equal(got, flat)

    for count in (0, 1, 7, 300):
        group = rng.integers(-1, count, 20_000) if count else np.full(20_000, -1)
        order, first = grouped_order(group, count)
        expected = np.argsort(group, kind="stable")
        assert np.array_equal(order, expected)
        assert np.array_equal(first, np.searchsorted(group[expected], np.arange(count + 1)))

    for n in (0, 1, 5, 12_345):
        part = xyz[rng.permutation(len(xyz))[:n]]
        assert np.array_equal(column_sums(part), part.sum(axis=0))
        if n:  # apply's chunk centre: the mean is the sum over the count
            assert np.array_equal(column_sums(part) / n, part.mean(axis=0))


def test_row_norms_are_numpys():
    from mmsqa.compiled.cells import row_norms

    a = np.random.default_rng(2).normal(0, 0.05, (100_000, 3))
    assert np.array_equal(row_norms(a), np.linalg.norm(a, axis=1))


def test_the_cubic_at_the_points_is_the_designs_product_to_rounding():
    """The local frame's polynomial point by point: the design's monomials and products, but
    summed in an order of its own (so to rounding, not to the bit); written into ``out``, also
    through a strided view (the x, y, z columns of a chunk)."""
    from mmsqa.compiled.polynomial import cubic_local
    from mmsqa.core.frames import _cubic_design

    rng = np.random.default_rng(8)
    xyz = np.column_stack(
        [
            691850 + rng.uniform(-150, 150, 50_000),
            5336170 + rng.uniform(-50, 50, 50_000),
            rng.uniform(540, 600, 50_000),
        ]
    )
    centre, half = np.array([691850.0, 5336170.0, 570.0]), np.array([150.0, 50.0, 30.0])
    coef = rng.normal(0, 1, (20, 3)) * np.array([300.0, 300.0, 30.0])  # metres, as the fits
    u, v, w = ((xyz[:, k] - centre[k]) / half[k] for k in range(3))
    expected = _cubic_design(u, v, w).T @ coef
    out = np.full_like(xyz, np.nan)
    cubic_local(xyz[:, 0], xyz[:, 1], xyz[:, 2], centre, half, coef, out)
    scale = np.abs(coef).sum(axis=0)  # the largest a sum of the terms can be
    assert np.all(np.abs(out - expected) <= 1e-15 * 8 * scale)
    assert not np.array_equal(out, expected)  # it is not the products themselves


def test_box_pairs_are_the_grids_pairs():
    """compiled.overlap.box_pairs (a sweep along x) finds the pairs the hash grid found: boxes
    of different files that meet, touching ones included, in the same order."""
    from mmsqa.compiled.overlap import box_pairs

    rng = np.random.default_rng(4)
    n = 3000
    lo = rng.uniform(0, 1, (n, 3)) * [2000.0, 60.0, 20.0] - [0.0, 30.0, 0.0]
    hi = lo + rng.uniform(0.2, 25.0, (n, 3))
    lo[50:100] = lo[:50]  # boxes that touch at a face
    lo[50:100, 0] = hi[:50, 0]
    hi[50:100] = lo[50:100] + 3.0
    files = rng.integers(0, 6, n)
    got = box_pairs(lo, hi, files)
    assert len(got) > 1000 and np.array_equal(got, numpy_forms.box_pairs(lo, hi, files))
    assert box_pairs(lo[:1], hi[:1], files[:1]).shape == (0, 2)


def test_pair_separations_are_the_numpy_steps():
    """compiled.swath.pair_separations against the numpy steps: the same cells and classes,
    the distances to the last bits (the dot products' order)."""
    from mmsqa.compiled.swath import pair_separations

    rng = np.random.default_rng(6)
    pack, n = 1 << 20, 40_000
    ijk = rng.integers(0, 60, (n, 3))
    keys = np.unique(ijk[:, 0] * pack * pack + ijk[:, 1] * pack + ijk[:, 2])
    m = keys.size

    def cells(tilt):
        normal = np.tile([0.0, 0.0, 1.0], (m, 1)) + rng.normal(0, tilt, (m, 3))
        normal[: m // 3] = [1.0, 0.0, 0.0] + rng.normal(0, tilt, (m // 3, 3))  # facades
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        return normal, rng.uniform(0, 0.5, (m, 3))

    (na, ca), (nb, cb) = cells(0.02), cells(0.05)
    a_rows = np.sort(rng.choice(m, m // 2, replace=False))
    b_rows = np.sort(rng.choice(m, m // 2, replace=False))
    step = np.array([pack * pack, pack, 1])[np.argmax(np.abs(na[a_rows]), axis=1)]
    args = (
        a_rows,
        keys[a_rows],
        step,
        na,
        ca,
        b_rows,
        keys[b_rows],
        nb,
        cb,
        np.cos(np.radians(5.0)),
        np.cos(np.radians(30.0)),
        np.sin(np.radians(30.0)),
    )
    rows, d, kind = pair_separations(*args)
    rows0, d0, kind0 = numpy_forms.pair_separations(*args)
    assert rows.size > 1000 and np.array_equal(rows, rows0) and np.array_equal(kind, kind0)
    assert np.abs(d - d0).max() <= 4 * np.spacing(0.5)
    assert set(kind.tolist()) >= {0, 1}
    empty = pair_separations(*args[:5], b_rows[:0], keys[:0], nb, cb, *args[9:])
    assert [a.size for a in empty] == [0, 0, 0]


def test_the_nearest_rectangle_hit_is_the_numpy_steps():
    """Rays against rectangles (some parallel to a ray: a division by zero; some hit twice at
    one distance): the same distances to the bit and the first of equal ones, as argmin."""
    from mmsqa.compiled.raycast import nearest_rect_hits

    rng = np.random.default_rng(11)
    n, r = 3000, 60
    o = rng.uniform(-20, 20, (n, 3))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    d[:50] = [1.0, 0.0, 0.0]  # parallel to the rectangles whose normal is z
    nrm = rng.normal(size=(r, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    nrm[:10] = [0.0, 0.0, 1.0]
    u = np.cross(nrm, [0.3, 0.5, 0.8])
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(nrm, u)
    c = rng.uniform(-20, 20, (r, 3))
    c[11], nrm[11], u[11], v[11] = c[10], nrm[10], u[10], v[10]  # a rectangle twice
    half = rng.uniform(1, 15, (r, 2))
    want_t, want_k = numpy_forms.nearest_rect_hits(o, d, c, nrm, u, v, half, 40.0)
    t, k = nearest_rect_hits(
        d @ nrm.T,
        o @ nrm.T,
        o @ u.T,
        o @ v.T,
        d @ u.T,
        d @ v.T,
        (c * nrm).sum(1),
        (c * u).sum(1),
        (c * v).sum(1),
        np.ascontiguousarray(half[:, 0]),
        np.ascontiguousarray(half[:, 1]),
        40.0,
    )
    hit = np.isfinite(want_t)
    assert 0.2 < hit.mean() < 0.99 and (want_k == 10).any()
    assert np.array_equal(t, want_t) and np.array_equal(k, want_k)


def _target_scenes(count):
    """Bright points in a target and dark ones around it, over grids of candidate centres:
    targets large and small, clear margins or none (sums of size 1e-36 to 1e3)."""
    for seed in range(count):
        rng = np.random.default_rng(seed)
        r, gap = rng.uniform(0.03, 0.2), rng.choice([0.0, 0.02, 0.06])
        bright = rng.uniform(-r, r, (rng.integers(1, 60), 2))
        bright = bright[np.hypot(*bright.T) < r - gap]
        dark = rng.uniform(-1.6 * r - 0.05, 1.6 * r + 0.05, (rng.integers(0, 1500), 2))
        dark = dark[np.hypot(*dark.T) > r + gap]
        step = 1.2 * r / rng.integers(8, 30)  # 81 to 961 candidates
        axes = [np.arange(-0.6 * r, 0.6 * r + 0.5 * step, step)] * 2
        cells = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
        yield (
            r,
            np.ascontiguousarray(bright),
            np.ascontiguousarray(dark),
            cells,
            rng.uniform(0, 1.5),
        )


def test_a_targets_likelihood_is_the_numpy_sum_with_the_far_terms_left_out():
    """The compiled likelihood over candidate centres, discs and squares: SciPy's own log_ndtr
    (the same bits at the probe values and beyond), and the sums to the bit, though most far
    terms are not worked out; the bound they are left out by holds for SciPy's numbers."""
    from scipy.special import log_ndtr

    from mmsqa.compiled import likelihood
    from mmsqa.planes import targets as control

    address = likelihood.log_ndtr_address()
    assert address != 0  # this SciPy exports it: the compiled path is the one tested
    x = np.linspace(-60.0, 45.0, 200_001)
    assert np.array_equal(likelihood._each(address, x).view(np.int64), log_ndtr(x).view(np.int64))
    far = np.linspace(likelihood._FAR, 40.0, 100_001)
    bound = 1.01 * np.exp(-0.5 * far**2) / (far * np.sqrt(2.0 * np.pi))
    assert np.all(np.abs(log_ndtr(far)) <= bound)
    sizes, sigma = [], control.EDGE_SIGMA
    for r, bright, dark, cells, angle in _target_scenes(30):
        inside = log_ndtr((r - control._distances(bright, cells)) / sigma)
        outside = log_ndtr((control._distances(dark, cells) - r) / sigma)
        want = control._added(inside, outside, len(cells))
        got = likelihood.disc_loglik(address, bright, dark, cells, r, sigma)
        assert np.array_equal(got.view(np.int64), want.view(np.int64))
        inside = log_ndtr(control._square_margin(bright, cells, r, angle) / sigma)
        outside = log_ndtr(-control._square_margin(dark, cells, r, angle) / sigma)
        want_sq = control._added(inside, outside, len(cells))
        got_sq = likelihood.square_loglik(
            address, bright, dark, cells, r, float(np.cos(angle)), float(np.sin(angle)), sigma
        )
        assert np.array_equal(got_sq.view(np.int64), want_sq.view(np.int64))
        sizes += [np.abs(want).min(), np.abs(want).max()]
    assert min(sizes) < 1e-20 and max(sizes) > 100.0  # tiny sums and large ones were met


def test_a_scipy_without_the_exported_log_ndtr_takes_the_numpy_steps(monkeypatch):
    """Where SciPy does not export log_ndtr (the address 0), the centre's likelihood is the
    numpy steps', the same numbers."""
    from mmsqa.compiled import likelihood
    from mmsqa.planes import targets as control

    r, bright, dark, cells, angle = next(_target_scenes(1))
    fast = (
        control._disc_loglik(bright, dark, cells, r),
        control._square_loglik(bright, dark, cells, r, angle),
    )
    monkeypatch.setattr(likelihood, "log_ndtr_address", lambda: 0)
    slow = (
        control._disc_loglik(bright, dark, cells, r),
        control._square_loglik(bright, dark, cells, r, angle),
    )
    for a, b in zip(fast, slow, strict=True):
        assert np.array_equal(a.view(np.int64), b.view(np.int64))


def test_a_means_derivatives_are_add_ats_sums():
    """The derivatives of a target's centre (a mean of its points) by each parameter: the
    compiled pass gives np.add.at's numbers, column after column, the points in their order
    (many points share a parameter, and one point's columns another's)."""
    from mmsqa.compiled.partials import mean_columns

    rng = np.random.default_rng(5)
    m, k, size = 45, 22, 30
    inv = rng.integers(0, size, (m, k))
    jac = rng.normal(size=(m, 3, k)) * 10.0 ** rng.integers(-6, 3, (m, 3, k))
    want = np.zeros((3, size))
    for j in range(k):
        np.add.at(want, (slice(None), inv[:, j]), jac[:, :, j].T / m)
    assert np.array_equal(mean_columns(inv, jac, size).view(np.int64), want.view(np.int64))


def test_the_tries_points_are_numpys_choice_of_three():
    """A robust fit's triples drawn from the generator's raw stream are those of
    ``rng.choice(n, 3, replace=False)``, try after try (Floyd's collisions at small ``n``, the
    rejections of the bounded draws at large ``n``); a stream that ends first says so."""
    from mmsqa.compiled.ransac import choose_triples

    checked = 0
    for seed in range(200):
        for n in (3, 4, 5, 9, 64, 1000, 123_457, 3_000_000_000):
            rng = np.random.default_rng(seed)
            expected = np.array([rng.choice(n, 3, replace=False) for _ in range(60)])
            raw = np.random.default_rng(seed).bit_generator.random_raw(3 * 60 + 16)
            triples, drawn = choose_triples(raw.view(np.uint32), n, 60)
            if drawn:  # at 3e9 about a third of the draws are rejected: the stream may end
                assert np.array_equal(triples, expected), (seed, n)
                checked += 1
    assert checked > 7 * 200
    long = np.random.default_rng(1).bit_generator.random_raw(5000).view(np.uint32)
    triples, drawn = choose_triples(long, 3_000_000_000, 60)
    rng = np.random.default_rng(1)
    assert drawn and np.array_equal(
        triples, [rng.choice(3_000_000_000, 3, replace=False) for _ in range(60)]
    )
    assert not choose_triples(np.zeros(5, np.uint32), 100, 60)[1]  # five draws: one try
    assert not choose_triples(long, 2, 60)[1]  # fewer than three points
