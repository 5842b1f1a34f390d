"""The urban scene: a residential street with parked-car rows, front gardens, hedges, trees and traffic.

Layout coordinates ``(u, v)``: ``u`` along the street, ``v`` across it (left positive); the ego vehicle
stands in the middle of one lane at ``u = v = 0`` and the layout is rotated by a random street direction
``theta`` about the origin (:meth:`Street.place`). Across the street from the road edge outwards each side
has a kerb, a grass verge (on some streets), the sidewalk, the property line (hedges, fences, walls or
open), front gardens (lawn, bushes, small trees) and the houses, as in the residential streets of
SemanticKITTI (Karlsruhe).

:func:`generate` runs the steps in a fixed order, all drawing from one generator, so the order of the steps
and of the draws in each is part of what a seed means (``tests/data/test_simulate_pinned.py``): a new step
goes at the end to leave the primitives of the earlier steps unchanged. A step is a function of the
builder, the generator (if it draws) and the :class:`Street`, plus the :class:`Kerbside` for the steps run
once per side of the street.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np

from sphnet.data.simulate import objects
from sphnet.data.simulate.objects import VehicleTemplate
from sphnet.data.simulate.scene import Label, Pose, Scene, SceneBuilder, Size, Surface

__all__ = [
    "Kerbside",
    "Street",
    "generate",
    "kerb_cyclists",
    "kerbside",
    "parked_bicycles",
    "parked_vehicles",
    "pedestrians",
    "property_line",
    "road_surface",
    "street_ends",
    "street_poles",
    "street_trees",
    "traffic",
]

HALF_LENGTH = 130.0  # metres of street on either side of the ego vehicle
PARKING_WIDTH = 2.1

# (upper bound of the uniform draw, template, raw label, slot length range in metres): the first row whose
# bound exceeds the draw wins; a parked vehicle takes a slot of that length along the kerb
_PARKED_MIX: tuple[tuple[float, VehicleTemplate, int, tuple[float, float]], ...] = (
    (0.84, objects.car, Label.CAR, (5.0, 6.2)),
    (0.96, objects.van, Label.CAR, (6.5, 7.5)),
    (0.99, objects.truck, Label.TRUCK, (10.5, 11.5)),
    (math.inf, objects.bus, Label.BUS, (13.5, 14.5)),
)
_TRAFFIC_MIX: tuple[tuple[float, VehicleTemplate, int, tuple[float, float]], ...] = (
    (0.72, objects.car, Label.MOVING_CAR, (5.0, 6.2)),
    (0.82, objects.van, Label.MOVING_CAR, (6.5, 7.5)),
    (0.88, objects.truck, Label.MOVING_TRUCK, (10.5, 11.5)),
    (0.92, objects.bus, Label.MOVING_BUS, (13.5, 14.5)),
    (math.inf, objects.cyclist, Label.MOVING_BICYCLIST, (2.0, 2.5)),
)


def _pick(
    mix: tuple[tuple[float, VehicleTemplate, int, tuple[float, float]], ...], draw: float
) -> tuple[VehicleTemplate, int, tuple[float, float]]:
    return next((template, label, slot) for bound, template, label, slot in mix if draw < bound)


@dataclass(frozen=True)
class Street:
    """The drawn street layout: the road spans ``v`` in ``[v_right, v_left]`` (parking lanes included)."""

    theta: float  # street direction, radians
    lanes: int
    lane_width: float
    parking: bool
    ego_lane: int  # lane of the ego vehicle, counted from the right
    cross_u: float | None  # centre of the cross street along u, None: no cross street
    cross_w: float  # its width
    ends: tuple[float, float]  # u of the street's end behind (< 0) and ahead (> 0): a T-junction

    @classmethod
    def draw(cls, rng: np.random.Generator) -> Street:
        theta = rng.uniform(-0.35, 0.35)
        lanes = int(rng.choice([2, 2, 2, 2, 3, 4]))  # residential streets are mostly two-lane
        lane_width = rng.uniform(2.75, 3.25)
        parking = rng.random() < 0.8
        ego_lane = int(rng.integers(0, lanes))
        cross_u = rng.uniform(-50.0, 70.0) if rng.random() < 0.3 else None
        cross_w = rng.uniform(7.0, 11.0)
        ends = (-rng.uniform(25.0, 90.0), rng.uniform(25.0, 90.0))
        if cross_u is not None and not ends[0] + 15.0 < cross_u < ends[1] - 15.0:
            cross_u = None  # the street ends before it
        return cls(theta, lanes, lane_width, parking, ego_lane, cross_u, cross_w, ends)

    # derived values are cached: scene generation calls them thousands of times
    @functools.cached_property
    def park_w(self) -> float:
        return PARKING_WIDTH if self.parking else 0.0

    @functools.cached_property
    def v_right(self) -> float:
        return -(self.ego_lane + 0.5) * self.lane_width - self.park_w

    @functools.cached_property
    def v_left(self) -> float:
        return self.v_right + self.lanes * self.lane_width + 2 * self.park_w

    @functools.cached_property
    def v_mid(self) -> float:
        return (self.v_right + self.v_left) / 2

    @functools.cached_property
    def _rotation(self) -> tuple[float, float]:
        return math.cos(self.theta), math.sin(self.theta)

    def place(self, u: float, v: float) -> tuple[float, float]:
        """Vehicle-frame (x, y) of the layout point (u, v)."""
        ct, st = self._rotation
        return u * ct - v * st, u * st + v * ct

    def pose(self, u: float, v: float, yaw: float) -> Pose:
        """Pose at the layout point (u, v) with the vehicle-frame heading ``yaw``."""
        return Pose(*self.place(u, v), yaw)

    def clear_of_cross(self, u0: float, u1: float, margin: float = 0.0) -> list[tuple[float, float]]:
        """Pieces of [u0, u1] outside the cross street (grown by ``margin``), each longer than 0.5 m."""
        if self.cross_u is None:
            return [(u0, u1)]
        a, c = self.cross_u - self.cross_w / 2 - margin, self.cross_u + self.cross_w / 2 + margin
        return [(p, q) for p, q in ((u0, min(u1, a)), (max(u0, c), u1)) if q - p > 0.5]

    def is_clear(self, u0: float, u1: float, margin: float = 0.0) -> bool:
        """[u0, u1] lies wholly outside the cross street (grown by ``margin``)."""
        return self.clear_of_cross(u0, u1, margin) == [(u0, u1)]

    def free(self, u: float, v: float, ru: float) -> bool:
        """Vehicles (half length ru) keep a gap of >= 4 m to the ego vehicle (half length 2.5 m) in its lane
        and do not stand right beside it in the next lanes."""
        if abs(v) < 2.5:
            return abs(u) > ru + 6.5
        return abs(v) > 6.0 or abs(u) > ru + 3.0


@dataclass(frozen=True)
class Kerbside:
    """One side of the street: ``side`` +1 left / -1 right, road edge (v), verge and sidewalk widths, the
    kerb height."""

    side: int
    edge: float
    verge_w: float
    walk_w: float
    curb: float

    @property
    def walk_inner(self) -> float:
        """v of the sidewalk's road-side edge (after the verge)."""
        return self.edge + self.side * self.verge_w

    @property
    def outer(self) -> float:
        """v of the property line (the sidewalk's outer edge)."""
        return self.edge + self.side * (self.verge_w + self.walk_w)


_ROAD = Surface(Label.ROAD, 0, 0.12)
_SIDEWALK = Surface(Label.SIDEWALK, 0, 0.25)
_VERGE = Surface(Label.TERRAIN, 0, 0.3)


def road_surface(b: SceneBuilder, street: Street) -> None:
    """Ground regions between the street's ends: the road, parking lanes, lane lines (bright paint, still
    road); the cross street."""
    theta = street.theta
    v_right, v_left, park_w = street.v_right, street.v_left, street.park_w
    u_mid, half = (street.ends[0] + street.ends[1]) / 2, (street.ends[1] - street.ends[0]) / 2
    b.region(
        pose=street.pose(u_mid, street.v_mid, theta),
        half_length=half,
        half_width=(v_left - v_right) / 2,
        label=Label.ROAD,
        reflectivity=0.12,
    )
    if street.parking:
        for v_edge in (v_right + park_w / 2, v_left - park_w / 2):
            b.region(
                pose=street.pose(u_mid, v_edge, theta),
                half_length=half,
                half_width=park_w / 2,
                label=Label.PARKING,
                reflectivity=0.15,
            )
    for k in range(1, street.lanes):
        b.region(
            pose=street.pose(u_mid, v_right + park_w + k * street.lane_width, theta),
            half_length=half,
            half_width=0.07,
            label=Label.ROAD,
            reflectivity=0.6,
        )
    if street.cross_u is not None:
        b.region(
            pose=street.pose(street.cross_u, 0.0, theta),
            half_length=street.cross_w / 2,
            half_width=HALF_LENGTH,
            label=Label.ROAD,
            reflectivity=0.12,
        )


def _pieces(street: Street, piece: float) -> list[tuple[float, float]]:
    """[u0, u1] pieces of at most ``piece`` metres between the street's ends, not across the cross street
    (short primitives keep the culling windows small)."""
    out = []
    for u0, u1 in street.clear_of_cross(*street.ends):
        cuts = np.linspace(u0, u1, math.ceil((u1 - u0) / piece) + 1)
        out += list(itertools.pairwise(cuts.tolist()))
    return out


def _slabs(b: SceneBuilder, street: Street, v: float, width: float, height: float, surface: Surface) -> None:
    """Kerb-high slabs of ``width`` centred at ``v`` along the street, 8 m pieces reaching 0.3 m into the
    ground (enough for the ground's slope of at most 2.5 %)."""
    for p, q in _pieces(street, 8.0):
        pose = street.pose((p + q) / 2, v, street.theta)
        b.box(pose=pose, size=Size(q - p, width, height), surface=surface, sink=0.3)


def kerbside(b: SceneBuilder, rng: np.random.Generator, street: Street, side: int) -> Kerbside:
    """The kerb, a grass verge on half of the streets (a kerb-high terrain slab with a porous lawn and
    shrub strips on it, where street trees stand) and the sidewalk along one side; returns that side."""
    edge = street.v_left if side > 0 else street.v_right
    verge_w = rng.uniform(1.0, 2.5) if rng.random() < 0.5 else 0.0
    walk_w, curb = rng.uniform(1.5, 3.0), rng.uniform(0.10, 0.18)
    kerb = Kerbside(side, edge, verge_w, walk_w, curb)
    if verge_w > 0:
        v = edge + side * verge_w / 2
        _slabs(b, street, v, verge_w, curb, _VERGE)
        lawn_height = rng.uniform(0.04, 0.15)
        for p, q in _pieces(street, 8.0):
            lawn = Size(q - p, verge_w, lawn_height)
            objects.grass(b, rng, street.pose((p + q) / 2, v, street.theta), lawn, lift=curb)
        for u0, u1 in street.clear_of_cross(*street.ends):
            u = u0
            while u < u1 - 2.0:  # shrub strips on 70 % of the verge, in pieces of 4 to 20 m
                piece = min(rng.uniform(4.0, 20.0), u1 - u)
                if rng.random() < 0.7:
                    pose = street.pose(u + piece / 2, v, street.theta)
                    shrub_depth = (0.5, max(0.6, verge_w - 0.3))
                    objects.hedge(b, rng, pose, piece, height=(0.4, 1.2), depth=shrub_depth, lift=curb)
                u += piece + rng.uniform(1.0, 4.0)
    _slabs(b, street, kerb.walk_inner + side * walk_w / 2, walk_w, curb, _SIDEWALK)
    return kerb


def _wall(b: SceneBuilder, rng: np.random.Generator, pose: Pose, length: float, height: float) -> None:
    """A garden wall ``length`` long along the pose's heading (fence below 1.3 m, other-structure above)."""
    wall = Surface(Label.FENCE if height < 1.3 else Label.OTHER_STRUCTURE, 0, rng.uniform(0.3, 0.6))
    b.box(pose=pose, size=Size(length, rng.uniform(0.2, 0.4), height), surface=wall, sink=0.5)


def _boundary(
    b: SceneBuilder, rng: np.random.Generator, street: Street, kerb: Kerbside, p: float, q: float
) -> None:
    """The front of the lot [p, q] at the property line: a hedge (35 %), a low wall or fence with a hedge
    behind it (30 %), a fence (15 %), a wall (10 %), or nothing."""
    kind = rng.random()
    side, outer, mid = kerb.side, kerb.outer, (p + q) / 2
    if kind < 0.35:
        objects.hedge(b, rng, street.pose(mid, outer + side * 0.6, street.theta), q - p)
    elif kind < 0.65:
        front = street.pose(mid, outer + side * 0.2, street.theta)
        if rng.random() < 0.5:
            _wall(b, rng, front, q - p, rng.uniform(0.4, 1.0))
        else:
            objects.fence(b, rng, front, q - p)
        objects.hedge(b, rng, street.pose(mid, outer + side * 1.0, street.theta), q - p)
    elif kind < 0.8:
        objects.fence(b, rng, street.pose(mid, outer + side * 0.1, street.theta), q - p)
    elif kind < 0.9:
        _wall(b, rng, street.pose(mid, outer + side * 0.2, street.theta), q - p, rng.uniform(0.5, 2.2))


def _garden(
    b: SceneBuilder,
    rng: np.random.Generator,
    street: Street,
    kerb: Kerbside,
    p: float,
    q: float,
    depth: float,
) -> None:
    """The front garden of the lot [p, q], ``depth`` deep behind the property line: a lawn, bushes, maybe
    a small tree and a garage or shed."""
    side, outer = kerb.side, kerb.outer
    if rng.random() < 0.7:
        pose = street.pose((p + q) / 2, outer + side * depth / 2, street.theta)
        objects.grass(b, rng, pose, Size(q - p, depth, rng.uniform(0.03, 0.12)))
    for _ in range(int(rng.integers(1, 6))):
        v = outer + side * rng.uniform(1.0, max(1.1, depth - 0.5))
        objects.bush(b, rng, *street.place(rng.uniform(p, q), v), big=rng.uniform(1.0, 1.4))
    if rng.random() < 0.5:
        v = outer + side * rng.uniform(1.5, max(1.6, depth - 1.0))
        objects.tree(b, rng, *street.place(rng.uniform(p, q), v), big=rng.uniform(0.7, 1.1))
    if rng.random() < 0.35 and q - p > 8.0 and depth > 4.5:
        size = Size(rng.uniform(3.0, 6.5), rng.uniform(2.5, 3.5), rng.uniform(2.2, 3.0))
        u = rng.uniform(p + size.length / 2, q - size.length / 2)
        pose = street.pose(u, outer + side * (0.5 + size.width / 2), street.theta)
        b.box(pose=pose, size=size, surface=Surface(Label.BUILDING, 0, rng.uniform(0.2, 0.6)), sink=0.5)


def _open_lot(
    b: SceneBuilder, rng: np.random.Generator, street: Street, kerb: Kerbside, p: float, q: float
) -> None:
    """A lot without a house: a meadow with trees and many bushes (a small park or an overgrown plot)."""
    side, outer = kerb.side, kerb.outer
    depth = rng.uniform(10.0, 25.0)
    grass_pose = street.pose((p + q) / 2, outer + side * depth / 2, street.theta)
    objects.grass(b, rng, grass_pose, Size(q - p, depth, rng.uniform(0.05, 0.4)))
    for _ in range(int(rng.integers(1, 2 + (q - p) // 6))):
        objects.tree(b, rng, *street.place(rng.uniform(p, q), outer + side * rng.uniform(2.0, depth)))
    for _ in range(int(rng.integers(2, 4 + (q - p) // 4))):
        objects.bush(
            b, rng, *street.place(rng.uniform(p, q), outer + side * rng.uniform(1.0, depth)), big=1.3
        )


def _house(
    b: SceneBuilder,
    rng: np.random.Generator,
    street: Street,
    kerb: Kerbside,
    p: float,
    q: float,
    setback: float,
) -> None:
    """A house on the lot [p, q], ``setback`` behind the property line, narrower than the lot."""
    depth, height = rng.uniform(8.0, 16.0), rng.uniform(6.0, 15.0)
    pose = street.pose((p + q) / 2, kerb.outer + kerb.side * (setback + depth / 2), street.theta)
    wall = Surface(Label.BUILDING, 0, rng.uniform(0.2, 0.6))
    frontage = (q - p) * rng.uniform(0.7, 0.95)  # gaps between neighbouring houses
    b.box(pose=pose, size=Size(frontage, depth, height), surface=wall, sink=2.0)


def property_line(b: SceneBuilder, rng: np.random.Generator, street: Street, kerb: Kerbside) -> None:
    """Lots along the sidewalk between the street's ends: a house behind a boundary and a front garden
    (55 %), a building right at the sidewalk (35 %: shops, flats), or an overgrown lot with trees."""
    u = street.ends[0]
    while u < street.ends[1]:
        length = rng.uniform(10.0, 25.0)
        setback = rng.uniform(1.5, 6.0)
        for p, q in street.clear_of_cross(u, min(u + length, street.ends[1]), 1.0):
            kind = rng.random()
            if kind < 0.55:
                _boundary(b, rng, street, kerb, p, q)
                _garden(b, rng, street, kerb, p, q, setback)
                _house(b, rng, street, kerb, p, q, setback)
            elif kind < 0.9:
                _house(b, rng, street, kerb, p, q, rng.uniform(0.0, 0.5))
            else:
                _boundary(b, rng, street, kerb, p, q)
                _open_lot(b, rng, street, kerb, p, q)
        u += length + rng.uniform(0.0, 2.0)


def _frontage(
    b: SceneBuilder,
    rng: np.random.Generator,
    street: Street,
    u_front: float,
    sign: float,
    v0: float,
    v1: float,
) -> None:
    """A row of lots facing along u, on the line ``u = u_front`` from ``v0`` to ``v1``: a hedge, a tree now
    and then and a house behind (towards ``sign``; 60 %), or a building right at the line."""
    v = v0
    while v < v1:
        width = min(rng.uniform(10.0, 22.0), v1 - v)
        mid = v + width / 2
        setback = 0.0
        if rng.random() < 0.6:
            if width > 1.0:
                objects.hedge(b, rng, street.pose(u_front, mid, street.theta + math.pi / 2), width)
            if rng.random() < 0.4:
                objects.tree(b, rng, *street.place(u_front + sign * rng.uniform(2.0, 5.0), mid))
            setback = rng.uniform(3.0, 7.0)
        if rng.random() < 0.85:
            depth, height = rng.uniform(8.0, 14.0), rng.uniform(6.0, 15.0)
            pose = street.pose(u_front + sign * (setback + depth / 2), mid, street.theta)
            wall = Surface(Label.BUILDING, 0, rng.uniform(0.2, 0.6))
            b.box(pose=pose, size=Size(depth, width * rng.uniform(0.7, 0.95), height), surface=wall, sink=2.0)
        v += width


def street_ends(b: SceneBuilder, rng: np.random.Generator, street: Street) -> None:
    """Where the street ends (a T-junction ahead and behind): the crossing road and, beyond it, houses
    behind hedges across the whole view; lots along both sides of the cross street, if any."""
    for sign, end in ((-1.0, street.ends[0]), (1.0, street.ends[1])):
        width = rng.uniform(7.0, 10.0)  # of the crossing road
        b.region(
            pose=street.pose(end + sign * width / 2, 0.0, street.theta),
            half_length=width / 2,
            half_width=HALF_LENGTH,
            label=Label.ROAD,
            reflectivity=0.12,
        )
        _frontage(b, rng, street, end + sign * (width + rng.uniform(1.5, 4.0)), sign, -60.0, 60.0)
    if street.cross_u is not None:
        for sign in (-1.0, 1.0):
            u_front = street.cross_u + sign * (street.cross_w / 2 + rng.uniform(2.0, 4.0))
            # beyond the main street's lots (at most 3 + 2.5 + 6 + 16 m deep from the road's edge)
            _frontage(b, rng, street, u_front, sign, street.v_left + 28.0, 60.0)
            _frontage(b, rng, street, u_front, sign, -60.0, street.v_right - 28.0)


def street_poles(b: SceneBuilder, rng: np.random.Generator, street: Street, kerb: Kerbside) -> None:
    """Lamp and sign posts at the kerb, 12 to 35 m apart (none on the cross street)."""
    u = street.ends[0] + rng.uniform(0, 20)
    while u < street.ends[1]:
        if street.is_clear(u - 0.5, u + 0.5, 1.5):
            x, y = street.place(u, kerb.edge + kerb.side * rng.uniform(0.3, 0.6))
            objects.pole(b, rng, Pose(x, y, street.theta + math.pi / 2), sign=rng.random() < 0.35)
        u += rng.uniform(12.0, 35.0)


def street_trees(b: SceneBuilder, rng: np.random.Generator, street: Street, kerb: Kerbside) -> None:
    """A row of trees on the verge (or the sidewalk's road side) on 65 % of the sides, 7 to 15 m apart."""
    if rng.random() >= 0.85:
        return
    big = rng.uniform(0.9, 1.3)
    u = street.ends[0] + rng.uniform(0, 10)
    while u < street.ends[1]:
        if street.is_clear(u - 3, u + 3, 1.0):
            v = kerb.edge + kerb.side * (kerb.verge_w / 2 if kerb.verge_w > 0 else rng.uniform(0.6, 1.0))
            objects.tree(b, rng, *street.place(u, v), big=big * rng.uniform(0.85, 1.15))
        u += rng.uniform(6.0, 12.0)


def pedestrians(b: SceneBuilder, rng: np.random.Generator, street: Street, kerb: Kerbside) -> None:
    """0 to 3 groups on the sidewalk within 60 m, of one person (half of them) or 2 to 4 standing or
    walking together within 1.5 m (not within 3 m of the sensor)."""
    for _ in range(int(rng.integers(0, 4))):
        pu = rng.uniform(-60, 60)
        pv = kerb.walk_inner + kerb.side * rng.uniform(0.4, max(0.5, kerb.walk_w - 0.4))
        label = Label.MOVING_PERSON if rng.random() < 0.6 else Label.PERSON
        size = 1 if rng.random() < 0.5 else int(rng.integers(2, 5))
        for k in range(size):
            du, dv = (0.0, 0.0) if k == 0 else (rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 0.5))
            x, y = street.place(pu + du, pv + dv)
            if math.hypot(x, y) > 3.0:
                objects.person(b, rng, x, y, label)


def parked_bicycles(b: SceneBuilder, rng: np.random.Generator, street: Street, kerb: Kerbside) -> None:
    """0 to 2 bicycles leaning at the property line."""
    for _ in range(int(rng.integers(0, 3))):
        x, y = street.place(rng.uniform(-40, 40), kerb.outer - kerb.side * 0.4)
        objects.bicycle(b, rng, Pose(x, y, street.theta + rng.normal(0, 0.2)))


def parked_vehicles(b: SceneBuilder, rng: np.random.Generator, street: Street) -> None:
    """Rows of parked cars, vans and a few trucks and buses along both kerbs (in the parking lanes, or at
    the kerb), nose to tail in slots, each side 25 to 60 % occupied, facing the traffic of their side."""
    for side in (-1, 1):
        edge = street.v_left if side > 0 else street.v_right
        v = edge - side * (street.park_w / 2 + 0.1 if street.parking else 1.1)
        occupancy = rng.uniform(0.25, 0.6) * (1.0 if street.parking else 0.5)
        u = street.ends[0] + rng.uniform(0, 6)
        while u < street.ends[1] - 6.0:
            template, label, (lo, hi) = _pick(_PARKED_MIX, rng.random())
            slot = rng.uniform(lo, hi)
            mid = u + slot / 2
            if (
                rng.random() < occupancy
                and street.is_clear(u, u + slot, 1.0)
                and street.free(mid, v, slot / 2)
            ):
                yaw = street.theta + (math.pi if side > 0 else 0.0) + rng.normal(0, 0.03)
                template(b, rng, street.pose(mid, v + rng.normal(0, 0.08), yaw), label)
            u += slot


def traffic(b: SceneBuilder, rng: np.random.Generator, street: Street) -> None:
    """Moving vehicles and cyclists in every lane within 90 m, right-hand traffic."""
    for lane in range(street.lanes):
        v = street.v_right + street.park_w + (lane + 0.5) * street.lane_width
        direction = 1.0 if v >= street.v_mid - 0.1 else -1.0
        u = -90.0 + rng.uniform(0, 20)
        while u < 90.0:
            if rng.random() < 0.1 and street.free(u, v, 5.0):
                x, y = street.place(u, v + rng.normal(0, 0.2))
                yaw = street.theta + (0.0 if direction > 0 else math.pi) + rng.normal(0, 0.02)
                template, label, _ = _pick(_TRAFFIC_MIX, rng.random())
                template(b, rng, Pose(x, y, yaw), label)
            u += rng.uniform(12.0, 35.0)


def kerb_cyclists(b: SceneBuilder, rng: np.random.Generator, street: Street) -> None:
    """0 to 2 cyclists standing at the kerb."""
    for _ in range(int(rng.integers(0, 3))):
        u, v = rng.uniform(-50, 50), (street.v_left - 0.6 if rng.random() < 0.5 else street.v_right + 0.6)
        if street.free(u, v, 1.0):
            objects.cyclist(b, rng, street.pose(u, v, street.theta), Label.BICYCLIST)


def generate(seed: int | tuple[int, ...]) -> Scene:
    """The urban scene of ``seed``: a ground slope of up to 2.5 % each way, the layout and the street's
    ends, then per side (right, left) kerb and sidewalk, property line, poles, trees, pedestrians and
    bicycles, then the parked vehicles, traffic and cyclists at the kerb."""
    rng = np.random.default_rng(seed)
    b = SceneBuilder(
        "urban",
        seed,
        ground=(0.0, *rng.uniform(-0.025, 0.025, 2)),
        ground_label=Label.TERRAIN,
        ground_reflectivity=0.35,
    )
    street = Street.draw(rng)
    road_surface(b, street)
    street_ends(b, rng, street)
    for side in (-1, 1):
        kerb = kerbside(b, rng, street, side)
        property_line(b, rng, street, kerb)
        street_poles(b, rng, street, kerb)
        street_trees(b, rng, street, kerb)
        pedestrians(b, rng, street, kerb)
        parked_bicycles(b, rng, street, kerb)
    parked_vehicles(b, rng, street)
    traffic(b, rng, street)
    kerb_cyclists(b, rng, street)
    return b.build()
