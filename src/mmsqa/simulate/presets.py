"""Parameters of a simulated mission, and the named presets (``small`` for tests, ``city`` for
benchmarks)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

__all__ = ["ScannerSpec", "SimulationConfig", "PRESETS", "preset"]


@dataclass(frozen=True)
class ScannerSpec:
    """One scanner: its true mounting and its measurement properties. A profile scanner (one
    beam in its scan plane) unless ``beams_deg`` lists the beams of a spinning multi-beam sensor
    (:mod:`mmsqa.simulate.scanner`: the scanner frame's x is the axis it spins about)."""

    name: str
    #: true lever arm, body frame (x forward, y right, z down) [m]
    lever_arm: tuple[float, float, float]
    #: true boresight omega, phi, kappa [deg] (B = Rz(kappa) Ry(phi) Rx(omega))
    boresight_deg: tuple[float, float, float]
    line_rate: float = 20.0  #: scan lines (a multi-beam sensor: turns) per second [Hz]
    angle_step_deg: float = 1.2  #: angular step between firings in a line [deg]
    max_range: float = 60.0  #: [m]
    range_noise: float = 0.005  #: 1-sigma range noise [m]
    #: elevation angles of a multi-beam sensor's beams out of the plane x = 0 [deg]; all fire at
    #: every step. Empty: a profile scanner
    beams_deg: tuple[float, ...] = ()
    #: the scanner's time stamps are late by this against the INS: stamped - measured [s]
    time_stamp_error: float = 0.0


#: a 16-beam spinning sensor of the Velodyne VLP-16 class: beams 2 degrees apart from -15 to +15
#: degrees, 10 turns a second, 3 cm range accuracy (1.5 cm sigma)
SIXTEEN_BEAMS = tuple(float(e) for e in range(-15, 16, 2))


@dataclass(frozen=True)
class SimulationConfig:
    """Everything that shapes a simulated mission (all lengths [m], times [s], angles [deg])."""

    preset: str = "small"
    #: corridor legs: (length [m], turn to the next leg [deg, left positive], grade [-])
    legs: tuple[tuple[float, float, float], ...] = ((110.0, 35.0, 0.010), (90.0, 0.0, 0.005))
    passes: int = 4  #: passes along the corridor, alternating direction
    #: all passes in one direction: the vehicle drives back with the lasers off
    one_direction: bool = False
    speed: float = 8.0  #: driving speed in the corridor [m/s]
    #: the small preset scans 40 lines/s: 20 cm line spacing, enough points on a 60 cm target
    scanners: tuple[ScannerSpec, ...] = (
        ScannerSpec("S1", (0.90, -0.55, -0.45), (0.0, -10.0, 45.0), line_rate=40.0),
        ScannerSpec("S2", (0.90, 0.55, -0.45), (0.0, -10.0, 135.0), line_rate=40.0),
    )
    #: nominal-calibration errors (nominal = true + error), drawn with random sign; the boresight
    #: error the same on every axis, or one per axis (omega, phi, kappa)
    boresight_error_deg: float | tuple[float, float, float] = 0.05
    lever_arm_error: float = 0.02
    #: recorded-trajectory errors (recorded = true + error), local ENU [m]
    offset_sigma: float = 0.02  #: constant offset per axis
    drift: float = 0.01  #: slow drift amplitude over the mission
    wander: float = 0.004  #: sigma of the amplitude of two slow oscillations (periods of minutes)
    outage_pass: int = 2  #: the pass with the GNSS outage
    outage_duration: float = 12.0  #: [s]
    outage_peak: float = 0.30  #: peak position error and RMS in the outage [m]
    multipath_pass: int = 3  #: a smaller degradation in this pass (0: none)
    multipath_peak: float = 0.06
    multipath_duration: float = 6.0
    base_rms: tuple[float, float, float] = (0.012, 0.012, 0.020)  #: N, E, D position RMS [m]
    #: reported roll, pitch, heading RMS in good GNSS [deg] (a survey-grade INS)
    base_attitude_rms_deg: tuple[float, float, float] = (0.005, 0.005, 0.015)
    #: peak attitude error in the outage: roll, pitch, heading [deg] (a lesser INS's drift)
    outage_attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: the trajectory error's process (:mod:`mmsqa.simulate.errors`): "bump" (the default: a
    #: sin² bump in a random direction in the outage and the multipath episode), or one the
    #: adjustment does not assume: "ins-drift", "multipath-jumps", "random-walk",
    #: "pass-offset", "attitude-wander", "heading-drift", "mixture"; "none": no trajectory
    #: error at all (the floor)
    error_process: str = "bump"
    #: the buildings on one side of every street left out (a park, a river bank): facades on
    #: one side only
    open_side: bool = False
    #: the vehicle flies this high above the road, level (a UAV); 0: a car on the road [m]
    altitude: float = 0.0
    #: control: at most this many of the corridor's candidates (the small one has 40 and 14),
    #: this share of them check points (Edition 2 asks for 30 check points)
    control_planes: int = 40
    control_targets: int = 14
    check_fraction: float = 0.7
    survey_sigma: float = 0.01  #: survey noise per coordinate [m]
    #: targets: "disc", "square" (60 cm sides, turned at random) or "mixed" (every other one)
    target_shape: str = "disc"
    #: the contract written into the project's [qa] [m]
    qa_horizontal_rmse: float = 0.04
    qa_vertical_rmse: float = 0.025
    qa_relative_rmse: float = 0.01
    #: where and when
    origin_lat: float = 48.1500
    origin_lon: float = 11.5800
    origin_height: float = 565.0  #: ellipsoidal [m]
    crs: str = "EPSG:25832"  #: ETRS89 / UTM zone 32N, ellipsoidal heights
    start_utc: str = "2026-06-17T08:00:00"
    trajectory_rate: float = 200.0  #: [Hz]
    accuracy_rate: float = 1.0  #: SMRMSG rate [Hz]
    chunk_seconds: float = 0.5  #: scanning is simulated in chunks of this length
    extra: dict = field(default_factory=dict, compare=False)

    def with_(self, **changes: Any) -> SimulationConfig:
        return dataclasses.replace(self, **changes)


def _city() -> SimulationConfig:
    fast: dict[str, Any] = dict(line_rate=100.0, angle_step_deg=0.5, max_range=80.0)
    return SimulationConfig(
        preset="city",
        legs=((500.0, 30.0, 0.010), (450.0, -40.0, 0.004), (400.0, 0.0, -0.006)),
        speed=10.0,
        scanners=(
            ScannerSpec("S1", (0.90, -0.55, -0.45), (0.0, -10.0, 45.0), **fast),
            ScannerSpec("S2", (0.90, 0.55, -0.45), (0.0, -10.0, 135.0), **fast),
        ),
        outage_duration=30.0,
        multipath_duration=10.0,
        control_planes=120,
        control_targets=30,
        chunk_seconds=0.1,
    )


def _sixteen_beams(
    lever_arm: tuple[float, float, float],
    boresight_deg: tuple[float, float, float],
    max_range: float,
) -> ScannerSpec:
    return ScannerSpec(
        "V1",
        lever_arm,
        boresight_deg,
        line_rate=10.0,
        angle_step_deg=0.4,
        max_range=max_range,
        range_noise=0.015,
        beams_deg=SIXTEEN_BEAMS,
    )


#: a fresh installation: the mounting known to 1.5 degrees and 10 cm; two opposite passes, a few
#: targets and plane points as control
FRESH: dict[str, Any] = dict(
    passes=2, boresight_error_deg=1.5, lever_arm_error=0.10, control_planes=30, control_targets=6
)


def _spinning() -> SimulationConfig:
    """A car with one 16-beam spinning sensor, tilted forward 20 degrees from upright (its spin
    axis is the scanner's x: boresight phi 70 degrees), on a fresh installation."""
    return SimulationConfig(
        preset="spinning",
        legs=((120.0, 30.0, 0.010), (80.0, 0.0, 0.004)),
        speed=6.0,
        scanners=(_sixteen_beams((0.2, 0.0, -0.9), (0.0, 70.0, 0.0), 50.0),),
        **FRESH,
    )


def _uav() -> SimulationConfig:
    """A UAV 25 m above the street with a 16-beam sensor spinning about its flight direction (the
    beams sweep across the track), two opposite lines, on a fresh installation."""
    return SimulationConfig(
        preset="uav",
        legs=((140.0, 0.0, 0.010),),
        speed=5.0,
        altitude=25.0,
        outage_peak=0.10,
        scanners=(_sixteen_beams((0.0, 0.0, 0.15), (0.0, 0.0, 0.0), 80.0),),
        **FRESH,
    )


PRESETS = {
    "small": SimulationConfig(),
    "city": _city(),
    # the city driven eight times: over 100 million points, for the scale benchmark
    "day": _city().with_(preset="day", passes=8),
    # the city scanned at twice the line rate: twice the points (111 M) on the same trajectory,
    # tie planes and segments; what memory does with the number of points alone
    "dense": _city().with_(
        preset="dense",
        scanners=tuple(dataclasses.replace(s, line_rate=2 * s.line_rate) for s in _city().scanners),
    ),
    "spinning": _spinning(),
    "uav": _uav(),
    # the small mission whose scanners' nominal heading is 5 degrees off (a mounting entered wrong)
    "heading": SimulationConfig(preset="heading", boresight_error_deg=(0.05, 0.05, 5.0)),
    # the small mission with an INS whose heading drifts 0.03 degrees in the outage (roll and
    # pitch 0.01), as its SMRMSG shows
    "attitude": SimulationConfig(preset="attitude", outage_attitude_deg=(0.01, 0.01, 0.03)),
    # the same INS drift on a city-sized mission, which determines the heading boresight
    "city-attitude": _city().with_(preset="city-attitude", outage_attitude_deg=(0.01, 0.01, 0.03)),
    # a zigzag street (three turns of 50-60 degrees) whose scanners stamp their points 3 and
    # -2 ms off the INS's time
    "latency": SimulationConfig(
        preset="latency",
        legs=((60.0, 50.0, 0.010), (50.0, -60.0, 0.005), (60.0, 50.0, 0.0), (50.0, 0.0, 0.004)),
        scanners=tuple(
            dataclasses.replace(s, time_stamp_error=e)
            for s, e in zip(SimulationConfig().scanners, (0.003, -0.002), strict=True)
        ),
    ),
}


def preset(name: str) -> SimulationConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]
