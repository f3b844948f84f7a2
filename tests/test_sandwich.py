"""The misspecification-robust precision (mmsqa.adjustment.sandwich) on the small simulated
mission (seed 7): the compiled scores are numpy's, they add up to the normal equations' vector,
and the calibration's standard deviations widen where the errors are shared within time blocks
(which the model counts as independent) and stay where the errors are the model's."""

from __future__ import annotations

import csv
import dataclasses
import tomllib

import numpy as np
import pytest
import scipy.sparse as sp
from helpers import small_problem

from mmsqa.adjustment import solve as solve_module
from mmsqa.adjustment.model import point_rows
from mmsqa.adjustment.sandwich import score_matrix
from mmsqa.adjustment.stage import adjust
from mmsqa.report.adjustment import write_adjust_outputs

LENGTH = 10.0


def test_a_widened_covariance_keeps_its_correlations():
    """Parameters 1 and 3 of a dense 5 x 5 covariance (their columns stored, the rest on the
    pattern) widened by 4 and 9: their variances times that, every correlation as it was."""
    from mmsqa.adjustment.sparse import Factor

    a = np.random.default_rng(2).normal(size=(8, 5))
    matrix = a.T @ a + 5 * np.eye(5)
    cov = Factor(sp.csc_matrix(matrix)).covariance(np.array([1, 3]))
    wide = cov.inflated(np.array([1, 3]), np.array([4.0, 9.0]))
    every = np.arange(5)
    before, after = cov.block(every), wide.block(every)
    np.testing.assert_allclose(np.diag(after), np.diag(before) * [1, 4, 1, 9, 1], rtol=1e-12)
    corr = lambda c: c / np.sqrt(np.outer(np.diag(c), np.diag(c)))  # noqa: E731
    np.testing.assert_allclose(corr(after), corr(before), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(after, after.T, rtol=1e-12)


def _problem(mission, samples, segmentation, patch_sigma=0.0):
    prob = small_problem(mission, samples, segmentation)
    return dataclasses.replace(prob, patch_sigma=patch_sigma)


def _scores_numpy(prob, g, rows, cluster):
    """One plane's scores per cluster, dense: the derivatives with the plane's three
    parameters projected out, ``a - h S`` (``S``: the plane's normal-equation solve), times the
    weighted residuals about the plane at its optimum, summed per cluster; the surveyed point's
    ``-(hq S) eq / sig^2`` last."""
    from mmsqa.compiled.cells import unique_inverse
    from mmsqa.planes.fit import fit_plane, plane_basis

    idx = np.flatnonzero(g.active)
    x, cols, jac = (a[idx] for a in rows)
    m = len(x)
    fit = fit_plane(m, x.sum(axis=0), x.T @ x)
    n0, c0 = fit.normal, fit.centroid
    u, v = plane_basis(n0)
    rel = x - c0
    f, h = rel @ n0, np.column_stack([rel @ u, rel @ v, np.ones(m)])
    uniq, inv = unique_inverse(np.ascontiguousarray(cols).ravel())
    a = np.zeros((m, uniq.size))
    a[np.arange(m)[:, None], inv.reshape(m, -1)] = np.einsum("j,mjc->mc", n0, jac)
    own = prob.noise_sigma or prob.point_sigma
    weight = np.eye(m) / own**2  # the patches' shared error: (I - c 1 1^T) / own^2 per patch
    if prob.patch_sigma > 0:
        for file in np.unique(g.file[idx]):
            at = np.flatnonzero(g.file[idx] == file)
            c = prob.patch_sigma**2 / (own**2 + at.size * prob.patch_sigma**2)
            weight[np.ix_(at, at)] -= c / own**2
    npp, nph, bp = h.T @ weight @ h, h.T @ weight @ a, h.T @ weight @ f
    surveyed = g.survey is not None
    if surveyed:
        q = g.survey - c0
        sig = np.hypot(np.hypot(*n0[:2]) * g.survey_sigma[0], n0[2] * g.survey_sigma[1])
        hq = np.array([q @ u, q @ v, 1.0])
        npp, bp = npp + np.outer(hq, hq) / sig**2, bp + hq * (q @ n0) / sig**2
    s = np.linalg.solve(npp, np.column_stack([nph, bp]))
    dp = -s[:, -1]
    we = weight @ (f + h @ dp)
    projected = a - h @ s[:, :-1]
    ids = np.unique(cluster[idx])
    parts = np.array([projected[cluster[idx] == c].T @ we[cluster[idx] == c] for c in ids])
    if surveyed:
        ids = np.append(ids, -1)
        parts = np.vstack([parts, -(hq @ s[:, :-1]) * (q @ n0 + hq @ dp) / sig**2])
    return ids, uniq, parts


@pytest.mark.slow
@pytest.mark.parametrize("patch_sigma", [0.0, 0.004])
def test_a_planes_scores_are_numpys_and_add_up_to_its_vector(
    mission, samples, segmentation, patch_sigma
):
    prob = _problem(mission, samples, segmentation, patch_sigma)
    theta = np.random.default_rng(5).normal(0, 0.2, prob.layout.size) * prob.layout.sigma
    compared = split = surveyed = 0
    for members, pts, offsets in solve_module._blocks(prob):
        x, cols, jac = point_rows(prob.layout, theta, pts, prob.calibration)
        cluster = np.floor(pts.t / LENGTH).astype(np.int64)
        for j, k in enumerate(members):
            g = prob.planes[k]
            sl = slice(offsets[j], offsets[j + 1])
            rows = (x[sl], cols[sl], jac[sl])
            *_, contribution, score = solve_module._plane_normals(prob, g, rows, cluster[sl])
            want = _scores_numpy(prob, g, rows, cluster[sl])
            assert np.array_equal(score[0], want[0]) and np.array_equal(score[1], want[1])
            scale = np.abs(want[2]).max()
            np.testing.assert_allclose(score[2], want[2], rtol=0, atol=1e-7 * scale)
            # the parts add up to the reduced vector
            np.testing.assert_allclose(
                score[2].sum(axis=0), contribution[2], rtol=0, atol=1e-7 * scale
            )
            compared += 1
            split += score[0][score[0] >= 0].size > 1
            surveyed += g.survey is not None
    assert compared > 100 and split > 5 and surveyed > 3


@pytest.mark.slow
def test_the_blocks_scores_add_up_to_the_normal_equations_vector(mission, samples, segmentation):
    """Planes, target looks and all: the score matrix's rows sum to the right-hand side less
    the priors' part, and every block is a row (a surveyed point a block of its own)."""
    prob = _problem(mission, samples, segmentation)
    theta = np.random.default_rng(6).normal(0, 0.2, prob.layout.size) * prob.layout.sigma
    ne = solve_module.normal_equations(prob, theta, scores=LENGTH)
    scores = ne.scores
    s = score_matrix(scores, prob.layout.size)
    want = ne.rhs - prob.layout.prior @ theta
    np.testing.assert_allclose(
        np.asarray(s.sum(axis=0)).ravel(), want, rtol=0, atol=1e-9 * np.abs(want).max()
    )
    keys = np.unique(np.concatenate([ids for ids, _, _ in scores]))
    assert s.shape[0] == keys.size
    surveyed = sum(g.survey is not None for g in prob.planes)
    assert (keys < 0).sum() == surveyed and len(prob.targets) > 0


def _shared_range_errors(samples, sigma, seed):
    """The tie points' sensor-frame vectors with an error shared by each file's points within a
    block of ``LENGTH`` seconds (a scanner bias that wanders): one draw of ``sigma`` [m] per
    axis and block."""
    rng = np.random.default_rng(seed)
    block = np.floor(samples.tie_t / LENGTH).astype(np.int64)
    _, which = np.unique(np.column_stack([samples.tie_file, block]), axis=0, return_inverse=True)
    shift = rng.normal(0.0, sigma, (which.max() + 1, 3))
    return dataclasses.replace(samples, tie_r=samples.tie_r + shift[which.ravel()])


@pytest.mark.slow
def test_the_precision_widens_where_errors_are_shared_within_seconds_and_not_elsewhere(
    mission, samples, segmentation, tmp_path
):
    """On the mission as simulated (its trajectory error is the prior's process) no
    calibration standard deviation widens by more than 15 % (measured: none); with 1 cm of
    independent noise more on every point, which sigma0 takes, by at most 30 % (measured: 14 %);
    with 1 cm shared by each file's points over 10 s, which the model counts as independent,
    the median parameter's widens more than twice (measured: 2.9), and the tables and the
    report say so."""
    cfg = dataclasses.replace(mission.config.adjust, max_rounds=2)
    clean = adjust(mission, samples, segmentation, cfg)
    datum = set(clean.layout.datum)
    names = [clean.layout.names[i] for i in clean.layout.calibration_index if i not in datum]
    assert len(names) == 10
    assert max(clean.widened()[n] for n in names) < 1.15, clean.widened()
    noise = np.random.default_rng(3).normal(0.0, 0.01, samples.tie_r.shape)
    noisy = adjust(
        mission, dataclasses.replace(samples, tie_r=samples.tie_r + noise), segmentation, cfg
    )
    assert noisy.sigma0 > 1.5  # the noise is there, and sigma0 says so
    assert max(noisy.widened()[n] for n in names) < 1.3, noisy.widened()
    shared = adjust(mission, _shared_range_errors(samples, 0.01, 11), segmentation, cfg)
    assert np.median([shared.widened()[n] for n in names]) > 2.0, shared.widened()
    write_adjust_outputs(shared, tmp_path, segmentation)
    rows = {r["parameter"]: r for r in csv.DictReader(open(tmp_path / "parameters.csv"))}
    factor = shared.widened()["lever arm x S1"]
    assert (
        f"its standard deviation {factor:.2f} times the model's"
        in (rows["lever arm x S1"]["determined"])
    )
    doc = tomllib.loads((tmp_path / "adjustment.toml").read_text())["robust_precision"]
    assert doc["block_s"] == LENGTH and doc["std_over_model"]["lever arm x S1"] == factor
    assert "lever arm z S1" not in doc["std_over_model"]  # a datum has no std to widen
