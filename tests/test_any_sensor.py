"""Any sensor, any start (issue 16): thresholds from the measured noise, the multi-beam scanner
model and its scan-geometry check, the coarse planes' agreement, and priors that are widened when
the data pull against them. The whole missions (a spinning sensor on a car and a UAV, a 5 degree
heading error) are in test_missions.py."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mmsqa.adjustment.settings import AdjustConfig
from mmsqa.planes.noise import FACTORS, derived_config
from mmsqa.planes.settings import PlanesConfig


def test_thresholds_follow_the_noise_with_the_settings_as_floors():
    cfg = PlanesConfig()
    d = derived_config(cfg, 0.01)
    assert d.cell_thickness == pytest.approx(5 * 0.01) and d.max_thickness == pytest.approx(0.06)
    assert d.region_distance == pytest.approx(0.08) and d.control_inlier == pytest.approx(0.06)
    a = np.degrees(0.01 * np.sqrt(12) / (cfg.cell_size * np.sqrt(cfg.min_cell_points)))
    assert d.max_angle == pytest.approx(6 * a) and d.match_angle == d.max_angle
    assert d.match_consistency == pytest.approx(d.max_angle / 4)
    # a survey-grade scanner's noise leaves every setting as it is; so do no noise and no switch
    assert derived_config(cfg, 0.002) == cfg
    assert derived_config(cfg, float("nan")) == cfg
    given = dataclasses.replace(cfg, from_data=False)
    assert derived_config(given, 0.01) == given
    assert set(FACTORS) <= {f.name for f in dataclasses.fields(PlanesConfig)}


def test_the_point_sigma_is_the_setting_or_twice_the_noisiest_sensor():
    from mmsqa.adjustment.estimate import point_sigma

    assert point_sigma(0.005, np.array([0.002, 0.006])) == pytest.approx(0.012)
    assert point_sigma(0.005, np.array([0.002, 0.001])) == 0.005
    assert point_sigma(0.005, np.zeros(3)) == 0.005  # not measured


def test_the_noise_is_measured_across_the_whole_of_every_file(mission, monkeypatch):
    """The small mission's 5 mm scanners: about 2 mm about their planes (grazing angles on the
    road carry less of the range noise), from places spread from the first eighth of every file
    to its last."""
    from mmsqa.io.las import LasSource
    from mmsqa.planes.stage import measure_noise
    from mmsqa.runtime.executors import LocalExecutor

    starts: dict[str, list[float]] = {}
    original = LasSource.window

    def recorded(self, start, count):
        starts.setdefault(self.path.name, []).append(start / self.point_count)
        return original(self, start, count)

    monkeypatch.setattr(LasSource, "window", recorded)
    noise = measure_noise(mission, executor=LocalExecutor(workers=1))
    assert set(noise) == {"S1", "S2"}
    for n in noise.values():
        assert 0.001 < n.noise < 0.004 and n.cells > 1000 and n.files == 4 and not n.given
    assert len(starts) == 8
    for where in starts.values():
        assert min(where) < 0.125 and max(where) > 0.875 and len(where) == 8


def test_a_given_noise_is_taken_as_it_is(mission):
    from mmsqa.planes.extract import CellThickness
    from mmsqa.planes.noise import sensor_noise

    noise = sensor_noise([("S1", CellThickness())], dataclasses.replace(PlanesConfig(), noise=0.02))
    assert noise["S1"].noise == 0.02 and noise["S1"].given


# --- the multi-beam scanner -------------------------------------------------------------------


def test_a_multi_beam_sensors_beams_sweep_cones_about_its_spin_axis():
    """The simulator's beam at scan angle theta and elevation e: the georeferencing model's scan
    angle is theta, its angle out of the plane x = 0 is e."""
    from mmsqa.core.georeference import scan_angle
    from mmsqa.planes.scangeometry import out_of_plane
    from mmsqa.simulate.scanner import unit_beams

    theta = np.radians(np.linspace(-179, 179, 50))
    e = np.radians(np.repeat([-15.0, 1.0, 13.0], [20, 20, 10]))
    r = unit_beams(theta, e) * 12.0
    np.testing.assert_allclose(scan_angle(r), theta, atol=1e-12)
    np.testing.assert_allclose(out_of_plane(r), e, atol=1e-12)
    np.testing.assert_array_equal(unit_beams(theta, np.zeros_like(theta)), unit_beams(theta))


def test_a_multi_beam_sensor_fires_all_its_beams_at_every_step():
    from mmsqa.simulate.presets import SIXTEEN_BEAMS, preset
    from mmsqa.simulate.scanner import fire

    spec = preset("spinning").scanners[0]
    assert spec.beams_deg == SIXTEEN_BEAMS
    pulses = fire(spec, 0.0, 0.1)  # one turn at 10 Hz
    steps = int(round(360 / spec.angle_step_deg))
    assert len(pulses.time) == 16 * steps
    assert sorted(set(np.round(np.degrees(pulses.elevation), 6))) == list(SIXTEEN_BEAMS)


def _cone_vectors(beams_deg, tilt_deg=0.0, rng=None):
    from mmsqa.core.rotation import rot_y
    from mmsqa.simulate.scanner import unit_beams

    rng = rng or np.random.default_rng(1)
    theta = rng.uniform(-np.pi, np.pi, 60000)
    e = np.radians(rng.choice(beams_deg, 60000))
    r = unit_beams(theta, e) * rng.uniform(3, 40, (60000, 1))
    return r @ rot_y(np.radians(tilt_deg)).T  # a mounting other than the file's


def test_the_beams_of_a_multi_beam_sensor_are_found_and_a_profile_scanner_has_one():
    from mmsqa.core.georeference import scan_angle
    from mmsqa.planes.scangeometry import find_beams, out_of_plane

    def beams_in(r):
        return np.degrees(find_beams(out_of_plane(r), scan_angle(r)))

    beams = np.arange(-15.0, 16.0, 2.0)
    np.testing.assert_allclose(beams_in(_cone_vectors(beams)), beams, atol=0.02)
    # turned under its calibration: the cones are still told apart
    assert len(beams_in(_cone_vectors(beams, tilt_deg=0.5))) == 16
    assert beams_in(_cone_vectors([0.0])).tolist() == [0.0]
    # a profile scanner turned by a degree: one beam, its angles a sinusoid
    assert beams_in(_cone_vectors([0.0], tilt_deg=1.0)).tolist() == [0.0]


def test_the_peaks_of_a_histogram_are_scipys():
    """scangeometry.find_peaks (written to keep scipy.signal out of the workers) gives what
    scipy.signal.find_peaks gives with the same distance and prominence: on histograms with
    flat tops, ties and peaks closer than the distance."""
    from scipy.signal import find_peaks as scipy_peaks

    from mmsqa.planes.scangeometry import find_peaks

    rng = np.random.default_rng(5)
    for trial in range(300):
        n = int(rng.integers(3, 400))
        x = rng.poisson(rng.uniform(1, 60), n).astype(float)
        if trial % 3 == 0:  # flat tops and plateaus
            x = np.repeat(x[: n // 4 + 1], 4)[:n]
        distance, prominence = int(rng.integers(1, 30)), float(rng.uniform(0.0, 20.0))
        expected, _ = scipy_peaks(x, distance=distance, prominence=prominence)
        got = find_peaks(x.astype(np.int64) if trial % 2 else x, distance, prominence)
        assert got.tolist() == expected.tolist(), (trial, distance, prominence)
    assert find_peaks(np.array([1.0, 2.0]), 1, 0.0).tolist() == []


@pytest.mark.parametrize("tilt", [0.0, 0.3])
def test_the_cones_of_a_multi_beam_sensor_show_a_mounting_turned_under_them(tilt):
    from mmsqa.core.georeference import SensorCalibration
    from mmsqa.planes.scangeometry import ScanGeometry

    g = ScanGeometry("V1")
    cal = {"V1": SensorCalibration("V1", np.zeros(3), np.zeros(3))}
    r = _cone_vectors(np.arange(-15.0, 16.0, 2.0), tilt_deg=tilt)
    for chunk in np.array_split(r, 3):
        g.add(np.repeat(chunk, 10, axis=0), cal)  # every tenth point enters the sums
    assert g.multi_beam and g.summary()["beams"] == 16
    # at 15 degrees elevation a turn of the cone changes alpha by cos(15) of the tilt
    assert g.tilt_deg == pytest.approx(tilt, abs=0.02 * tilt + 1e-6)
    assert g.scatter_deg < 0.05 * tilt + 1e-6


# --- coarse to fine ---------------------------------------------------------------------------


def _patch(file, centre, normal, rng):
    from mmsqa.planes.extract import Patch
    from mmsqa.planes.fit import plane_basis

    u, v = plane_basis(np.asarray(normal, float))
    pts = centre + np.outer(rng.uniform(-2, 2, 200), u) + np.outer(rng.uniform(-2, 2, 200), v)
    z3 = np.zeros((0, 3))
    return Patch(
        file,
        len(pts),
        pts.sum(0),
        pts.T @ pts,
        pts[:20],
        0.0,
        1.0,
        z3,
        np.zeros(0),
        z3,
        np.zeros(0, np.int64),
    )


def test_the_coarse_planes_tell_how_far_apart_the_passes_are():
    from mmsqa.planes.coarse import agreement
    from mmsqa.planes.match import TiePlane

    rng = np.random.default_rng(3)
    up = np.array([0.0, 0.0, 1.0])
    tilted = np.array([np.sin(np.radians(3.0)), 0.0, np.cos(np.radians(3.0))])
    apart = [
        TiePlane(
            k, [_patch(0, [10.0 * k, 0, 0], up, rng), _patch(1, [10.0 * k, 0, 0.6], tilted, rng)]
        )
        for k in range(5)
    ]
    a = agreement(apart)
    assert a.planes == 5 and a.patches == 10
    assert a.offset == pytest.approx(0.3, abs=0.01) and a.angle > 1.0
    assert not a.within(PlanesConfig(), 0.5)
    close = [
        TiePlane(k, [_patch(0, [10.0 * k, 0, 0], up, rng), _patch(1, [10.0 * k, 0, 0.01], up, rng)])
        for k in range(5)
    ]
    b = agreement(close)
    assert b.within(PlanesConfig(), 0.5) and b.better_than(a) and not a.better_than(b)
    assert agreement([]).planes == 0


def test_a_prior_that_holds_the_estimate_back_is_widened_until_the_data_decide():
    """The tiny synthetic street of test_solver with a boresight error of 0.3-0.35 deg and a
    prior of 0.02 deg: the first estimate lies 12 to 17 prior sigmas from zero; widened, the
    estimate is the truth to its precision and no longer held."""
    from test_solver import CFG, SEGMENTATION, _data, _estimated_minus_wanted

    from mmsqa.adjustment.estimate import adjust_block
    from mmsqa.adjustment.rounds import widen_held_priors

    data, traj, nominal = _data()
    tight = dataclasses.replace(CFG, boresight_sigma=0.02)

    def run(cfg: AdjustConfig):
        return adjust_block(data, SEGMENTATION, traj, None, {"S1": nominal}, cfg)

    first = run(tight)
    assert first.prior_pulls(3.0)
    last, rounds = widen_held_priors(run, tight, first, 3.0, 2)
    assert 1 <= len(rounds) <= 2 and "held back by its prior: boresight" in rounds[0][1]
    assert last.config.boresight_sigma > 0.5  # twice the 0.35 deg it was held from
    err = _estimated_minus_wanted(last, nominal)
    std = np.degrees(last.sensor_data_std()[0, 0:3])
    assert np.all(np.abs(err) < 4 * std), (err, std)
    assert not last.prior_pulls(3.0)
    assert np.abs(err).max() < np.abs(_estimated_minus_wanted(first, nominal)).max()
