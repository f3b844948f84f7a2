"""The simulated urban scene and ray casting against it.

All geometry is in the simulator's local ENU frame [m]. Planar surfaces are rectangles (ground,
curbs, sidewalks, facades, recesses, side walls, canopies, low platforms); clutter is not planar:
vertical cylinders (poles, trunks), tree crowns (spheres that scatter the beam inside their
volume) and parked cars (ellipsoids, some present in only some passes). Targets are discs of high
reflectivity painted on a host rectangle.

Every primitive has a surface id; the table of surfaces (:meth:`Scene.surface_table`) tells what
each id is, so tests can check tie planes against the truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..compiled.raycast import nearest_rect_hits

__all__ = ["Scene", "RayHits", "PLANAR_KINDS", "CLUTTER_KINDS"]

PLANAR_KINDS = (
    "road",
    "curb",
    "sidewalk",
    "plaza",
    "courtyard",
    "facade",
    "recess",
    "side_wall",
    "canopy",
    "platform_top",
    "platform_front",
    "roof",
)
CLUTTER_KINDS = ("pole", "trunk", "crown", "car")


@dataclass
class _Rects:
    centre: list = field(default_factory=list)
    u: list = field(default_factory=list)
    v: list = field(default_factory=list)
    half: list = field(default_factory=list)
    ids: list = field(default_factory=list)
    refl: list = field(default_factory=list)


@dataclass(frozen=True)
class RayHits:
    """Result of :meth:`Scene.cast` for N rays."""

    range: NDArray[np.float64]  #: (N,) distance to the hit [m]; inf where nothing was hit
    surface_id: NDArray[np.int32]  #: (N,) id of the primitive hit; -1 for none
    reflectivity: NDArray[np.float64]  #: (N,) surface reflectivity [0..1]
    target_id: NDArray[np.int32]  #: (N,) index of the target disc hit; -1 for none


class Scene:
    """A scene being built (``add_*``) and then frozen for casting (:meth:`freeze`)."""

    def __init__(self) -> None:
        self._rects = _Rects()
        self._cyl: list[tuple] = []  # (cx, cy, z0, z1, radius, id, refl)
        self._sph: list[tuple] = []  # (cx, cy, cz, radius, id, refl)
        self._ell: list[tuple] = []  # (cx, cy, cz, ax, ay, az, yaw, id, refl, passes)
        self._targets: list[tuple] = []  # (centre(3), radius, host id)
        self.kinds: dict[int, str] = {}
        self._next = 1

    # --- building ----------------------------------------------------------------------------

    def _new_id(self, kind: str) -> int:
        sid = self._next
        self._next += 1
        self.kinds[sid] = kind
        return sid

    def add_rect(
        self,
        centre: ArrayLike,
        u: ArrayLike,
        v: ArrayLike,
        half_u: float,
        half_v: float,
        kind: str,
        refl: float,
    ) -> int:
        """A rectangle spanned by orthonormal ``u``, ``v`` with half-sizes [m]; returns its id."""
        uu = np.asarray(u, float)
        uu = uu / np.linalg.norm(uu)
        vv = np.asarray(v, float)
        vv = vv - uu * (uu @ vv)
        vv /= np.linalg.norm(vv)
        sid = self._new_id(kind)
        r = self._rects
        r.centre.append(np.asarray(centre, float))
        r.u.append(uu)
        r.v.append(vv)
        r.half.append((half_u, half_v))
        r.ids.append(sid)
        r.refl.append(refl)
        return sid

    def add_cylinder(
        self, cx: float, cy: float, z0: float, z1: float, radius: float, kind: str, refl: float
    ) -> int:
        sid = self._new_id(kind)
        self._cyl.append((cx, cy, z0, z1, radius, sid, refl))
        return sid

    def add_crown(self, centre: ArrayLike, radius: float, refl: float) -> int:
        sid = self._new_id("crown")
        self._sph.append((*np.asarray(centre, float), radius, sid, refl))
        return sid

    def add_car(
        self, centre: ArrayLike, axes: ArrayLike, yaw: float, refl: float, passes: set[int]
    ) -> int:
        sid = self._new_id("car")
        self._ell.append(
            (
                *np.asarray(centre, float),
                *np.asarray(axes, float),
                yaw,
                sid,
                refl,
                frozenset(passes),
            )
        )
        return sid

    def add_target(
        self, centre: ArrayLike, radius: float, host: int, square: float | None = None
    ) -> int:
        """A white disc of ``radius`` [m] centred at ``centre`` on the host rectangle ``host``, or
        with ``square`` a square of half side ``radius`` turned by ``square`` [rad] from the host
        rectangle's first axis."""
        self._targets.append((np.asarray(centre, float), radius, host, square))
        return len(self._targets) - 1

    def freeze(self) -> Scene:
        r = self._rects
        self.rc = np.array(r.centre)
        self.ru = np.array(r.u)
        self.rv = np.array(r.v)
        self.rn = np.cross(self.ru, self.rv)
        self.rhalf = np.array(r.half)
        self.rid = np.array(r.ids, dtype=np.int32)
        self.rrefl = np.array(r.refl)
        self.rrad = np.hypot(self.rhalf[:, 0], self.rhalf[:, 1])
        self.cyl = np.array(self._cyl, dtype=float).reshape(-1, 7)
        self.sph = np.array(self._sph, dtype=float).reshape(-1, 6)
        self.ell = self._ell
        tc = [t[0] for t in self._targets]
        self.tc = np.array(tc).reshape(-1, 3)
        self.trad = np.array([t[1] for t in self._targets])
        self.thost = np.array([t[2] for t in self._targets], dtype=np.int32)
        #: per target: None for a disc, else the square's in-plane axes (2, 3)
        self.taxes: list[NDArray[np.float64] | None] = []
        for _, _, host, turn in self._targets:
            if turn is None:
                self.taxes.append(None)
                continue
            j = int(np.flatnonzero(self.rid == host)[0])
            u, v = self.ru[j], self.rv[j]
            self.taxes.append(
                np.array(
                    [np.cos(turn) * u + np.sin(turn) * v, -np.sin(turn) * u + np.cos(turn) * v]
                )
            )
        return self

    @property
    def targets(self) -> list[tuple]:
        return self._targets

    def surface_table(self) -> list[dict]:
        """One row per surface id: kind, and for rectangles centre, normal and half-sizes."""
        rows = []
        for k, sid in enumerate(self.rid):
            rows.append(
                {
                    "id": int(sid),
                    "kind": self.kinds[int(sid)],
                    "cx": self.rc[k, 0],
                    "cy": self.rc[k, 1],
                    "cz": self.rc[k, 2],
                    "nx": self.rn[k, 0],
                    "ny": self.rn[k, 1],
                    "nz": self.rn[k, 2],
                    "half_u": self.rhalf[k, 0],
                    "half_v": self.rhalf[k, 1],
                }
            )
        planar = set(int(i) for i in self.rid)
        for sid, kind in self.kinds.items():
            if sid not in planar:
                rows.append({"id": sid, "kind": kind})
        return rows

    # --- casting -----------------------------------------------------------------------------

    def ground_height(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Height of the highest ground-like rectangle under (x, y) [m]; NaN where there is none."""
        o = np.column_stack([x, y, np.full_like(x, 1000.0)])
        d = np.tile([0.0, 0.0, -1.0], (len(x), 1))
        ground = np.isin([self.kinds[int(i)] for i in self.rid], ["road", "sidewalk", "plaza"])
        t, _, _ = self._cast_rects(o, d, np.flatnonzero(ground), 2000.0)
        return np.where(np.isfinite(t), 1000.0 - t, np.nan)

    def _cast_rects(
        self,
        o: NDArray[np.float64],
        d: NDArray[np.float64],
        idx: NDArray[np.int64],
        max_range: float,
    ) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.float64]]:
        n = len(o)
        best = np.full(n, np.inf)
        bid = np.full(n, -1, dtype=np.int32)
        brefl = np.zeros(n)
        if len(idx) == 0:
            return best, bid, brefl

        c, nrm, u, v = self.rc[idx], self.rn[idx], self.ru[idx], self.rv[idx]
        # the (N, R) products by BLAS, as before; the distances, the tests and the nearest hit
        # in one compiled pass (the same operations: the same hits to the bit)
        best, k = nearest_rect_hits(
            d @ nrm.T,
            o @ nrm.T,
            o @ u.T,
            o @ v.T,
            d @ u.T,
            d @ v.T,
            (c * nrm).sum(1),
            (c * u).sum(1),
            (c * v).sum(1),
            np.ascontiguousarray(self.rhalf[idx, 0]),
            np.ascontiguousarray(self.rhalf[idx, 1]),
            float(max_range),
        )
        hit = np.isfinite(best)
        bid = np.where(hit, self.rid[idx][k], -1).astype(np.int32)
        brefl = np.where(hit, self.rrefl[idx][k], 0.0)
        return best, bid, brefl

    def cast(
        self,
        o: NDArray[np.float64],
        d: NDArray[np.float64],
        max_range: float,
        pass_no: int,
        rng: np.random.Generator,
    ) -> RayHits:
        """Cast rays from origins ``o`` (N, 3) along unit directions ``d`` (N, 3)."""
        n = len(o)
        centre = o.mean(axis=0)
        reach = max_range + np.linalg.norm(o - centre, axis=1).max()
        near = np.linalg.norm(self.rc - centre, axis=1) - self.rrad < reach
        best, bid, brefl = self._cast_rects(o, d, np.flatnonzero(near), max_range)
        tid = np.full(n, -1, dtype=np.int32)

        def take(
            t_new: NDArray[np.float64],
            sid: NDArray[np.int64] | int,
            refl: NDArray[np.float64] | float,
        ) -> None:
            nonlocal best, bid, brefl
            better = t_new < best
            best = np.where(better, t_new, best)
            bid = np.where(better, sid, bid).astype(np.int32)
            brefl = np.where(better, refl, brefl)

        for cx, cy, z0, z1, rad, sid, refl in self.cyl:
            if np.hypot(cx - centre[0], cy - centre[1]) > reach:
                continue
            ox, oy = o[:, 0] - cx, o[:, 1] - cy
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = 2 * (ox * d[:, 0] + oy * d[:, 1])
            cc = ox**2 + oy**2 - rad**2
            disc = b * b - 4 * a * cc
            with np.errstate(invalid="ignore", divide="ignore"):
                t = (-b - np.sqrt(disc)) / (2 * a)
            z = o[:, 2] + t * d[:, 2]
            t = np.where((disc > 0) & (t > 0.05) & (z >= z0) & (z <= z1), t, np.inf)
            take(t, int(sid), refl)

        for cx, cy, cz, rad, sid, refl in self.sph:
            if np.linalg.norm([cx - centre[0], cy - centre[1], cz - centre[2]]) > reach + rad:
                continue
            oc = o - [cx, cy, cz]
            b = (oc * d).sum(1)
            cc = (oc * oc).sum(1) - rad**2
            disc = b * b - cc
            sq = np.sqrt(np.maximum(disc, 0.0))
            t0, t1 = -b - sq, -b + sq
            # foliage: the beam stops somewhere inside the crown, or passes through it
            depth = rng.exponential(0.6, n)
            t = t0 + depth
            stop = (disc > 0) & (t0 > 0.05) & (t < t1) & (rng.random(n) < 0.85)
            take(np.where(stop, t, np.inf), int(sid), refl)

        for cx, cy, cz, ax, ay, az, yaw, sid, refl, passes in self.ell:
            if pass_no not in passes:
                continue
            if np.linalg.norm([cx - centre[0], cy - centre[1]]) > reach + ax:
                continue
            cy_, sy_ = np.cos(yaw), np.sin(yaw)
            rot = np.array([[cy_, sy_, 0.0], [-sy_, cy_, 0.0], [0.0, 0.0, 1.0]])
            axes = np.array([ax, ay, az])
            oo = ((o - [cx, cy, cz]) @ rot.T) / axes
            dd = (d @ rot.T) / axes
            a = (dd * dd).sum(1)
            b = (oo * dd).sum(1)
            cc = (oo * oo).sum(1) - 1.0
            disc = b * b - a * cc
            t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
            take(np.where((disc > 0) & (t > 0.05), t, np.inf), int(sid), refl)

        # targets: discs on their host rectangle, recognised by reflectivity
        if len(self.tc):
            hit_pts = o + np.where(np.isfinite(best), best, 0.0)[:, None] * d
            for k in range(len(self.tc)):
                on_host = bid == self.thost[k]
                if not on_host.any():
                    continue
                rel = hit_pts[on_host] - self.tc[k]
                sq_axes = self.taxes[k]
                if sq_axes is None:
                    within = np.linalg.norm(rel, axis=1) <= self.trad[k]
                else:
                    within = np.abs(rel @ sq_axes.T).max(axis=1) <= self.trad[k]
                inside = np.flatnonzero(on_host)[within]
                brefl[inside] = 0.95
                tid[inside] = k
        return RayHits(best, bid, brefl, tid)
