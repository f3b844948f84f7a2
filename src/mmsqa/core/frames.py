"""The project's local Cartesian frame and every CRS transform (all through pyproj).

Frames
------
* **ECEF**: the geocentric Cartesian frame of the project datum (the datum of the point clouds'
  CRS), metres.
* **Local frame** (``m`` in the paper): ECEF rotated to east-north-up at the project centre and with
  the centre subtracted. x east, y north, z up [m]. float64 keeps well below a micrometre here.
* **Point CRS**: the projected (or geographic) CRS of the LAS files and the control, with heights
  taken as ellipsoidal heights on the same datum unless the CRS has a vertical component.
  Horizontal and vertical units are honoured (``z_to_metre`` converts stored heights).

Geodetic latitude/longitude are radians in the API and degrees only at the pyproj boundary.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pyproj
from numpy.typing import ArrayLike, NDArray

from ..compiled.polynomial import cubic_local
from ..errors import CrsError
from .rotation import ecef_from_enu, ecef_from_ned

__all__ = [
    "PointCrs",
    "LocalFrame",
    "crs_from_user",
    "geocentric_of",
    "geodetic_to_ecef",
    "ecef_to_geodetic",
]


def crs_from_user(text: str, source: str = "config") -> pyproj.CRS:
    """Parse a CRS given as ``EPSG:25832``, WKT, PROJ string or a name; clear error otherwise."""
    try:
        return pyproj.CRS.from_user_input(text)
    except pyproj.exceptions.CRSError as exc:
        raise CrsError(
            source, f"cannot understand the CRS {text!r} ({exc})", "Give it as EPSG:<code> or WKT"
        ) from None


def geodetic_of(crs: pyproj.CRS) -> pyproj.CRS:
    """The geographic CRS of ``crs``'s datum; an error for a CRS without one (an engineering
    CRS, a vertical CRS alone)."""
    geodetic = crs.geodetic_crs
    if geodetic is None:
        raise CrsError(
            None,
            f"the CRS {crs.name!r} has no geodetic datum",
            "Give a projected or geographic CRS (EPSG:<code>)",
        )
    return geodetic


def geocentric_of(crs: pyproj.CRS) -> pyproj.CRS:
    """The geocentric (ECEF) CRS on the datum (or datum ensemble) of ``crs``.

    Transforms between ``crs`` and this CRS are pure conversions, no datum shift.
    """
    geodetic = geodetic_of(crs).to_json_dict()
    key = "datum_ensemble" if "datum_ensemble" in geodetic else "datum"
    cs = pyproj.CRS.from_epsg(4978).to_json_dict()["coordinate_system"]
    return pyproj.CRS.from_json_dict(
        {
            "type": "GeodeticCRS",
            "name": f"ECEF ({geodetic_of(crs).name})",
            key: geodetic[key],
            "coordinate_system": cs,
        }
    )


def _unit_factor(crs: pyproj.CRS) -> float:
    factors = [ax.unit_conversion_factor for ax in crs.axis_info if ax.unit_conversion_factor]
    return float(factors[0]) if factors else 1.0


#: largest error [m] the fitted CRS -> local transform may have before pyproj is used for all points
FIT_TOLERANCE = 1e-7


def _cubic_design(u: NDArray, v: NDArray, w: NDArray) -> NDArray[np.float64]:
    """Monomials u^a v^b (a + b <= 3), each times 1 and w, as rows: (20, N) (the anchors' design;
    :func:`mmsqa.compiled.polynomial.cubic_local` evaluates the fit at the points)."""
    d = np.empty((20, u.size))
    d[0] = 1.0
    d[1], d[2] = u, v
    np.multiply(u, u, out=d[3])
    np.multiply(u, v, out=d[4])
    np.multiply(v, v, out=d[5])
    np.multiply(d[3], u, out=d[6])
    np.multiply(d[3], v, out=d[7])
    np.multiply(d[5], u, out=d[8])
    np.multiply(d[5], v, out=d[9])
    np.multiply(d[:10], w, out=d[10:])
    return d


@dataclass(frozen=True)
class PointCrs:
    """The CRS of point coordinates, with how to read their heights.

    ``crs`` is 2-D (projected or geographic: heights are ellipsoidal on its datum) or 3-D / compound
    (pyproj handles the vertical part; a geoid model must then be available to PROJ).
    """

    #: the horizontal (or full 3-D) CRS
    crs: pyproj.CRS
    #: factor that turns stored heights into metres (0.3048 for international feet)
    z_to_metre: float = 1.0
    #: where the CRS came from, for messages (a file name or "config")
    source: str = field(default="config", compare=False)

    @classmethod
    def from_crs(
        cls, crs: pyproj.CRS, z_to_metre: float | None = None, source: str = "config"
    ) -> PointCrs:
        """Build from a pyproj CRS; a 2-D CRS's heights default to its horizontal unit."""
        if crs.is_geocentric:
            raise CrsError(source, "a geocentric CRS is not a point-cloud CRS mmsqa supports")
        if z_to_metre is None:
            z_to_metre = (
                _unit_factor(crs) if (crs.is_projected and len(crs.axis_info) == 2) else 1.0
            )
        return cls(crs, float(z_to_metre), source)

    @property
    def has_vertical(self) -> bool:
        return self.crs.is_compound or len(self.crs.axis_info) == 3

    @cached_property
    def geodetic(self) -> pyproj.CRS:
        """3-D geographic CRS (lat, lon, ellipsoidal height) of the same datum."""
        return geodetic_of(self.crs).to_3d()

    @cached_property
    def geocentric(self) -> pyproj.CRS:
        """Geocentric CRS of the same datum: the ECEF of this project."""
        return geocentric_of(self.crs)

    @cached_property
    def _forward(self) -> pyproj.Transformer:
        src = self.crs if self.has_vertical else self.crs.to_3d()
        return self._transformer(src, self.geocentric)

    @cached_property
    def _backward(self) -> pyproj.Transformer:
        dst = self.crs if self.has_vertical else self.crs.to_3d()
        return self._transformer(self.geocentric, dst)

    def transformers(self) -> tuple[pyproj.Transformer, pyproj.Transformer]:
        """To ECEF and back, built now (once: each is kept)."""
        return self._forward, self._backward

    def _transformer(self, src: pyproj.CRS, dst: pyproj.CRS) -> pyproj.Transformer:
        try:
            return pyproj.Transformer.from_crs(src, dst, always_xy=True, allow_ballpark=False)
        except pyproj.exceptions.ProjError as exc:
            raise CrsError(
                self.source,
                f"PROJ has no transformation from {src.name} to {dst.name} ({exc})",
                "If the CRS has a vertical datum, install its geoid grid (projsync), or give the "
                "horizontal CRS with ellipsoidal heights",
            ) from None

    def to_ecef(self, x: ArrayLike, y: ArrayLike, z: ArrayLike) -> NDArray[np.float64]:
        """Point-CRS coordinates (stored units) -> ECEF (N, 3) [m]."""
        z = np.asarray(z, dtype=np.float64) * self.z_to_metre if self.z_to_metre != 1.0 else z
        out = np.column_stack(self._forward.transform(x, y, z))
        if not np.isfinite(out).all():
            raise CrsError(
                self.source,
                f"{int((~np.isfinite(out).all(axis=1)).sum())} of {len(out)} points could not be "
                f"transformed from {self.crs.name} to ECEF",
                "Check that the CRS is right for these coordinates and that PROJ has the grids it needs",
            )
        return out

    def from_ecef(self, ecef: ArrayLike) -> NDArray[np.float64]:
        """ECEF (N, 3) [m] -> point-CRS coordinates (N, 3) in stored units."""
        ecef = np.asarray(ecef, dtype=np.float64)
        out = np.column_stack(self._backward.transform(ecef[:, 0], ecef[:, 1], ecef[:, 2]))
        if self.z_to_metre != 1.0:
            out[:, 2] /= self.z_to_metre
        return out

    def to_local(
        self,
        frame: LocalFrame,
        x: ArrayLike,
        y: ArrayLike,
        z: ArrayLike,
        out: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Point-CRS coordinates -> local frame (N, 3) [m], fast and exact to ``FIT_TOLERANCE``;
        into ``out`` (N, 3) where given.

        The transform is smooth, and exactly linear in the height for a fixed horizontal
        position; over the extent of one chunk of points it is a cubic polynomial in the
        horizontal coordinates (times 1 and h) to far below a micrometre. The polynomial is fitted
        to exact pyproj results at anchor points over the chunk's bounding box and checked against
        pyproj at sample points of the chunk; if the check fails, or the chunk is small, every
        point goes through pyproj. The polynomial is evaluated point by point, compiled
        (:mod:`mmsqa.compiled.polynomial`).
        """

        x, y, z = (np.asarray(a, dtype=np.float64) for a in (x, y, z))
        out = np.empty((x.size, 3)) if out is None else out
        exact = lambda a, b, c: frame.from_ecef(self.to_ecef(a, b, c))  # noqa: E731
        if x.size < 5000:
            out[:] = exact(x, y, z)
            return out
        lo = np.array([x.min(), y.min(), z.min()])
        hi = np.array([x.max(), y.max(), z.max()])
        centre, half = 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 1.0)
        g = np.linspace(-1.0, 1.0, 7)
        au, av, aw = (a.ravel() for a in np.meshgrid(g, g, [-1.0, 1.0], indexing="ij"))
        anchors = centre + np.column_stack([au, av, aw]) * half
        coef, *_ = np.linalg.lstsq(_cubic_design(au, av, aw).T, exact(*anchors.T), rcond=None)
        pick = np.linspace(0, x.size - 1, 64).astype(np.int64)
        xp, yp, zp = x[pick], y[pick], z[pick]
        fitted = np.empty((pick.size, 3))
        cubic_local(xp, yp, zp, centre, half, coef, fitted)
        if np.abs(fitted - exact(xp, yp, zp)).max() > FIT_TOLERANCE:
            out[:] = exact(x, y, z)
            return out
        cubic_local(x, y, z, centre, half, coef, out)
        return out

    def describe(self) -> str:
        unit = self.crs.axis_info[0].unit_name if self.crs.axis_info else "?"
        heights = "vertical CRS" if self.has_vertical else "ellipsoidal heights"
        code = self.crs.to_epsg()
        name = f"EPSG:{code} " if code else ""
        return f"{name}{self.crs.name} ({unit}; {heights}, z x {self.z_to_metre:g} = m)"


@dataclass(frozen=True)
class LocalFrame:
    """East-north-up Cartesian frame at the project centre (the frame every computation uses)."""

    #: the datum's geocentric CRS (ECEF)
    geocentric: pyproj.CRS
    #: geodetic latitude, longitude of the centre [rad], and its ellipsoidal height [m]
    origin_lat: float
    origin_lon: float
    origin_height: float
    #: (3,) ECEF of the centre [m]
    origin_ecef: NDArray[np.float64]
    #: (3, 3) R_local_ecef: rows are east, north, up at the centre
    rotation: NDArray[np.float64]

    @classmethod
    def at(cls, geodetic: pyproj.CRS, lat: float, lon: float, height: float) -> LocalFrame:
        """Frame at geodetic ``lat``, ``lon`` [rad] and ``height`` [m] of the datum of ``geodetic``."""
        geocentric = geocentric_of(geodetic)
        origin = geodetic_to_ecef(geodetic, geocentric, [lat], [lon], [height])[0]
        rotation = ecef_from_enu(lat, lon).T.copy()
        return cls(geocentric, float(lat), float(lon), float(height), origin, rotation)

    def from_ecef(self, ecef: ArrayLike) -> NDArray[np.float64]:
        """ECEF (N, 3) -> local (N, 3) [m]."""
        return (np.asarray(ecef, dtype=np.float64) - self.origin_ecef) @ self.rotation.T

    def to_ecef(self, local: ArrayLike) -> NDArray[np.float64]:
        """Local (N, 3) -> ECEF (N, 3) [m]."""
        return np.asarray(local, dtype=np.float64) @ self.rotation + self.origin_ecef

    def local_from_ned(self, lat: ArrayLike, lon: ArrayLike) -> NDArray[np.float64]:
        """``R_local_ned`` (N, 3, 3) at geodetic ``lat``, ``lon`` [rad]."""
        return self.rotation @ ecef_from_ned(lat, lon)

    def describe(self) -> str:
        return (
            f"ENU at lat {np.degrees(self.origin_lat):.7f} deg, lon {np.degrees(self.origin_lon):.7f}"
            f" deg, h {self.origin_height:.3f} m"
        )


_TRANSFORMERS: dict[tuple[str, str], pyproj.Transformer] = {}


def _cached_transformer(src: pyproj.CRS, dst: pyproj.CRS) -> pyproj.Transformer:
    key = (src.to_wkt(), dst.to_wkt())
    if key not in _TRANSFORMERS:
        _TRANSFORMERS[key] = pyproj.Transformer.from_crs(src, dst, always_xy=True)
    return _TRANSFORMERS[key]


def geodetic_to_ecef(
    geodetic: pyproj.CRS, geocentric: pyproj.CRS, lat: ArrayLike, lon: ArrayLike, h: ArrayLike
) -> NDArray[np.float64]:
    """Geodetic lat, lon [rad], ellipsoidal h [m] -> ECEF (N, 3) [m] (a pure conversion)."""
    t = _cached_transformer(geodetic, geocentric)
    return np.column_stack(t.transform(np.degrees(lon), np.degrees(lat), h))


def ecef_to_geodetic(
    geocentric: pyproj.CRS, geodetic: pyproj.CRS, ecef: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """ECEF (N, 3) [m] -> geodetic lat, lon [rad], ellipsoidal h [m]."""
    ecef = np.asarray(ecef, dtype=np.float64)
    t = _cached_transformer(geocentric, geodetic)
    lon, lat, h = t.transform(ecef[:, 0], ecef[:, 1], ecef[:, 2])
    return np.radians(lat), np.radians(lon), np.asarray(h)
