"""Tie planes on the simulated mission, checked against the scene surface each point hit.

Figures measured here (seed 7) are recorded in the issue notes; the assertions hold the
present level so that a regression shows.
"""

import csv
from collections import Counter

import laspy
import numpy as np
import pytest

from mmsqa.planes.extract import Patch
from mmsqa.planes.fit import fit_plane, plane_basis
from mmsqa.planes.match import match_patches
from mmsqa.planes.select import orientation_class

CLUTTER = {"pole", "trunk", "crown", "car"}


@pytest.fixture(scope="module")
def run(small_mission, mission, planes):
    m, stage = mission, planes
    kinds = {
        int(r["id"]): r["kind"]
        for r in csv.DictReader((small_mission / "truth" / "surfaces.csv").open())
    }
    sid = {
        k: np.asarray(laspy.read(small_mission / "truth" / "lidar" / p.name).surface_id)
        for k, (_, p) in enumerate(m.all_files())
    }
    return m, stage, kinds, sid


def _majorities(tie, sid):
    out = []
    for p in tie.patches:
        top, n = Counter(sid[p.file][p.sample_index].tolist()).most_common(1)[0]
        out.append((top, n / len(p.sample_index)))
    return out


@pytest.mark.slow
def test_tie_planes_are_single_surfaces(run):
    _, stage, kinds, sid = run
    assert len(stage.ties) >= 40
    maj = [_majorities(t, sid) for t in stage.ties]
    joined = sum(len({s for s, _ in m}) > 1 for m in maj)
    clean = sum(len({s for s, _ in m}) == 1 and min(f for _, f in m) >= 0.9 for m in maj)
    assert joined / len(stage.ties) < 0.01
    assert clean / len(stage.ties) >= 0.95
    assert not any(kinds[s] in CLUTTER for m in maj for s, _ in m)  # no tie plane on clutter


@pytest.mark.slow
def test_tie_planes_span_passes_sensors_and_orientations(run):
    _, stage, _, _ = run
    classes = {orientation_class(t.plane.normal) for t in stage.ties}
    assert "horizontal" in classes and len([c for c in classes if c.startswith("vertical")]) >= 3
    passes = {stage.files[f][2] for t in stage.ties for f in t.files}
    assert passes == {1, 2, 3, 4}
    assert any(len({stage.files[f][0] for f in t.files}) == 2 for t in stage.ties)


@pytest.mark.slow
def test_plane_control_is_located(run):
    m, stage, _, _ = run
    kinds = list(m.control.kind)
    planes = [c for c in range(len(kinds)) if kinds[c] == "plane"]
    seen = {o.control for o in stage.control if o.seen and o.kind == "plane"}
    assert len(seen) / len(planes) >= 0.75
    seps = [np.linalg.norm(o.separation) for o in stage.control if o.seen and o.kind == "plane"]
    assert np.median(seps) < 0.15  # decimetres at most before the adjustment


def _target_look_errors(m, stage, folder):
    """Each look at a target against the true centre moved by the mean error of the delivered
    points on the target at that time (the truth as georeferenced with the recorded trajectory
    and calibration): the 3-D errors [m], their Mahalanobis distances under each look's
    covariance, and the well-scanned looks (12 points or more on the target, all round) missed."""
    from mmsqa.io.control import read_control
    from mmsqa.io.las import LasSource

    true = read_control(folder / "truth" / "control.csv")
    true_local = m.point_crs.to_local(m.frame, *true.xyz.T)
    looks = [o for o in stage.control if o.kind == "target"]
    errors, missed, mahalanobis = [], [], []
    for k, (_, path) in enumerate(m.all_files()):
        mine = [o for o in looks if o.file == k]
        if not mine:
            continue
        delivered = laspy.read(path)
        t = m.point_times(LasSource.open(path), np.asarray(delivered.gps_time))
        d = m.point_crs.to_local(m.frame, delivered.x, delivered.y, delivered.z)
        tf = laspy.read(folder / "truth" / "lidar" / path.name)
        x = m.point_crs.to_local(m.frame, tf.x, tf.y, tf.z)
        on_target = np.asarray(tf.target_id) >= 0
        for o in mine:
            sel = on_target & (np.linalg.norm(x - true_local[o.control], axis=1) < 0.45)
            sel &= np.abs(t - o.time) < 1.0  # this look only
            if o.seen:
                e = o.centroid - (true_local[o.control] + (d[sel] - x[sel]).mean(axis=0))
                errors.append(np.linalg.norm(e))
                mahalanobis.append(e @ np.linalg.solve(o.covariance, e))
            elif sel.sum() >= 12 and "partly" not in o.problem:
                missed.append((m.control.ids[o.control], k, o.problem))
    return np.array(errors), np.array(mahalanobis), missed


@pytest.mark.slow
def test_targets_are_located_where_the_recorded_trajectory_put_them(run, small_mission):
    m, stage, _, _ = run
    errors, mahalanobis, missed = _target_look_errors(m, stage, small_mission)
    assert len(errors) >= 5
    assert np.median(errors) < 0.03  # "a few centimetres"
    assert not missed  # a well-scanned target is always found
    # each look's covariance describes its error (chi-square with 3 degrees of freedom: mean 3,
    # exceeded by 0.1% above 16.3)
    assert 1.0 < np.mean(mahalanobis) < 9.0 and max(mahalanobis) < 16.3


@pytest.mark.slow
def test_square_targets_are_located_as_well_as_discs(tmp_path, run, small_mission):
    """The same mission with square targets (60 cm sides, turned at random on their surface,
    named in the control file): located as well as the discs (median 2.1 cm, 49 looks), each
    with its covariance; taken for discs (the control file's shape left out) they are not."""
    from mmsqa.project.mission import load_mission
    from mmsqa.simulate.mission import simulate
    from mmsqa.simulate.presets import preset

    folder = tmp_path / "squares"
    simulate(
        folder, seed=7, config=preset("small").with_(target_shape="square"), show_progress=False
    )
    m = load_mission(folder)
    assert set(m.control.shape[m.control.kind == "target"]) == {"square"}
    stage = mmsqa_extract(m)
    errors, mahalanobis, missed = _target_look_errors(m, stage, folder)
    disc_errors = _target_look_errors(run[0], run[1], small_mission)[0]
    assert (
        len(errors) >= 30
        and np.median(errors) < 1.3 * np.median(disc_errors)
        and np.median(errors) < 0.03
    )
    assert 1.0 < np.mean(mahalanobis) < 9.0
    assert len(missed) <= 2
    # the same files, the shape left out of the control file: discs are looked for
    rows = list(csv.DictReader((folder / "control.csv").open()))
    with (folder / "control.csv").open("w") as fh:
        w = csv.DictWriter(
            fh,
            fieldnames=[k for k in rows[0] if k not in ("shape", "size")],
            lineterminator="\n",
            extrasaction="ignore",
        )
        w.writeheader()
        w.writerows(rows)
    as_discs = mmsqa_extract(load_mission(folder))
    wrong, _, _ = _target_look_errors(m, as_discs, folder)
    assert len(wrong) < len(errors) or np.median(wrong) > np.median(errors)


def mmsqa_extract(m):
    from mmsqa.planes.stage import extract_tie_planes

    return extract_tie_planes(m, workers=2)


def test_target_centre_and_its_covariance_from_few_points():
    """A 60 cm disc on a level surface scanned in lines 20 cm apart with 17 cm between points
    (the small mission's density, 5 to 12 points on the disc), at random phase and line direction:
    the located centre is off by about 1.5 cm per axis, without bias, and the covariance that the
    fit reports matches the errors."""
    from mmsqa.planes.targets import _disc_centre

    rng = np.random.default_rng(3)
    radius, errors, z = 0.3, [], []
    for _ in range(150):
        a = rng.uniform(0, np.pi)
        along, across = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        i, j = np.meshgrid(np.arange(-6, 7), np.arange(-6, 7), indexing="ij")
        grid = (i.ravel() + rng.uniform())[:, None] * 0.17 * along
        grid += (j.ravel() + rng.uniform())[:, None] * 0.20 * across
        centre = rng.uniform(-0.05, 0.05, 2)
        inside = np.hypot(*(grid - centre).T) <= radius
        seen = grid + rng.normal(0, 0.003, grid.shape)  # the points as measured
        xyz = np.column_stack([seen, np.zeros(len(seen))])
        start = xyz[inside].mean(axis=0)
        got, cov = _disc_centre(xyz[inside], xyz[~inside], start, np.array([0.0, 0, 1]), radius)
        u, v = plane_basis(np.array([0.0, 0, 1]))
        e = (got[:2] - centre) @ np.column_stack([u[:2], v[:2]])
        errors.append(e)
        z.append(e @ np.linalg.solve(cov, e))
    errors = np.array(errors)
    rms = np.sqrt((errors**2).mean(axis=0))
    assert np.all(rms < 0.02)
    assert np.all(np.abs(errors.mean(axis=0)) < 3 * rms / np.sqrt(len(errors)))
    assert 1.4 < np.mean(z) < 2.8  # chi-square with 2 degrees of freedom: mean 2


@pytest.mark.slow
def test_outputs_are_written(run):
    _, stage, _, _ = run
    f = stage.folder
    for name in (
        "tie-planes.csv",
        "tie-counts.csv",
        "control-in-lidar.csv",
        "control-summary.csv",
        "tie-samples.npz",
        "tie-planes.png",
        "planes-run.toml",
    ):
        assert (f / name).stat().st_size > 0, name
    rows = list(csv.DictReader((f / "tie-planes.csv").open()))
    assert len(rows) == len(stage.ties)
    counts = {r["group"] for r in csv.DictReader((f / "tie-counts.csv").open())}
    assert counts == {"pass pair", "sensor pair", "class", "segment"}
    summary = list(csv.DictReader((f / "control-summary.csv").open()))
    assert {r["verdict"] for r in summary} <= {"located", "seen badly", "not seen"}
    assert len(summary) == len(stage.unseen) + sum(r["verdict"] == "located" for r in summary)
    s = np.load(f / "tie-samples.npz")
    assert s["tie_xyz"].shape[0] == s["tie_t"].shape[0] == s["tie_r"].shape[0] > 1000


def _patch(file, centre, normal, size=4.0, n=200, seed=0):
    rng = np.random.default_rng(seed)
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross(normal, [0, 0, 1.0]) if abs(normal[2]) < 0.9 else np.cross(normal, [1.0, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    a, b = rng.uniform(-size / 2, size / 2, (2, n))
    pts = np.asarray(centre) + np.outer(a, u) + np.outer(b, v)
    cells = np.asarray(centre) + np.array(
        [[x, y] for x in np.arange(-1.6, 1.7, 0.8) for y in np.arange(-1.6, 1.7, 0.8)]
    ) @ np.vstack([u, v])
    z = np.zeros((0, 3))
    return Patch(
        file,
        n,
        pts.sum(0),
        pts.T @ pts,
        cells,
        0.0,
        1.0,
        z,
        np.zeros(0),
        z,
        np.zeros(0, np.int64),
        0.64,
    )


def test_a_wall_and_the_recess_beside_it_do_not_match():
    from mmsqa.planes.settings import PlanesConfig

    cfg = PlanesConfig()
    wall = _patch(0, [0, 0, 2], [0, 1, 0])
    recess = _patch(1, [4.0, 0.6, 2], [0, 1, 0])  # beside it, 0.6 m back: no overlap
    same = _patch(1, [0.5, 0.2, 2], [0, 1, 0])  # the wall seen 20 cm off in another pass
    ties, _ = match_patches([wall, recess, same], cfg)
    assert len(ties) == 1 and {p.file for p in ties[0].patches} == {0, 1}
    assert recess not in ties[0].patches


def test_fit_plane_orientation_convention():
    pts = np.array([[0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0], [1, 1, 1.0]])
    fit = fit_plane(4, pts.sum(0), pts.T @ pts)
    np.testing.assert_allclose(fit.normal, [0, 0, 1], atol=1e-12)
    assert fit.offset == pytest.approx(-1.0)


@pytest.mark.slow
def test_cli_planes(small_mission, tmp_path, capsys):
    from mmsqa.cli import main

    assert main(["planes", str(small_mission), "--out", str(tmp_path / "p")]) == 0
    assert "tie planes found" in capsys.readouterr().out


def test_plane_basis_is_orthonormal_and_right_handed():
    from mmsqa.planes.fit import plane_basis

    for n in ([0, 0, 1.0], [0, 1.0, 0], [0.6, -0.8, 0], [0.01, 0.02, 0.9997]):
        n = np.asarray(n) / np.linalg.norm(n)
        u, v = plane_basis(n)
        m = np.column_stack([u, v, n])
        np.testing.assert_allclose(m.T @ m, np.eye(3), atol=1e-12)
        assert np.linalg.det(m) == pytest.approx(1.0)


@pytest.mark.slow
def test_patch_samples_wait_in_a_store_and_only_the_selected_come_back(mission, planes, tmp_path):
    """A worker writes its patches' samples to a store and returns the patches without them
    (their times excepted); the planes stage reads back those of the selected tie planes only
    and removes the store."""
    import pickle

    from mmsqa.planes.scan import ScanJob, load_samples, sample_store, scan_file

    kept = scan_file(ScanJob(str(mission.path), 0))
    light = scan_file(ScanJob(str(mission.path), 0, str(tmp_path)))
    assert len(light.patches) == len(kept.patches) > 50
    assert all(p.sample_xyz.size == 0 and p.sample_t.size > 0 for p in light.patches)
    # what is left: the cells, the sample times, the control looks (56% here, 25% on a city file)
    assert len(pickle.dumps(light)) < 0.7 * len(pickle.dumps(kept))
    assert sample_store(tmp_path, 0).exists()
    load_samples(light.patches[::7], tmp_path)
    for a, b in zip(light.patches[::7], kept.patches[::7], strict=True):
        np.testing.assert_array_equal(a.sample_xyz, b.sample_xyz)
        np.testing.assert_array_equal(a.sample_r, b.sample_r)
        np.testing.assert_array_equal(a.sample_index, b.sample_index)
    assert all(p.sample_xyz.size == 0 for p in light.patches[1::7])
    assert not (planes.folder / ".patch-samples").exists()
    for t in planes.ties:
        assert all(len(p.sample_xyz) == len(p.sample_t) > 0 for p in t.patches)


def test_a_full_tile_is_handed_over_before_the_vehicle_leaves_it():
    """``tile_points`` bounds what a tile holds: a tile that fills up is handed over at once and
    the rest of the visit makes a tile of its own; every point comes out exactly once."""
    import dataclasses

    from mmsqa.planes.settings import PlanesConfig
    from mmsqa.planes.tiles import TileBuffer

    cfg = dataclasses.replace(PlanesConfig(), tile_points=2500)
    buf = TileBuffer(cfg)
    out, n = [], 1000
    for k in range(10):  # ten chunks in one tile, one second apart: the vehicle stays in it
        xyz = np.column_stack([np.full(n, 5.0), np.full(n, 5.0), np.arange(n) * 1e-3])
        t = np.full(n, float(k))
        out += list(buf.add(xyz, t, xyz, np.arange(k * n, (k + 1) * n)))
    assert [len(o[3]) for o in out] == [3000, 3000, 3000]
    out += list(buf.flush())
    np.testing.assert_array_equal(np.sort(np.concatenate([o[3] for o in out])), np.arange(10 * n))


def _with_invisible_targets(small_mission, folder):
    """A copy of the small mission whose control file adds check targets where there is no
    target: on the road and sidewalks, 2.5 m from surveyed plane points (the road's intensity
    varies by 5 %, so some of its points are always brighter than the rest)."""
    import shutil

    for name in ("project.toml", "calibration.toml", "trajectory.sbet", "trajectory.smrmsg"):
        shutil.copy(small_mission / name, folder / name)
    shutil.copytree(small_mission / "lidar", folder / "lidar")
    rows = list(csv.DictReader((small_mission / "control.csv").open()))
    ghosts = [
        dict(r, id="X" + r["id"][1:], kind="target", role="check", x=f"{float(r['x']) + 2.5:.4f}")
        for r in rows[:8]
        if r["kind"] == "plane"
    ]
    with (folder / "control.csv").open("w") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows + ghosts)
    return [g["id"] for g in ghosts]


@pytest.mark.slow
def test_a_target_that_is_not_there_is_not_located(small_mission, mission, planes, tmp_path):
    """A target no scanner could see (covered) is not seen in any look, and says why: no bright
    points stand out of the road's own intensity. The real targets are located as before."""
    from helpers import planes_written

    from mmsqa.project.mission import load_mission

    ghosts = _with_invisible_targets(small_mission, tmp_path)
    m = load_mission(tmp_path)
    got = planes_written(m, tmp_path / "planes", workers=2)
    ids = m.control.ids
    looks = [o for o in got.control if ids[o.control] in ghosts]
    assert len(looks) > 30 and not any(o.seen for o in looks)
    assert sum("no target stands out of its host surface" in o.problem for o in looks) > 0.7 * len(
        looks
    )
    assert set(ghosts) <= set(got.unseen)
    before = {
        (mission.control.ids[o.control], o.file, round(o.time, 3)) for o in planes.control if o.seen
    }
    after = {(ids[o.control], o.file, round(o.time, 3)) for o in got.control if o.seen}
    assert after == before  # every real look, and no other
    summary = list(csv.DictReader((tmp_path / "planes" / "control-summary.csv").open()))
    assert {r["verdict"] for r in summary if r["id"] in ghosts} <= {"not seen", "seen badly"}
    # the check statistics stay those of the data: per component within 1.5 times the 1 cm
    # survey sigma, and every ghost is listed as set aside, with its reason
    from mmsqa.adjustment.stage import adjust
    from mmsqa.report.summary import summarize
    from mmsqa.segmentation.segments import segment_mission

    adj = adjust(m, got.samples, segment_mission(m))
    s = summarize(m, adj, tie_planes=got.result)
    after = s.accuracy["after"]
    assert after["rmse_h_measured"] / np.sqrt(2) < 0.015 and after["rmse_v_measured"] < 0.015
    listed = {r["id"]: r["reason"] for r in s.set_aside}
    assert set(ghosts) <= set(listed)
    assert all(
        "no target stands out of its host surface" in listed[g] or "lidar points" in listed[g]
        for g in ghosts
    )


def test_the_disc_evidence_tells_a_disc_from_scattered_bright_points():
    from mmsqa.planes.targets import EVIDENCE, INSIDE_BRIGHT, _contrast, _disc_evidence

    rng = np.random.default_rng(4)
    rel = np.column_stack([rng.uniform(-0.6, 0.6, (400, 2)), np.zeros(400)])
    disc = np.hypot(rel[:, 0], rel[:, 1]) <= 0.3
    g, share = _disc_evidence(rel, disc, np.array([0, 0, 1.0]), 0.3)
    assert g > 10 * EVIDENCE and share == 1.0
    scattered = rng.random(400) < disc.mean()  # as many bright points, anywhere
    g, share = _disc_evidence(rel, scattered, np.array([0, 0, 1.0]), 0.3)
    assert g < EVIDENCE and share < INSIDE_BRIGHT
    host = rng.normal(20000, 1000, 300)
    assert _contrast(host[:10] + 15000, host) > 10 and _contrast(host[:10] + 1500, host) < 3


def test_a_point_at_a_step_is_not_located_on_either_surface():
    """A plane point surveyed where a 15 cm curb runs past it: the lidar shows two parallel
    surfaces at the point, and which was surveyed cannot be told from the data; a point on the
    road a metre from the curb is located."""
    from mmsqa.planes.control import _observe
    from mmsqa.planes.settings import PlanesConfig

    rng = np.random.default_rng(2)
    g = np.arange(-1.0, 1.0, 0.05)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    z = np.where(x > 0.1, 0.15, 0.0) + rng.normal(0, 0.002, x.size)
    xyz = np.column_stack([x, y, z])
    n = len(xyz)
    points = (xyz, np.linspace(0, 1, n), np.zeros((n, 3)), np.full(n, 1000.0))
    at_step = _observe(0, "plane", np.array([0.05, 0.0, 0.0]), 0, points, PlanesConfig())
    assert not at_step.seen and "two surfaces at the point, 15.0 cm apart" in at_step.problem
    away = _observe(0, "plane", np.array([-0.9, 0.0, 0.0]), 0, points, PlanesConfig())
    assert away.seen and abs(away.separation[2]) < 0.005


@pytest.mark.parametrize("spread", [5.0, 500.0])  # a grid the points fill, one they do not
def test_the_occupied_cells_are_numpys_unique_whichever_way_they_are_found(spread):
    from mmsqa.core.cellgrid import occupied

    rng = np.random.default_rng(2)
    key3 = np.floor(rng.uniform(0, spread, (20000, 3))).astype(np.int64)
    dims = key3.max(axis=0) + 3
    flat = (key3[:, 0] + 1) * dims[1] * dims[2] + (key3[:, 1] + 1) * dims[2] + key3[:, 2] + 1
    ukeys, inv = occupied(flat, int(dims.prod()))
    want_keys, want_inv = np.unique(flat, return_inverse=True)
    assert np.array_equal(ukeys, want_keys) and np.array_equal(inv, want_inv)


def test_the_planar_neighbours_are_those_a_lookup_per_offset_finds_in_its_order():
    from mmsqa.planes.extract import _planar_neighbours

    rng = np.random.default_rng(3)
    dims = np.array([12, 9, 7])
    key3 = rng.integers(1, dims - 1, (300, 3))  # inside the padding, as cell_moments keys are
    keys = np.unique(key3[:, 0] * dims[1] * dims[2] + key3[:, 1] * dims[2] + key3[:, 2])
    first, nbrs = _planar_neighbours(keys, dims)
    lookup = {int(k): i for i, k in enumerate(keys)}
    offsets = [
        dx * dims[1] * dims[2] + dy * dims[2] + dz
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dz in (-1, 0, 1)
        if dx or dy or dz
    ]
    for i, k in enumerate(keys):
        want = [lookup[int(k + o)] for o in offsets if int(k + o) in lookup]
        assert nbrs[first[i] : first[i + 1]].tolist() == want


def test_the_points_gathered_near_the_control_are_all_within_reach_and_no_more():
    from scipy.spatial import cKDTree

    from mmsqa.planes.near import NearControl, gather_near

    rng = np.random.default_rng(4)
    control = np.array([[10.0, 5.0, 1.0], [10.4, 5.3, 0.0], [80.0, -20.0, 2.0], [500.0, 0, 0]])
    around = np.repeat(control[:3], 1000, axis=0) + rng.normal(0, 1.0, (3000, 3))
    local = np.vstack([rng.uniform([-10, -40, -2], [120, 40, 5], (200000, 3)), around])
    reach = 1.5
    tree = cKDTree(control)
    near: dict[int, NearControl] = {}
    n = len(local)
    gather_near(near, tree, reach, local, np.arange(n) * 1.0, local, np.ones(n), np.arange(n))
    dist, which = tree.query(local, distance_upper_bound=reach)
    for c in range(len(control)):
        want = np.flatnonzero(np.isfinite(dist) & (which == c))
        got = near[c].arrays()[4] if c in near else np.zeros(0, np.int64)
        assert np.array_equal(got, want)
    assert sum(len(v.arrays()[4]) for v in near.values()) > 1000


def test_scanner_vectors_of_a_few_points_are_those_of_the_whole_chunk(mission):
    """The planes stage works out the scanner vectors of its samples alone (on demand): they
    must be the numbers the whole chunk's inversion gives them, to the bit."""
    from mmsqa.planes.scangeometry import SAMPLE, ScanGeometry
    from mmsqa.runtime.pointstream import stream_points

    sensor, path = mission.all_files()[0]
    every = next(iter(stream_points(mission, sensor, path, workers=2)))
    lazy = next(iter(stream_points(mission, sensor, path, workers=1, scanner=False)))
    assert lazy.vectors is None and np.array_equal(lazy.local, every.local)
    pick = np.random.default_rng(6).choice(len(every.time), 500, replace=False)
    assert np.array_equal(lazy.scanner_at(pick), every.scanner[pick])
    assert np.array_equal(lazy.scanner, every.scanner)
    whole, sampled = ScanGeometry(sensor), ScanGeometry(sensor)
    whole.add(every.scanner, mission.calibration)
    sampled.add(lazy.scanner_at(slice(None, None, SAMPLE)), mission.calibration, sampled=True)
    assert whole.summary() == sampled.summary()


def test_the_overlap_of_two_patches_counts_what_a_tree_of_all_their_cells_counts():
    from scipy.spatial import cKDTree

    from mmsqa.compiled.overlap import pair_overlaps

    rng = np.random.default_rng(7)
    plane = fit_plane(3.0, np.array([0.0, 0.0, 0.3]), np.diag([1.0, 1.0, 0.03]))
    cell = 0.8
    grid = np.array([[x, y, 0.1] for x in np.arange(0, 16, cell) for y in np.arange(0, 8, cell)])
    basis = np.column_stack(plane_basis(plane.normal))
    # half over, at the rim, beside it, far away: overlaps of 100 % down to none
    for shift in (0.0, 3.1, 7.5, 8.7, 15.5, 20.0):
        a = grid + rng.normal(0, 0.05, grid.shape)
        b = grid[: len(grid) // 2] + [shift, 0.4, 0.0]
        small, big = b @ basis, a @ basis
        hits = np.isfinite(cKDTree(big).query(small, distance_upper_bound=0.75 * cell)[0]).sum()
        area, fraction = hits * cell * cell, hits / len(small)
        cells = np.vstack([a, b])
        at = np.array([0, len(a), len(a) + len(b)])
        normals = np.array([plane.normal, plane.normal])
        # the thresholds at the overlap itself: it passes; just above either: it does not
        for min_area, min_fraction, want in (
            (area, fraction, True),
            (area + 1e-9, 0.0, False),
            (0.0, fraction + 1e-9, False),
        ):
            got = pair_overlaps(
                np.array([[0, 1]]), cells, at, normals, cell, min_area, min_fraction
            )
            assert got.tolist() == [want], (shift, min_area, min_fraction)


def test_a_tie_plane_sees_a_segment_when_one_of_its_samples_lies_in_it():
    from mmsqa.planes.select import sees

    rng = np.random.default_rng(9)
    for _ in range(300):
        parts = [rng.uniform(0, 50, rng.integers(0, 20)) for _ in range(3)]
        times = np.sort(np.concatenate(parts))
        a = float(rng.uniform(-5, 55))
        b = a + float(rng.choice([0.0, rng.uniform(0, 10)]))
        if times.size and rng.random() < 0.3:
            a = b = float(rng.choice(times))  # a segment that ends on a sample
        want = any(((p >= a) & (p <= b)).any() for p in parts)
        assert sees(times, a, b) == want


def test_pairs_tested_in_pieces_on_forked_processes_make_the_same_tie_planes(planes, monkeypatch):
    from mmsqa.planes import match
    from mmsqa.runtime.parallel import process_map

    patches = [p for t in planes.ties for p in t.patches]
    here, _ = match.match_patches(patches, planes.config)
    monkeypatch.setattr(match, "PARALLEL_PAIRS", 0)
    forked, _ = match.match_patches(patches, planes.config, process_map(2))
    assert len(here) > 50
    assert [[patches.index(p) for p in t.patches] for t in forked] == [
        [patches.index(p) for p in t.patches] for t in here
    ]


def test_the_target_likelihood_terms_for_all_points_at_once_are_those_point_by_point():
    from scipy.special import log_ndtr

    from mmsqa.planes.targets import _added, _distances, _square_margin

    rng = np.random.default_rng(10)
    pts, cells = rng.normal(0, 0.2, (40, 2)), rng.normal(0, 0.1, (300, 2))
    dist = _distances(pts, cells)
    margin = _square_margin(pts, cells, 0.15, 0.3)
    ca, sa = np.cos(0.3), np.sin(0.3)
    want = np.zeros(len(cells))
    for k, p in enumerate(pts):  # the loops these replaced
        assert np.array_equal(dist[k], np.hypot(*(p - cells).T))
        d = p - cells
        a, b = d[:, 0] * ca + d[:, 1] * sa, -d[:, 0] * sa + d[:, 1] * ca
        assert np.array_equal(margin[k], 0.15 - np.maximum(np.abs(a), np.abs(b)))
        want += log_ndtr((0.15 - dist[k]) / 0.01)
    for k in range(10):
        want += log_ndtr(margin[k] / 0.01)
    got = _added(log_ndtr((0.15 - dist) / 0.01), log_ndtr(margin[:10] / 0.01), len(cells))
    assert np.array_equal(got, want)
