"""An urban corridor: streets made of straight legs meeting at junctions, lined with buildings,
and the centreline the vehicle follows.

Street cross-section (per leg, v to the left of the driving direction of the leg, metres):
two lanes of ``LANE`` with a cross slope falling towards the curbs, curbs of ``CURB`` height,
sidewalks rising gently towards the buildings, facades at ``LANE + SIDEWALK`` plus a setback.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .presets import SimulationConfig
from .scene import Scene

#: a surface's height z(u, v) [m] over a leg's coordinates
Surface = Callable[[float, float], float]

__all__ = ["Corridor", "Leg", "build_corridor", "LANE", "SIDEWALK"]

LANE = 3.5  #: lane width, centreline to curb [m]
SIDEWALK = 3.0
CURB = 0.15
CROSS_SLOPE = 0.025  #: road surface falls towards the curb
SIDEWALK_SLOPE = 0.015  #: sidewalk rises towards the buildings
JUNCTION = LANE + SIDEWALK + 2.5  #: half size of a junction square
PLAZA = 30.0  #: half size of the squares at both ends (where the vehicle turns)
TARGET_RADIUS = (
    0.3  #: radius of the white target discs (60 cm, a common size for mobile mapping) [m]
)

REFL = {
    "road": 0.12,
    "curb": 0.3,
    "sidewalk": 0.3,
    "plaza": 0.2,
    "courtyard": 0.25,
    "facade": 0.45,
    "recess": 0.4,
    "side_wall": 0.45,
    "canopy": 0.35,
    "platform_top": 0.3,
    "platform_front": 0.35,
    "roof": 0.2,
    "pole": 0.5,
    "trunk": 0.3,
    "crown": 0.55,
    "car": 0.6,
}


@dataclass(frozen=True)
class Leg:
    """A straight street; its frame: origin at the start of the centreline on the road surface."""

    origin: NDArray[np.float64]  #: (3,) [m]
    direction: NDArray[np.float64]  #: (2,) unit, along the leg
    length: float
    grade: float

    @property
    def left(self) -> NDArray[np.float64]:
        return np.array([-self.direction[1], self.direction[0]])

    def point(self, u: ArrayLike, v: ArrayLike, dz: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Leg coordinates (along u, left v, height dz above the centreline grade line) -> ENU."""
        u, v = np.asarray(u, float), np.asarray(v, float)
        xy = (
            self.origin[:2] + np.multiply.outer(u, self.direction) + np.multiply.outer(v, self.left)
        )
        z = self.origin[2] + self.grade * u + dz
        return np.concatenate([xy, np.asarray(z)[..., None] * np.ones(xy.shape[:-1] + (1,))], -1)


@dataclass
class Corridor:
    scene: Scene
    legs: list[Leg]
    #: (M, 2) corner points of the centreline polyline, ends included
    centreline: NDArray[np.float64]
    #: control candidates: (kind, surface id, local point (3,), target index or -1)
    control: list[tuple[str, int, NDArray[np.float64], int]]


def _legs(cfg: SimulationConfig) -> list[Leg]:
    legs = []
    origin = np.array([0.0, 0.0, 0.0])
    az = 0.0  # direction angle from east, counter-clockwise [rad]
    for length, turn, grade in cfg.legs:
        d = np.array([np.cos(az), np.sin(az)])
        legs.append(Leg(origin.copy(), d, length, grade))
        end = origin[:2] + d * length
        origin = np.array([end[0], end[1], origin[2] + grade * length])
        az += np.radians(turn)
    # centre the corridor on the origin of the simulator's frame
    pts = np.array([leg.origin[:2] for leg in legs] + [origin[:2]])
    shift = 0.5 * (pts.min(0) + pts.max(0))
    return [
        Leg(leg.origin - [shift[0], shift[1], 0.0], leg.direction, leg.length, leg.grade)
        for leg in legs
    ]


def _tilted_rect(
    scene: Scene, leg: Leg, u0: float, u1: float, v0: float, v1: float, z_at: Surface, kind: str
) -> int:
    """A rectangle on the plane z = z_at(u, v) (affine) over leg coordinates [u0,u1] x [v0,v1]."""
    uc, vc = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    c = leg.point(uc, vc, 0.0)
    c[2] = z_at(uc, vc)
    du = leg.point(uc + 1, vc) - leg.point(uc, vc)
    du[2] = z_at(uc + 1, vc) - z_at(uc, vc)
    dv = leg.point(uc, vc + 1) - leg.point(uc, vc)
    dv[2] = z_at(uc, vc + 1) - z_at(uc, vc)
    return scene.add_rect(
        c,
        du,
        dv,
        float(0.5 * (u1 - u0) * np.linalg.norm(du)),
        float(0.5 * abs(v1 - v0) * np.linalg.norm(dv)),
        kind,
        REFL[kind],
    )


def _vertical_rect(
    scene: Scene,
    leg: Leg,
    p0: tuple[float, float],
    p1: tuple[float, float],
    z0: float,
    z1: float,
    kind: str,
) -> int:
    """A vertical rectangle from leg point p0=(u, v) to p1=(u, v), heights z0..z1 (absolute)."""
    a, b = leg.point(*p0), leg.point(*p1)
    c = 0.5 * (a + b)
    c[2] = 0.5 * (z0 + z1)
    horiz = b - a
    horiz[2] = 0.0
    return scene.add_rect(
        c,
        horiz,
        [0.0, 0.0, 1.0],
        float(0.5 * np.linalg.norm(horiz)),
        0.5 * (z1 - z0),
        kind,
        REFL[kind],
    )


def _street(scene: Scene, leg: Leg, u0: float, u1: float) -> dict[str, list[int]]:
    """Lanes, curbs and sidewalks of one leg between u0 and u1."""
    ids: dict[str, list[int]] = {"road": [], "sidewalk": []}
    z0, g = leg.origin[2], leg.grade
    for side in (1.0, -1.0):

        def road(u: float, v: float, s: float = side) -> float:
            return z0 + g * u - CROSS_SLOPE * s * v

        def walk(u: float, v: float, s: float = side) -> float:
            return z0 + g * u - CROSS_SLOPE * LANE + CURB + SIDEWALK_SLOPE * (s * v - LANE)

        ids["road"].append(_tilted_rect(scene, leg, u0, u1, 0.0, side * LANE, road, "road"))
        w_out = side * (LANE + SIDEWALK + 2.0)
        ids["sidewalk"].append(
            _tilted_rect(scene, leg, u0, u1, side * LANE, w_out, walk, "sidewalk")
        )
        # the curb face, approximated vertical over the mean grade of the leg section
        um = 0.5 * (u0 + u1)
        ze = road(um, side * LANE)
        _vertical_rect(
            scene,
            leg,
            (u0, side * LANE),
            (u1, side * LANE),
            ze - 0.5 * g * (u1 - u0),
            ze + CURB + 0.5 * g * (u1 - u0),
            "curb",
        )
    return ids


def _level(z: float) -> Surface:
    """z(u, v) of a level surface at height ``z``."""
    return lambda u, v: z


def _sidewalk_height(leg: Leg, u: float, v_abs: float) -> float:
    return (
        leg.origin[2] + leg.grade * u - CROSS_SLOPE * LANE + CURB + SIDEWALK_SLOPE * (v_abs - LANE)
    )


def _buildings(
    scene: Scene,
    leg: Leg,
    u_begin: float,
    u_end: float,
    side: float,
    rng: np.random.Generator,
    control: list,
    roofs: bool = False,
) -> None:
    """The buildings along one side of a leg; ``roofs``: with flat roofs (seen from the air)."""
    u = u_begin
    while u < u_end - 6.0:
        length = min(rng.uniform(12.0, 32.0), u_end - u)
        off = LANE + SIDEWALK + rng.uniform(0.0, 1.5)
        zg = _sidewalk_height(leg, u + 0.5 * length, off)
        top = zg + rng.uniform(8.0, 20.0)
        bottom = zg - 1.0
        depth = 12.0
        a, b = u, u + length
        # facade, with a recess in the middle of some buildings
        parts = [(a, b, off, "facade")]
        if length > 16.0 and rng.random() < 0.5:
            ra = a + rng.uniform(4.0, 0.5 * length - 3.0)
            rb = min(ra + rng.uniform(4.0, 8.0), b - 3.0)
            rd = off + rng.uniform(0.6, 1.5)
            parts = [(a, ra, off, "facade"), (ra, rb, rd, "recess"), (rb, b, off, "facade")]
            for uu in (ra, rb):
                _vertical_rect(
                    scene, leg, (uu, side * off), (uu, side * rd), bottom, top, "side_wall"
                )
        for pa, pb, poff, kind in parts:
            sid = _vertical_rect(
                scene, leg, (pa, side * poff), (pb, side * poff), bottom, top, kind
            )
            if kind == "facade" and pb - pa > 5.0:
                uc = rng.uniform(pa + 1.5, pb - 1.5)
                p = leg.point(uc, side * poff)
                p[2] = _sidewalk_height(leg, uc, poff) + rng.uniform(1.0, 2.5)
                control.append(("plane", sid, p, -1))
                if rng.random() < 0.35:
                    ut = rng.uniform(pa + 1.0, pb - 1.0)
                    pt = leg.point(ut, side * poff)
                    pt[2] = _sidewalk_height(leg, ut, poff) + 1.8
                    control.append(("target", sid, pt, -1))
        # side walls at the building's ends (seen through gaps and past setbacks)
        for uu in (a, b):
            _vertical_rect(
                scene, leg, (uu, side * off), (uu, side * (off + depth)), bottom, top, "side_wall"
            )
        if roofs:
            _tilted_rect(scene, leg, a, b, side * off, side * (off + depth), _level(top), "roof")
        # a canopy (its underside is a horizontal plane above the sidewalk)
        if rng.random() < 0.3 and length > 8.0:
            ca = a + rng.uniform(1.0, length - 6.0)
            cb = min(ca + rng.uniform(4.0, 10.0), b - 1.0)
            out = rng.uniform(1.2, 2.0)
            zc = zg + rng.uniform(3.0, 3.8)
            flat = _level(zc)
            _tilted_rect(scene, leg, ca, cb, side * (off - out), side * off, flat, "canopy")
        # a low platform (loading dock) in front of some facades
        elif rng.random() < 0.25 and length > 8.0:
            pa = a + rng.uniform(1.0, length - 6.0)
            pb = min(pa + rng.uniform(4.0, 8.0), b - 1.0)
            zt = zg + rng.uniform(0.8, 1.2)
            flat = _level(zt)
            _tilted_rect(scene, leg, pa, pb, side * (off - 1.5), side * off, flat, "platform_top")
            _vertical_rect(
                scene,
                leg,
                (pa, side * (off - 1.5)),
                (pb, side * (off - 1.5)),
                zg - 0.5,
                zt,
                "platform_front",
            )
        u = b
        gap = rng.uniform(3.0, 10.0) if rng.random() < 0.6 else 0.0
        if gap > 0 and u + gap < u_end:
            zc = _sidewalk_height(leg, u + 0.5 * gap, LANE + SIDEWALK)
            flat = _level(zc)
            _tilted_rect(
                scene,
                leg,
                u,
                u + gap,
                side * (LANE + SIDEWALK + 2.0),
                side * (LANE + SIDEWALK + 16.0),
                flat,
                "courtyard",
            )
        u += gap


def _clutter(
    scene: Scene,
    leg: Leg,
    u_begin: float,
    u_end: float,
    passes: int,
    rng: np.random.Generator,
    control: list,
    road_ids: list[int],
    walk_ids: list[int],
) -> None:
    for k, side in enumerate((1.0, -1.0)):
        for u in np.arange(u_begin + rng.uniform(2, 10), u_end, 30.0) + rng.normal(0, 2, 1):
            if u_begin < u < u_end:
                p = leg.point(u, side * (LANE + 0.5))
                z0 = _sidewalk_height(leg, u, LANE + 0.5)
                scene.add_cylinder(p[0], p[1], z0 - 0.3, z0 + 7.0, 0.1, "pole", REFL["pole"])
        for u in np.arange(u_begin + rng.uniform(5, 15), u_end, 18.0):
            if rng.random() < 0.6:
                p = leg.point(u, side * (LANE + 1.6))
                z0 = _sidewalk_height(leg, u, LANE + 1.6)
                radius = rng.uniform(1.5, 2.5)
                scene.add_cylinder(p[0], p[1], z0 - 0.3, z0 + 3.0, 0.15, "trunk", REFL["trunk"])
                scene.add_crown((p[0], p[1], z0 + 3.0 + 0.8 * radius), radius, REFL["crown"])
        for u in np.arange(u_begin + rng.uniform(3, 12), u_end - 3, 11.0):
            if rng.random() < 0.5:
                p = leg.point(u, side * (LANE - 1.0))
                zr = leg.origin[2] + leg.grade * u - CROSS_SLOPE * (LANE - 1.0)
                yaw = np.arctan2(leg.direction[1], leg.direction[0])
                present = set(range(1, passes + 1))
                if rng.random() < 0.3:  # a car that comes and goes between passes
                    present = {q for q in present if rng.random() < 0.5} or {1}
                scene.add_car((p[0], p[1], zr + 0.75), (2.2, 0.9, 0.75), yaw, REFL["car"], present)
        # control on the ground: in the lane (clear of parked cars) and on the sidewalk
        for u in np.arange(u_begin + rng.uniform(5, 15), u_end - 5, 22.0):
            v = side * rng.uniform(0.4, 1.5)
            p = leg.point(u, v)
            p[2] = leg.origin[2] + leg.grade * u - CROSS_SLOPE * abs(v)
            control.append(("plane", road_ids[k], p, -1))
            vs = LANE + rng.uniform(0.6, 1.2)
            q = leg.point(u + 8.0, side * vs)
            q[2] = _sidewalk_height(leg, u + 8.0, vs)
            control.append(("target" if rng.random() < 0.3 else "plane", walk_ids[k], q, -1))


def build_corridor(cfg: SimulationConfig, rng: np.random.Generator) -> Corridor:
    """Build the scene, its control candidates and the centreline polyline."""
    scene = Scene()
    legs = _legs(cfg)
    control: list = []
    n = len(legs)
    for i, leg in enumerate(legs):
        u0 = 0.0 if i == 0 else JUNCTION
        u1 = leg.length - (0.0 if i == n - 1 else JUNCTION)
        ids = _street(scene, leg, u0, u1)
        b0 = 2.0 if i == 0 else JUNCTION + 1.0
        b1 = leg.length - (2.0 if i == n - 1 else JUNCTION + 1.0)
        for side in (1.0,) if cfg.open_side else (1.0, -1.0):
            _buildings(scene, leg, b0, b1, side, rng, control, roofs=cfg.altitude > 0)
        _clutter(scene, leg, b0, b1, cfg.passes, rng, control, ids["road"], ids["sidewalk"])
        if i < n - 1:  # junction square at the end of this leg
            c = leg.point(leg.length, 0.0)
            flat = _level(c[2])
            _tilted_rect(
                scene,
                leg,
                leg.length - JUNCTION,
                leg.length + JUNCTION,
                -JUNCTION,
                JUNCTION,
                flat,
                "plaza",
            )
    # plazas at both ends, where the vehicle turns round
    for leg, u, ue in (
        (legs[0], -PLAZA, 0.0),
        (legs[-1], legs[-1].length + PLAZA, legs[-1].length),
    ):
        zc = leg.origin[2] + leg.grade * ue
        flat = _level(zc)
        _tilted_rect(scene, leg, u - PLAZA, u + PLAZA, -PLAZA, PLAZA, flat, "plaza")
    centre = [leg.origin[:2] for leg in legs] + [legs[-1].point(legs[-1].length, 0.0)[:2]]
    # targets: discs on their host surface; the control entry keeps the disc's index
    out = []
    for kind, sid, p, _ in control:
        tix = -1
        if kind == "target":
            square = cfg.target_shape == "square" or (
                cfg.target_shape == "mixed" and len(scene.targets) % 2 == 1
            )
            # squares turned at random on their host surface (a target laid by hand)
            turn = float(rng.uniform(0.0, np.pi / 2)) if square else None
            tix = scene.add_target(p, TARGET_RADIUS, sid, turn)
        out.append((kind, sid, p, tix))
    scene.freeze()
    return Corridor(scene, legs, np.array(centre), out)
