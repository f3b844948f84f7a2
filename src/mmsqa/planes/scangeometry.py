"""Do the points fit the scanner they are said to come from? A check of the inputs against each
other, made where the planes stage reads each file (no read of its own).

A profile scanner's beam lies in its scan plane, ``x = 0`` of the scanner frame
(:mod:`mmsqa.core.georeference`). The scanner vectors recovered from the delivered points with the
given trajectory, times and calibration lie in that plane to the delivered coordinates' last
digit (a few thousandths of a degree), whatever the trajectory's own errors, because the points
were made from the same trajectory. So the angle ``alpha = atan2(r_x, hypot(r_y, r_z))`` out of
the scan plane tells:

* a **tilt**, a rotation of the scan plane: ``alpha(theta) = c0 + c1 cos(theta) + c2 sin(theta)``
  over the scan angle theta (a small rotation of the scanner frame about its y and z axes tilts
  the recovered beams so). The calibration file is not the one the points were made with;
* a **scatter** about that fit: the point times do not match the trajectory (a time offset,
  another trajectory);
* a file whose points fit **another sensor's** calibration better is in the wrong sensor group.

A **spinning multi-beam sensor** has a beam at each of several elevations out of the plane x = 0
(its x is the spin axis, :mod:`mmsqa.simulate.scanner`); each beam sweeps a cone, and the
recovered angles cluster at the beams' elevations. The first chunk of a file tells which kind it
is: ``alpha``, a turn of the cones taken off (:func:`find_beams`), has several narrow peaks
(``BEAM_WIDTH``) that hold most of it, or not; the beams are told apart while the turn stays
below half their spacing. For a
multi-beam file every point belongs to its nearest beam, and the fit is
``alpha = e_b + c1 cos(theta) + c2 sin(theta)``: one offset per beam (its elevation, which no
calibration file states) and one tilt shared by all cones; the tilt is ``hypot(c1, c2)`` and
``mean |alpha|`` is taken about the nearest beam.

Angles in degrees in what is reported; the sums are streamed over a file's chunks.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..core.georeference import SensorCalibration, scan_angle

if TYPE_CHECKING:
    from ..runtime.reading import Chunk

__all__ = ["ScanGeometry", "SCAN_PLANE_TOLERANCE", "out_of_plane", "find_beams"]

#: [deg] a tilt or scatter of the recovered beams out of the scan plane beyond this says the
#: points do not fit the scanner (healthy: 0.002-0.008 deg, the delivered coordinates' grid)
SCAN_PLANE_TOLERANCE = 0.05
SAMPLE = 10  #: every this many points of a chunk enter the sums
#: [deg] a multi-beam sensor's beams: peaks of alpha at least this far apart ...
BEAM_SPACING = 0.5
#: ... that hold most (BEAM_SHARE) of the angles within this of their centre
BEAM_WIDTH = 0.1
BEAM_SHARE = 0.7
BEAMS_FROM = 2000  #: samples the beams are found from (the first chunk's)


def out_of_plane(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle [rad] of scanner vectors (N, 3) out of the scan plane x = 0."""
    return np.arctan2(r[:, 0], np.hypot(r[:, 1], r[:, 2]))


def find_peaks(x: NDArray[np.float64], distance: int, prominence: float) -> NDArray[np.int64]:
    """The peaks of ``x`` at least ``distance`` samples apart (the higher kept) that stand out by
    ``prominence`` or more: what ``scipy.signal.find_peaks(x, distance=, prominence=)`` gives,
    its steps as it takes them (tested against it); written here because importing
    scipy.signal takes about a second in every worker process."""
    x = np.asarray(x, np.float64)  # as scipy takes it: ties sort as there
    peaks = []  # local maxima; a flat top's middle sample
    i, last = 1, x.size - 1
    while i < last:
        if x[i - 1] < x[i]:
            ahead = i + 1
            while ahead < last and x[ahead] == x[i]:
                ahead += 1
            if x[ahead] < x[i]:
                peaks.append((i + ahead - 1) // 2)
                i = ahead
        i += 1
    at = np.array(peaks, np.int64)
    keep = np.ones(at.size, bool)  # the highest first, its neighbours within distance dropped
    for j in np.argsort(x[at])[::-1]:
        if not keep[j]:
            continue
        k = j - 1
        while k >= 0 and at[j] - at[k] < distance:
            keep[k], k = False, k - 1
        k = j + 1
        while k < at.size and at[k] - at[j] < distance:
            keep[k], k = False, k + 1
    at = at[keep]
    out = []  # the prominence: above the higher of the lowest points before a higher sample
    for p in at:
        i, low_left = p, x[p]
        while i >= 0 and x[i] <= x[p]:
            low_left, i = min(low_left, x[i]), i - 1
        i, low_right = p, x[p]
        while i <= last and x[i] <= x[p]:
            low_right, i = min(low_right, x[i]), i + 1
        if x[p] - max(low_left, low_right) >= prominence:
            out.append(p)
    return np.array(out, np.int64)


def find_beams(alpha: NDArray[np.float64], theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """The elevations [rad] of a multi-beam sensor's beams in the out-of-plane angles ``alpha``
    at scan angles ``theta`` [rad]; ``[0]`` for a profile scanner (or angles that form no
    narrow peaks). A mounting other than the file's turns the cones, and every beam's angle then
    follows ``c1 cos(theta) + c2 sin(theta)``: the shift of each sector's histogram against the
    fullest one's (their cross-correlation, within half the beams' spacing) gives that sinusoid,
    which is taken off before the peaks are sought."""
    step, sectors = 0.02, 12
    edges = np.arange(-45.0, 45.0 + step / 2, step)
    deg = np.degrees(alpha)
    k = np.floor((theta + np.pi) / (2 * np.pi) * sectors).astype(np.int64) % sectors
    hist = np.array([np.histogram(deg[k == j], bins=edges)[0] for j in range(sectors)], float)
    ref = int(hist.sum(axis=1).argmax())
    # half the beams' spacing (as the fullest sector shows it) bounds a shift without aliasing
    top = find_peaks(
        hist[ref], distance=int(BEAM_SPACING / step), prominence=max(5.0, 0.02 * hist[ref].max())
    )
    spacing = float(np.median(np.diff(top))) * step if len(top) >= 2 else 2 * BEAM_SPACING
    reach = int(0.45 * spacing / step)
    lags, where, weight = [], [], []
    for j in range(sectors):
        if hist[j].sum() < 200:
            continue
        corr = np.correlate(hist[j], hist[ref], mode="full")[
            len(edges) - 2 - reach : len(edges) - 1 + reach
        ]
        lags.append(step * (int(corr.argmax()) - reach))
        where.append(-np.pi + (j + 0.5) * 2 * np.pi / sectors)
        weight.append(hist[j].sum())
    if len(lags) >= 4:
        w = np.sqrt(np.array(weight))
        a = np.column_stack([np.ones(len(where)), np.cos(where), np.sin(where)])
        c = np.linalg.lstsq(a * w[:, None], np.array(lags) * w, rcond=None)[0]
        deg = deg - (c[1] * np.cos(theta) + c[2] * np.sin(theta))
    h, _ = np.histogram(deg, bins=edges)
    peaks = find_peaks(h, distance=int(BEAM_SPACING / step), prominence=max(5.0, 0.02 * h.max()))
    if len(peaks) < 2:
        return np.zeros(1)
    centres = 0.5 * (edges[peaks] + edges[peaks + 1])
    near = np.abs(deg[:, None] - centres[None, :]).min(axis=1) < BEAM_WIDTH
    return np.radians(centres) if near.mean() >= BEAM_SHARE else np.zeros(1)


@dataclass
class ScanGeometry:
    """Streamed sums of one file's out-of-plane angles, and what they say."""

    sensor: str
    #: the beams' elevations [rad], found in the first chunk; ``[0]``: a profile scanner
    beams: NDArray[np.float64] | None = None
    #: normal equations of the fit alpha = e_beam + c1 cos(theta) + c2 sin(theta), and sum
    #: alpha^2 (sized once the beams are known)
    ata: NDArray[np.float64] = field(default_factory=lambda: np.zeros((3, 3)))
    atb: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    bb: float = 0.0
    n: int = 0
    own: float = 0.0  #: sum of |alpha - its beam| [rad]
    #: sum of |alpha - its beam| [rad] under each other sensor's calibration
    others: dict[str, float] = field(default_factory=dict)
    #: every sensor's nominal calibration, for :meth:`take` (:meth:`add` is handed it)
    calibration: Mapping[str, SensorCalibration] = field(default_factory=dict, repr=False)

    @property
    def multi_beam(self) -> bool:
        return self.beams is not None and len(self.beams) > 1

    def _beam_of(self, alpha: NDArray[np.float64]) -> NDArray[np.int64]:
        assert self.beams is not None
        if len(self.beams) == 1:
            return np.zeros(len(alpha), np.int64)
        mid = 0.5 * (self.beams[1:] + self.beams[:-1])
        return np.searchsorted(mid, alpha).astype(np.int64)

    def add(
        self,
        r: NDArray[np.float64],
        calibration: Mapping[str, SensorCalibration],
        sampled: bool = False,
    ) -> None:
        """Add a chunk's scanner vectors (recovered with this file's sensor's calibration);
        ``sampled``: ``r`` are those of every ``SAMPLE``-th point of the chunk already."""
        r = r if sampled else r[::SAMPLE]
        if not len(r):
            return
        alpha, theta = out_of_plane(r), scan_angle(r)
        if self.beams is None:
            if len(r) < BEAMS_FROM and self.n == 0:
                self.beams = np.zeros(1)  # too few to tell: a profile scanner's model
            else:
                self.beams = find_beams(alpha, theta)
            k = len(self.beams) + 2
            self.ata, self.atb = np.zeros((k, k)), np.zeros(k)
        beam = self._beam_of(alpha)
        a = np.zeros((len(r), len(self.beams) + 2))
        a[np.arange(len(r)), beam] = 1.0
        a[:, -2], a[:, -1] = np.cos(theta), np.sin(theta)
        self.ata += a.T @ a
        self.atb += a.T @ alpha
        self.bb += float(alpha @ alpha)
        self.own += float(np.abs(alpha - self.beams[beam]).sum())
        self.n += len(r)
        own = calibration[self.sensor]
        body = r @ own.matrix.T + own.lever_arm  # the body-frame vectors, as this sensor's
        for name, cal in calibration.items():
            if name != self.sensor:
                other = out_of_plane((body - cal.lever_arm) @ cal.matrix)
                self.others[name] = self.others.get(name, 0.0) + float(
                    np.abs(other - self.beams[self._beam_of(other)]).sum()
                )

    def take(self, chunk: Chunk) -> None:
        """The read engine's consumer (:mod:`mmsqa.runtime.reading`): every ``SAMPLE``-th
        point of the chunk, its vector worked out for it alone where the chunk has none."""
        self.add(chunk.batch.scanner_at(slice(None, None, SAMPLE)), self.calibration, sampled=True)

    def _fit(self) -> tuple[NDArray[np.float64], float]:
        k = len(self.atb)
        if self.n < k:
            return np.full(k, np.nan), float("nan")
        c = np.asarray(np.linalg.lstsq(self.ata, self.atb, rcond=None)[0], dtype=np.float64)
        rss = max(float(self.bb - 2 * c @ self.atb + c @ self.ata @ c), 0.0)
        return c, float(np.sqrt(rss / max(self.n - k, 1)))

    @property
    def tilt_deg(self) -> float:
        """How far the scan plane is turned [deg]: the fit's offset and its cos/sin terms (a
        multi-beam sensor: the cos/sin terms alone, its beams' elevations being unknown)."""
        c, _ = self._fit()
        turn = np.hypot(c[-2], c[-1])
        return float(np.degrees(turn if self.multi_beam else np.hypot(abs(c[0]), turn)))

    @property
    def scatter_deg(self) -> float:
        """RMS of the out-of-plane angles about the fit [deg]."""
        return float(np.degrees(self._fit()[1]))

    @property
    def mean_abs_deg(self) -> float:
        """Mean |alpha| [deg] under this file's sensor's calibration."""
        return float(np.degrees(self.own / self.n)) if self.n else float("nan")

    def others_mean_abs_deg(self) -> dict[str, float]:
        """Mean |alpha| [deg] under every other sensor's calibration."""
        return (
            {name: float(np.degrees(v / self.n)) for name, v in self.others.items()}
            if self.n
            else {}
        )

    def summary(self) -> dict[str, object]:
        return {
            "sensor": self.sensor,
            "points_sampled": self.n,
            "beams": 0 if self.beams is None else len(self.beams),
            "tilt_deg": self.tilt_deg,
            "scatter_deg": self.scatter_deg,
            "mean_abs_deg": self.mean_abs_deg,
            "other_sensors_mean_abs_deg": self.others_mean_abs_deg(),
        }
