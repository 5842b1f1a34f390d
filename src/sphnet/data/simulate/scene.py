"""Procedural, labelled scenes made of analytic primitives.

Conventions: the scene lives in the *vehicle frame at sweep start* (x forward, y left, z up, metres);
the ego vehicle stands at the origin on the ground. The ground is the plane ``z = g0 + gx x + gy y``;
its label is decided per hit point by oriented rectangles (road, parking, paths, lane markings; later
rectangles override earlier ones, the default label applies elsewhere). Objects are

* boxes: centre `[3]`, half extents `[3]`, yaw (radians, about z) — buildings, cars, curbs, fences;
* vertical cylinders with caps: centre x, y, bottom z0, top z1, radius — poles, trunks, people;
* axis-aligned ellipsoids: centre `[3]`, semi-axes `[3]` — heads, crowns, bushes, hills (buried).

Every primitive carries a SemanticKITTI raw label id, an instance id (0 for "stuff") and a
reflectivity in (0, 1]. Primitive ids are global: 0 is the ground, then boxes, cylinders, ellipsoids.
Scenes are a pure function of ``(kind, seed)`` through ``np.random.default_rng(seed)``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sphnet.errors import ConfigError

__all__ = ["SCENE_KINDS", "Label", "Scene", "SceneBuilder", "generate_scene"]


class Label:
    """SemanticKITTI raw label ids used by the scenes (see datasets.md §1.1)."""

    UNLABELED = 0
    CAR = 10
    BICYCLE = 11
    BUS = 13
    TRUCK = 18
    PERSON = 30
    BICYCLIST = 31
    ROAD = 40
    PARKING = 44
    SIDEWALK = 48
    OTHER_GROUND = 49
    BUILDING = 50
    FENCE = 51
    OTHER_STRUCTURE = 52
    VEGETATION = 70
    TRUNK = 71
    TERRAIN = 72
    POLE = 80
    TRAFFIC_SIGN = 81
    MOVING_CAR = 252
    MOVING_BICYCLIST = 253
    MOVING_PERSON = 254
    MOVING_BUS = 257
    MOVING_TRUCK = 258


@dataclass(frozen=True)
class Scene:
    """Arrays of primitives (see the module docstring). Ground regions: `[R]` each."""

    kind: str
    seed: int | tuple[int, ...]
    ground: np.ndarray  # [3] (g0, gx, gy): z = g0 + gx x + gy y
    ground_label: int
    ground_reflectivity: float
    region_center: np.ndarray  # [R, 2]
    region_half: np.ndarray  # [R, 2] half length (along the rectangle's x), half width
    region_yaw: np.ndarray  # [R]
    region_label: np.ndarray  # [R]
    region_reflectivity: np.ndarray  # [R]
    box_center: np.ndarray  # [B, 3]
    box_half: np.ndarray  # [B, 3]
    box_yaw: np.ndarray  # [B]
    cyl: np.ndarray  # [C, 5] (cx, cy, z0, z1, radius)
    ell_center: np.ndarray  # [E, 3]
    ell_axes: np.ndarray  # [E, 3]
    label: np.ndarray  # [P] per primitive (P = 1 + B + C + E), int32
    instance: np.ndarray  # [P] int32
    reflectivity: np.ndarray  # [P] float64

    @property
    def n_boxes(self) -> int:
        return len(self.box_yaw)

    @property
    def n_cylinders(self) -> int:
        return len(self.cyl)

    @property
    def n_ellipsoids(self) -> int:
        return len(self.ell_center)

    @property
    def n_primitives(self) -> int:
        """Including the ground (id 0)."""
        return len(self.label)

    def ground_height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray | float:
        """z of the ground plane at (x, y)."""
        g0, gx, gy = self.ground
        return g0 + gx * x + gy * y

    def ground_labels(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Label `[N]` and reflectivity `[N]` of ground points at (x, y) `[N]` from the regions.

        A point is in a region when ``|u - u_c| <= half_length`` and ``|v - v_c| <= half_width`` with
        ``(u, v)`` the point rotated by ``-yaw`` (regions of equal yaw share one rotation).
        """
        label = np.full(x.shape, self.ground_label, dtype=np.int32)
        refl = np.full(x.shape, self.ground_reflectivity, dtype=np.float64)
        rotated: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        for (cx, cy), (hl, hw), yaw, lab, rho in zip(
            self.region_center,
            self.region_half,
            self.region_yaw,
            self.region_label,
            self.region_reflectivity,
            strict=True,
        ):
            c, s = math.cos(yaw), math.sin(yaw)
            if float(yaw) not in rotated:
                rotated[float(yaw)] = (x * c + y * s, y * c - x * s)
            u, v = rotated[float(yaw)]
            inside = (np.abs(u - (cx * c + cy * s)) <= hl) & (np.abs(v - (cy * c - cx * s)) <= hw)
            label[inside] = lab
            refl[inside] = rho
        return label, refl

    def bounding_boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Yawed boxes containing each non-ground primitive: centre `[P-1, 3]`, half `[P-1, 3]`, yaw `[P-1]`.

        Boxes bound themselves; cylinders and ellipsoids get their axis-aligned bounds (yaw 0).
        """
        cx, cy, z0, z1, r = self.cyl.T
        center = np.concatenate(
            [self.box_center, np.stack([cx, cy, (z0 + z1) / 2], 1).reshape(-1, 3), self.ell_center]
        )
        half = np.concatenate(
            [self.box_half, np.stack([r, r, (z1 - z0) / 2], 1).reshape(-1, 3), self.ell_axes]
        )
        yaw = np.concatenate([self.box_yaw, np.zeros(self.n_cylinders + self.n_ellipsoids)])
        return center, half, yaw

    def aabb(self) -> np.ndarray:
        """`[P - 1, 2, 3]` axis-aligned bounds (lo, hi) of every primitive except the ground."""
        c, s = np.abs(np.cos(self.box_yaw)), np.abs(np.sin(self.box_yaw))
        hx, hy, hz = self.box_half.T
        box_ext = np.stack([c * hx + s * hy, s * hx + c * hy, hz], axis=1)
        box = np.stack([self.box_center - box_ext, self.box_center + box_ext], axis=1)
        cx, cy, z0, z1, r = self.cyl.T
        cyl = np.stack([np.stack([cx - r, cy - r, z0], 1), np.stack([cx + r, cy + r, z1], 1)], axis=1)
        ell = np.stack([self.ell_center - self.ell_axes, self.ell_center + self.ell_axes], axis=1)
        return np.concatenate([box.reshape(-1, 2, 3), cyl.reshape(-1, 2, 3), ell.reshape(-1, 2, 3)], axis=0)


@dataclass
class SceneBuilder:
    """Collects primitives, then :meth:`build` turns them into a :class:`Scene`."""

    kind: str
    seed: int | tuple[int, ...]
    ground: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ground_label: int = Label.TERRAIN
    ground_reflectivity: float = 0.3
    regions: list[tuple[float, float, float, float, float, int, float]] = field(default_factory=list)
    boxes: list[tuple[float, float, float, float, float, float, float, int, int, float]] = field(
        default_factory=list
    )
    cylinders: list[tuple[float, float, float, float, float, int, int, float]] = field(default_factory=list)
    ellipsoids: list[tuple[float, float, float, float, float, float, int, int, float]] = field(
        default_factory=list
    )
    _next_instance: int = 1

    def new_instance(self) -> int:
        """A fresh instance id (1, 2, ...)."""
        self._next_instance += 1
        return self._next_instance - 1

    def z(self, x: float, y: float) -> float:
        """Ground height at (x, y)."""
        g0, gx, gy = self.ground
        return g0 + gx * x + gy * y

    def region(
        self,
        cx: float,
        cy: float,
        half_length: float,
        half_width: float,
        yaw: float,
        label: int,
        reflectivity: float,
    ) -> None:
        self.regions.append((cx, cy, half_length, half_width, yaw, label, reflectivity))

    def box(
        self,
        cx: float,
        cy: float,
        z0: float,
        length: float,
        width: float,
        height: float,
        yaw: float,
        label: int,
        instance: int = 0,
        reflectivity: float = 0.3,
        sink: float = 0.0,
    ) -> None:
        """Box standing at height z0 (bottom face; ``sink`` metres extra below it for sloped ground)."""
        hz = (height + sink) / 2
        self.boxes.append(
            (cx, cy, z0 - sink + hz, length / 2, width / 2, hz, yaw, label, instance, reflectivity)
        )

    def cylinder(
        self,
        cx: float,
        cy: float,
        z0: float,
        z1: float,
        radius: float,
        label: int,
        instance: int = 0,
        reflectivity: float = 0.3,
    ) -> None:
        self.cylinders.append((cx, cy, z0, z1, radius, label, instance, reflectivity))

    def ellipsoid(
        self,
        cx: float,
        cy: float,
        cz: float,
        ax: float,
        ay: float,
        az: float,
        label: int,
        instance: int = 0,
        reflectivity: float = 0.3,
    ) -> None:
        self.ellipsoids.append((cx, cy, cz, ax, ay, az, label, instance, reflectivity))

    def build(self) -> Scene:
        reg = np.array(self.regions, dtype=np.float64).reshape(-1, 7)
        box = np.array(self.boxes, dtype=np.float64).reshape(-1, 10)
        cyl = np.array(self.cylinders, dtype=np.float64).reshape(-1, 8)
        ell = np.array(self.ellipsoids, dtype=np.float64).reshape(-1, 9)
        label = np.concatenate([[self.ground_label], box[:, 7], cyl[:, 5], ell[:, 6]]).astype(np.int32)
        inst = np.concatenate([[0], box[:, 8], cyl[:, 6], ell[:, 7]]).astype(np.int32)
        refl = np.concatenate([[self.ground_reflectivity], box[:, 9], cyl[:, 7], ell[:, 8]])
        return Scene(
            kind=self.kind,
            seed=self.seed,
            ground=np.array(self.ground, dtype=np.float64),
            ground_label=int(self.ground_label),
            ground_reflectivity=float(self.ground_reflectivity),
            region_center=reg[:, 0:2].copy(),
            region_half=reg[:, 2:4].copy(),
            region_yaw=reg[:, 4].copy(),
            region_label=reg[:, 5].astype(np.int32),
            region_reflectivity=reg[:, 6].copy(),
            box_center=box[:, 0:3].copy(),
            box_half=box[:, 3:6].copy(),
            box_yaw=box[:, 6].copy(),
            cyl=cyl[:, 0:5].copy(),
            ell_center=ell[:, 0:3].copy(),
            ell_axes=ell[:, 3:6].copy(),
            label=label,
            instance=inst,
            reflectivity=refl,
        )


# --------------------------------------------------------------------------------------------------
# Object templates (real-world sizes, metres). (u, v) are layout coordinates; `place` maps them to the
# vehicle frame (the street layout is rotated by a random yaw about the origin).

Place = Callable[[float, float], tuple[float, float]]


def _car(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, yaw: float, label: int) -> None:
    inst = b.new_instance()
    length, width = rng.uniform(3.9, 4.9), rng.uniform(1.7, 1.9)
    clearance, body = rng.uniform(0.15, 0.25), rng.uniform(0.55, 0.75)
    rho = float(rng.choice([0.05, 0.1, 0.3, 0.5, 0.7]))  # dark paint is a common cause of ray drop
    z0 = b.z(x, y)
    b.box(x, y, z0 + clearance, length, width, body, yaw, label, inst, rho)
    cabin = rng.uniform(0.45, 0.6)
    shift = rng.uniform(-0.1, 0.25) * length
    b.box(
        x - shift * math.cos(yaw),
        y - shift * math.sin(yaw),
        z0 + clearance + body,
        0.5 * length,
        0.92 * width,
        cabin,
        yaw,
        label,
        inst,
        rho,
    )


def _truck(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, yaw: float, label: int) -> None:
    inst = b.new_instance()
    length, width, height = rng.uniform(6.5, 10.0), rng.uniform(2.3, 2.55), rng.uniform(3.0, 3.8)
    z0, rho = b.z(x, y), rng.uniform(0.3, 0.8)
    cab = 2.2
    c, s = math.cos(yaw), math.sin(yaw)
    b.box(
        x + (length - cab) / 2 * c,
        y + (length - cab) / 2 * s,
        z0 + 0.4,
        cab,
        width,
        2.6,
        yaw,
        label,
        inst,
        rho,
    )
    b.box(
        x - cab / 2 * c,
        y - cab / 2 * s,
        z0 + 0.9,
        length - cab - 0.2,
        width,
        height - 0.9,
        yaw,
        label,
        inst,
        rho,
    )


def _bus(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, yaw: float, label: int) -> None:
    inst = b.new_instance()
    b.box(
        x,
        y,
        b.z(x, y) + 0.3,
        rng.uniform(10.5, 13.0),
        2.55,
        rng.uniform(2.8, 3.1),
        yaw,
        label,
        inst,
        rng.uniform(0.4, 0.8),
    )


def _person(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, label: int) -> None:
    inst = b.new_instance()
    height = rng.uniform(1.5, 1.9)
    r, z0, rho = rng.uniform(0.18, 0.26), b.z(x, y), rng.uniform(0.2, 0.6)
    b.cylinder(x, y, z0 - 0.05, z0 + height - 0.25, r, label, inst, rho)
    b.ellipsoid(x, y, z0 + height - 0.12, 0.1, 0.1, 0.13, label, inst, rho)


def _cyclist(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, yaw: float, label: int) -> None:
    inst = b.new_instance()
    z0, rho = b.z(x, y), rng.uniform(0.2, 0.6)
    b.box(x, y, z0 + 0.05, 1.75, 0.12, 0.95, yaw, label, inst, rho)  # bicycle (wheels and frame)
    b.cylinder(x, y, z0 + 0.9, z0 + 1.5, 0.2, label, inst, rho)  # rider's torso
    b.ellipsoid(x, y, z0 + 1.65, 0.1, 0.1, 0.13, label, inst, rho)


def _bicycle(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, yaw: float) -> None:
    b.box(x, y, b.z(x, y), 1.7, 0.1, 1.0, yaw, Label.BICYCLE, b.new_instance(), rng.uniform(0.2, 0.5))


def _tree(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, big: float = 1.0) -> None:
    z0 = b.z(x, y)
    trunk_h, trunk_r = rng.uniform(1.8, 3.5) * big, rng.uniform(0.1, 0.3) * big
    crown_r, crown_h = rng.uniform(1.5, 3.2) * big, rng.uniform(1.5, 3.0) * big
    b.cylinder(x, y, z0 - 0.2, z0 + trunk_h + 0.3, trunk_r, Label.TRUNK, 0, rng.uniform(0.3, 0.5))
    b.ellipsoid(
        x,
        y,
        z0 + trunk_h + crown_h * 0.8,
        crown_r,
        crown_r * rng.uniform(0.85, 1.15),
        crown_h,
        Label.VEGETATION,
        0,
        rng.uniform(0.4, 0.7),
    )


def _bush(b: SceneBuilder, rng: np.random.Generator, x: float, y: float) -> None:
    r = rng.uniform(0.4, 1.5)
    b.ellipsoid(
        x,
        y,
        b.z(x, y) + 0.3 * r,
        r * rng.uniform(0.8, 1.6),
        r,
        r * rng.uniform(0.6, 1.0),
        Label.VEGETATION,
        0,
        rng.uniform(0.4, 0.7),
    )


def _grass(b: SceneBuilder, rng: np.random.Generator, x: float, y: float) -> None:
    a = rng.uniform(2.0, 6.0)
    b.ellipsoid(
        x,
        y,
        b.z(x, y) - 0.05,
        a,
        a * rng.uniform(0.5, 1.0),
        rng.uniform(0.12, 0.3),
        Label.TERRAIN,
        0,
        rng.uniform(0.35, 0.55),
    )


def _pole(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, sign: bool, yaw: float) -> None:
    z0 = b.z(x, y)
    height = rng.uniform(2.6, 3.2) if sign else rng.uniform(4.5, 9.0)
    b.cylinder(
        x,
        y,
        z0 - 0.1,
        z0 + height,
        rng.uniform(0.04, 0.08) if sign else rng.uniform(0.08, 0.16),
        Label.POLE,
        0,
        rng.uniform(0.3, 0.6),
    )
    if sign:
        size = rng.uniform(0.5, 0.9)
        b.box(
            x + 0.07 * math.cos(yaw),
            y + 0.07 * math.sin(yaw),
            z0 + height - size,
            0.04,
            size,
            size,
            yaw,
            Label.TRAFFIC_SIGN,
            0,
            0.9,
        )  # retro-reflective sheeting


def _urban(seed: int | tuple[int, ...]) -> Scene:
    rng = np.random.default_rng(seed)
    b = SceneBuilder(
        "urban",
        seed,
        ground=(0.0, *rng.uniform(-0.012, 0.012, 2)),
        ground_label=Label.TERRAIN,
        ground_reflectivity=0.35,
    )
    theta = rng.uniform(-0.35, 0.35)  # street direction
    ct, st = math.cos(theta), math.sin(theta)

    def place(u: float, v: float) -> tuple[float, float]:
        return u * ct - v * st, u * st + v * ct

    half_len = 130.0
    lanes = int(rng.integers(2, 5))
    lane_w = 3.5
    parking = rng.random() < 0.7
    park_w = 2.4 if parking else 0.0
    ego_lane = int(rng.integers(0, lanes))
    # the road spans v in [v_right, v_left]; the ego stands in the middle of lane `ego_lane` (v = 0)
    v_right = -(ego_lane + 0.5) * lane_w - park_w
    v_left = v_right + lanes * lane_w + 2 * park_w
    v_mid = (v_right + v_left) / 2
    cu, cv = place(0.0, v_mid)
    b.region(cu, cv, half_len, (v_left - v_right) / 2, theta, Label.ROAD, 0.12)
    if parking:
        for v_edge in (v_right + park_w / 2, v_left - park_w / 2):
            b.region(*place(0.0, v_edge), half_len, park_w / 2, theta, Label.PARKING, 0.15)
    for k in range(1, lanes):  # lane lines: bright paint, still "road"
        b.region(*place(0.0, v_right + park_w + k * lane_w), half_len, 0.07, theta, Label.ROAD, 0.6)
    cross_u = rng.uniform(-50.0, 70.0) if rng.random() < 0.5 else None
    cross_w = rng.uniform(7.0, 11.0)
    if cross_u is not None:
        b.region(*place(cross_u, 0.0), cross_w / 2, half_len, theta, Label.ROAD, 0.12)

    def clear_of_cross(u0: float, u1: float, margin: float = 0.0) -> list[tuple[float, float]]:
        """Pieces of [u0, u1] outside the cross street."""
        if cross_u is None:
            return [(u0, u1)]
        a, c = cross_u - cross_w / 2 - margin, cross_u + cross_w / 2 + margin
        return [(p, q) for p, q in ((u0, min(u1, a)), (max(u0, c), u1)) if q - p > 0.5]

    for side in (-1, 1):
        edge = v_left if side > 0 else v_right
        walk_w, curb = rng.uniform(2.0, 5.0), rng.uniform(0.10, 0.20)
        walk_v = edge + side * walk_w / 2
        for u0, u1 in clear_of_cross(-half_len, half_len):
            # slabs of <= 20 m: short primitives keep the culling windows small
            cuts = np.linspace(u0, u1, math.ceil((u1 - u0) / 20.0) + 1)
            for p, q in itertools.pairwise(cuts):
                x, y = place((p + q) / 2, walk_v)
                b.box(x, y, b.z(x, y), q - p, walk_w, curb, theta, Label.SIDEWALK, 0, 0.25, sink=0.6)
        outer = edge + side * walk_w
        # property line: buildings, with fences, walls, hedges and trees in the gaps
        u = -half_len
        while u < half_len:
            length = rng.uniform(8.0, 30.0)
            setback = rng.uniform(0.5, 8.0)
            depth = rng.uniform(8.0, 20.0)
            if rng.random() < 0.75 and clear_of_cross(u, u + length, 2.0) == [(u, u + length)]:
                x, y = place(u + length / 2, outer + side * (setback + depth / 2))
                b.box(
                    x,
                    y,
                    b.z(x, y),
                    length,
                    depth,
                    rng.uniform(4.0, 20.0),
                    theta + rng.normal(0, 0.02),
                    Label.BUILDING,
                    0,
                    rng.uniform(0.2, 0.6),
                    sink=2.0,
                )
                for _ in range(int(rng.integers(0, 4))):  # front-garden shrubs and hedges
                    _bush(
                        b,
                        rng,
                        *place(u + rng.uniform(0, length), outer + side * setback * rng.uniform(0.2, 0.8)),
                    )
            else:
                for p, q in clear_of_cross(u, u + length, 1.0):
                    kind = rng.random()
                    x, y = place((p + q) / 2, outer + side * setback)
                    if kind < 0.35:
                        b.box(
                            x,
                            y,
                            b.z(x, y),
                            q - p,
                            rng.uniform(0.04, 0.1),
                            rng.uniform(1.0, 2.2),
                            theta,
                            Label.FENCE,
                            0,
                            rng.uniform(0.3, 0.6),
                            sink=0.5,
                        )
                    elif kind < 0.5:
                        height = rng.uniform(0.6, 3.0)
                        b.box(
                            x,
                            y,
                            b.z(x, y),
                            q - p,
                            rng.uniform(0.2, 0.4),
                            height,
                            theta,
                            Label.FENCE if height < 1.3 else Label.OTHER_STRUCTURE,
                            0,
                            rng.uniform(0.3, 0.6),
                            sink=0.5,
                        )
                    else:
                        for _ in range(int(rng.integers(2, 6))):
                            _tree(
                                b,
                                rng,
                                *place(rng.uniform(p, q), outer + side * rng.uniform(1.0, setback + 6)),
                            )
                    if rng.random() < 0.5:
                        _grass(b, rng, *place(rng.uniform(p, q), outer + side * rng.uniform(1.0, 6.0)))
            u += length + rng.uniform(0.5, 12.0)
        # street furniture on the sidewalk: poles, signs, trees, pedestrians, parked bicycles
        u = -half_len + rng.uniform(0, 20)
        while u < half_len:
            if clear_of_cross(u, u + 0.1, 1.5):
                x, y = place(u, edge + side * rng.uniform(0.4, 0.8))
                _pole(b, rng, x, y, sign=rng.random() < 0.35, yaw=theta + math.pi / 2)
            u += rng.uniform(12.0, 35.0)
        u = -half_len + rng.uniform(0, 10)
        while u < half_len:
            if clear_of_cross(u - 3, u + 3, 1.0) == [(u - 3, u + 3)]:
                _tree(b, rng, *place(u, edge + side * rng.uniform(1.0, max(1.2, walk_w - 0.8))), big=0.9)
            u += rng.uniform(7.0, 25.0)
        for _ in range(int(rng.integers(2, 9))):
            x, y = place(rng.uniform(-60, 60), edge + side * rng.uniform(0.5, walk_w - 0.3))
            if math.hypot(x, y) > 3.0:
                _person(b, rng, x, y, Label.MOVING_PERSON if rng.random() < 0.6 else Label.PERSON)
        for _ in range(int(rng.integers(0, 3))):
            _bicycle(b, rng, *place(rng.uniform(-40, 40), outer - side * 0.5), theta + rng.normal(0, 0.2))

    def free(u: float, v: float, ru: float) -> bool:
        """Vehicles (half length ru) keep a gap of >= 4 m to the ego vehicle (half length 2.5 m) in its lane
        and do not stand right beside it in the next lanes."""
        if abs(v) < 2.5:
            return abs(u) > ru + 6.5
        return abs(v) > 6.0 or abs(u) > ru + 3.0

    # parked vehicles in the parking lanes (or at the kerb)
    for side in (-1, 1):
        v = (v_left - park_w / 2 - 0.2) if side > 0 else (v_right + park_w / 2 + 0.2)
        if not parking:
            v = v_left - 1.1 if side > 0 else v_right + 1.1
        u = -half_len * 0.7 + rng.uniform(0, 8)
        while u < half_len * 0.7:
            if (
                rng.random() < 0.45
                and clear_of_cross(u - 3, u + 3, 1.0) == [(u - 3, u + 3)]
                and free(u, v, 2.5)
            ):
                kind = rng.random()
                x, y = place(u, v)
                yaw = theta + (math.pi if side > 0 else 0.0) + rng.normal(0, 0.03)
                if kind < 0.88:
                    _car(b, rng, x, y, yaw, Label.CAR)
                elif kind < 0.96:
                    _truck(b, rng, x, y, yaw, Label.TRUCK)
                else:
                    _bus(b, rng, x, y, yaw, Label.BUS)
            u += rng.uniform(5.5, 9.0) * (1.0 if parking else 2.5)
    # traffic in the lanes
    for lane in range(lanes):
        v = v_right + park_w + (lane + 0.5) * lane_w
        direction = 1.0 if v >= -0.1 - (lanes - 1) * lane_w / 2 + v_mid else -1.0
        u = -90.0 + rng.uniform(0, 20)
        while u < 90.0:
            if rng.random() < 0.2 and free(u, v, 5.0):
                x, y = place(u, v + rng.normal(0, 0.2))
                yaw = theta + (0.0 if direction > 0 else math.pi) + rng.normal(0, 0.02)
                kind = rng.random()
                if kind < 0.8:
                    _car(b, rng, x, y, yaw, Label.MOVING_CAR)
                elif kind < 0.9:
                    _truck(b, rng, x, y, yaw, Label.MOVING_TRUCK)
                elif kind < 0.95:
                    _bus(b, rng, x, y, yaw, Label.MOVING_BUS)
                else:
                    _cyclist(b, rng, x, y, yaw, Label.MOVING_BICYCLIST)
            u += rng.uniform(10.0, 30.0)
    for _ in range(int(rng.integers(0, 3))):  # cyclists at the kerb
        u, v = rng.uniform(-50, 50), (v_left - 0.6 if rng.random() < 0.5 else v_right + 0.6)
        if free(u, v, 1.0):
            _cyclist(b, rng, *place(u, v), theta, Label.BICYCLIST)
    return b.build()


def _offroad(seed: int | tuple[int, ...]) -> Scene:
    rng = np.random.default_rng(seed)
    b = SceneBuilder(
        "offroad",
        seed,
        ground=(0.0, *rng.uniform(-0.04, 0.04, 2)),
        ground_label=Label.TERRAIN,
        ground_reflectivity=0.3,
    )
    # a dirt path through the origin (the vehicle stands on it) and a few side paths
    heading = rng.uniform(-math.pi, math.pi)
    for start_sign in (1.0, -1.0):
        x, y, h = 0.0, 0.0, heading if start_sign > 0 else heading + math.pi
        for _ in range(5):
            seg = rng.uniform(15.0, 35.0)
            b.region(
                x + seg / 2 * math.cos(h),
                y + seg / 2 * math.sin(h),
                seg / 2 + 1.0,
                rng.uniform(1.2, 2.0),
                h,
                Label.OTHER_GROUND,
                0.22,
            )
            x, y = x + seg * math.cos(h), y + seg * math.sin(h)
            h += rng.normal(0, 0.3)
    for _ in range(int(rng.integers(0, 3))):
        ang, dist = rng.uniform(-math.pi, math.pi), rng.uniform(10, 60)
        b.region(
            dist * math.cos(ang),
            dist * math.sin(ang),
            rng.uniform(15, 40),
            rng.uniform(0.8, 1.5),
            rng.uniform(-math.pi, math.pi),
            Label.OTHER_GROUND,
            0.22,
        )

    def away(min_dist: float, max_dist: float) -> tuple[float, float]:
        """A random spot at a distance in [min_dist, max_dist] of the origin, off the main path's axis."""
        while True:
            ang, dist = rng.uniform(-math.pi, math.pi), math.sqrt(rng.uniform(min_dist**2, max_dist**2))
            x, y = dist * math.cos(ang), dist * math.sin(ang)
            across = abs(-x * math.sin(heading) + y * math.cos(heading))
            if across > 2.5 or dist > 40:
                return x, y

    # uneven terrain: buried flat ellipsoids (hills and mounds)
    for _ in range(int(rng.integers(6, 14))):
        a, c = rng.uniform(6.0, 25.0), rng.uniform(0.6, 3.0)
        x, y = away(a + 4.0, 110.0)
        b.ellipsoid(
            x,
            y,
            b.z(x, y) - rng.uniform(0.55, 0.85) * c,
            a,
            a * rng.uniform(0.5, 1.0),
            c,
            Label.TERRAIN,
            0,
            rng.uniform(0.25, 0.4),
        )
    for _ in range(int(rng.integers(25, 50))):
        _tree(b, rng, *away(4.0, 70.0), big=rng.uniform(0.8, 1.4))
    for _ in range(int(rng.integers(25, 50))):
        _bush(b, rng, *away(3.0, 50.0))
    for _ in range(int(rng.integers(8, 16))):
        _grass(b, rng, *away(3.0, 40.0))
    for _ in range(int(rng.integers(0, 3))):  # sheds, huts
        x, y = away(15.0, 80.0)
        yaw = rng.uniform(-math.pi, math.pi)
        b.box(
            x,
            y,
            b.z(x, y),
            rng.uniform(4, 12),
            rng.uniform(3, 8),
            rng.uniform(2.5, 6),
            yaw,
            Label.BUILDING,
            0,
            rng.uniform(0.2, 0.5),
            sink=1.5,
        )
        if rng.random() < 0.5:
            fx, fy = x + 8 * math.cos(yaw + 1.2), y + 8 * math.sin(yaw + 1.2)
            b.box(
                fx,
                fy,
                b.z(fx, fy),
                rng.uniform(8, 25),
                0.06,
                rng.uniform(1.0, 1.6),
                yaw,
                Label.FENCE,
                0,
                0.4,
                sink=0.5,
            )
    for _ in range(int(rng.integers(1, 7))):
        _person(b, rng, *away(3.0, 30.0), Label.PERSON if rng.random() < 0.5 else Label.MOVING_PERSON)
    for _ in range(int(rng.integers(0, 2))):
        x, y = away(8.0, 40.0)
        _car(b, rng, x, y, rng.uniform(-math.pi, math.pi), Label.CAR)
    return b.build()


_GENERATORS: dict[str, Callable[[int | tuple[int, ...]], Scene]] = {"urban": _urban, "offroad": _offroad}
SCENE_KINDS: tuple[str, ...] = tuple(_GENERATORS)


def generate_scene(kind: str = "urban", seed: int | tuple[int, ...] = 0) -> Scene:
    """A procedural scene of ``kind`` (``"urban"`` or ``"offroad"``), a pure function of ``seed``.

    ``seed`` is anything ``np.random.default_rng`` accepts as entropy (an int >= 0 or a tuple of them).
    """
    if kind not in _GENERATORS:
        raise ConfigError(f"unknown scene '{kind}'; choose one of {', '.join(SCENE_KINDS)}")
    return _GENERATORS[kind](seed)
