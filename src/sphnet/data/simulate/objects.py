"""Object templates of the procedural scenes: vehicles, people, vegetation, street furniture (metres).

Each template adds the primitives of one object standing on the ground of a :class:`SceneBuilder` and
draws its random sizes and reflectivities from ``rng`` in a fixed order (part of what a scene seed
means: reordering the draws changes every scene, see ``tests/data/test_simulate_pinned.py``). Objects
with a heading take a :class:`Pose`; ``label`` is the raw id of the whole object where it varies (parked
or moving, say). Things get one instance id each, stuff (vegetation, poles, terrain) instance 0.

Vegetation is porous (:class:`~sphnet.data.simulate.primitives.PorousKind`): crowns, bushes, hedges and
grass are volumes in which a ray is hit at an exponential free path, so their returns scatter in depth and
some rays pass through gaps, as with real foliage. Free paths: ``1 / (G LAD)`` with ``G = 0.5`` (random
leaf angles) and leaf area densities of about 1-4 m^2/m^3 in tree crowns, 3-8 in clipped hedges and dense
shrubs, and more in grass (see :class:`~sphnet.data.simulate.primitives.PorousKind`). A lidar beam is not
a ray: its footprint (a few cm at 10-20 m for 2-3 mrad of divergence) returns as soon as the leaves in it
reflect enough light, so its effective free path is shorter than the leaf area alone gives, by a factor
that depends on leaf size, beam and detector. The foliage templates therefore draw their free paths
log-uniformly (:func:`foliage_free_path`) from ranges that reach down to dense foliage (0.08-0.15 m), which
brings the median depth spread of the simulated HDL-64E cells of raw class vegetation at bandwidth 128 from
1.7 m to 0.7 m, the real SemanticKITTI frames' (docs/models/sphnet_hr128_spread_sim2.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sphnet.data.simulate.scene import Label, Pose, SceneBuilder, Size, Surface

__all__ = [
    "VehicleTemplate",
    "bicycle",
    "bus",
    "bush",
    "car",
    "cyclist",
    "fence",
    "foliage_free_path",
    "grass",
    "hedge",
    "person",
    "pole",
    "tree",
    "truck",
    "van",
]

#: A template that places one vehicle (or rider) of raw label ``label`` at a pose.
VehicleTemplate = Callable[[SceneBuilder, np.random.Generator, Pose, int], None]

# car body types: (length, width, body height, cabin height, cabin length / length) ranges
_CAR_TYPES: tuple[tuple[tuple[float, float], ...], ...] = (
    ((3.6, 4.2), (1.65, 1.8), (0.55, 0.7), (0.45, 0.6), (0.5, 0.65)),  # compact / hatchback
    ((4.3, 4.95), (1.75, 1.9), (0.55, 0.7), (0.42, 0.55), (0.45, 0.55)),  # saloon / estate
    ((4.4, 5.0), (1.8, 2.0), (0.75, 0.95), (0.6, 0.8), (0.55, 0.7)),  # SUV
)


def _along(pose: Pose, d: float) -> tuple[float, float]:
    """(x, y) ``d`` metres ahead of the pose along its heading."""
    return pose.x + d * math.cos(pose.yaw), pose.y + d * math.sin(pose.yaw)


def car(b: SceneBuilder, rng: np.random.Generator, pose: Pose, label: int) -> None:
    """A compact, saloon or SUV: body box on its wheels' clearance and a narrower cabin box on top, shifted
    back along the heading."""
    inst = b.new_instance()
    lengths, widths, bodies, cabins, cabin_frac = _CAR_TYPES[int(rng.integers(len(_CAR_TYPES)))]
    length, width = rng.uniform(*lengths), rng.uniform(*widths)
    clearance, body = rng.uniform(0.15, 0.25), rng.uniform(*bodies)
    rho = float(rng.choice([0.05, 0.1, 0.3, 0.5, 0.7]))  # dark paint is a common cause of ray drop
    paint = Surface(label, inst, rho)
    z0 = b.z(pose.x, pose.y)
    b.box(pose=pose, z0=z0 + clearance, size=Size(length, width, body), surface=paint)
    cabin, frac = rng.uniform(*cabins), rng.uniform(*cabin_frac)
    shift = rng.uniform(-0.05, 0.2) * length
    b.box(
        pose=Pose(*_along(pose, -shift), pose.yaw),
        z0=z0 + clearance + body,
        size=Size(frac * length, 0.92 * width, cabin),
        surface=paint,
    )


def van(b: SceneBuilder, rng: np.random.Generator, pose: Pose, label: int) -> None:
    """A delivery van or minibus: a tall box and a short bonnet box in front of it."""
    inst = b.new_instance()
    length, width, height = rng.uniform(4.8, 6.2), rng.uniform(1.9, 2.1), rng.uniform(1.9, 2.6)
    z0, rho = b.z(pose.x, pose.y), rng.uniform(0.3, 0.8)
    paint = Surface(label, inst, rho)
    bonnet = rng.uniform(0.6, 1.0)
    b.box(
        pose=Pose(*_along(pose, -bonnet / 2), pose.yaw),
        z0=z0 + 0.2,
        size=Size(length - bonnet, width, height - 0.2),
        surface=paint,
    )
    b.box(
        pose=Pose(*_along(pose, (length - bonnet) / 2), pose.yaw),
        z0=z0 + 0.2,
        size=Size(bonnet, width, rng.uniform(0.7, 0.95)),
        surface=paint,
    )


def truck(b: SceneBuilder, rng: np.random.Generator, pose: Pose, label: int) -> None:
    """Cab box at the front (+heading) and a taller cargo box behind it."""
    inst = b.new_instance()
    length, width, height = rng.uniform(6.5, 10.0), rng.uniform(2.3, 2.55), rng.uniform(3.0, 3.8)
    z0, rho = b.z(pose.x, pose.y), rng.uniform(0.3, 0.8)
    paint = Surface(label, inst, rho)
    cab = 2.2
    b.box(
        pose=Pose(*_along(pose, (length - cab) / 2), pose.yaw),
        z0=z0 + 0.4,
        size=Size(cab, width, 2.6),
        surface=paint,
    )
    b.box(
        pose=Pose(*_along(pose, -cab / 2), pose.yaw),
        z0=z0 + 0.9,
        size=Size(length - cab - 0.2, width, height - 0.9),
        surface=paint,
    )


def bus(b: SceneBuilder, rng: np.random.Generator, pose: Pose, label: int) -> None:
    """One box."""
    inst = b.new_instance()
    length = rng.uniform(10.5, 13.0)
    height = rng.uniform(2.8, 3.1)
    rho = rng.uniform(0.4, 0.8)
    b.box(
        pose=pose,
        z0=b.z(pose.x, pose.y) + 0.3,
        size=Size(length, 2.55, height),
        surface=Surface(label, inst, rho),
    )


def person(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, label: int) -> None:
    """Body cylinder and head ellipsoid."""
    inst = b.new_instance()
    height = rng.uniform(1.5, 1.9)
    r, z0, rho = rng.uniform(0.18, 0.26), b.z(x, y), rng.uniform(0.2, 0.6)
    skin = Surface(label, inst, rho)
    b.cylinder(x=x, y=y, z0=z0 - 0.05, z1=z0 + height - 0.25, radius=r, surface=skin)
    b.ellipsoid(center=(x, y, z0 + height - 0.12), axes=(0.1, 0.1, 0.13), surface=skin)


def cyclist(b: SceneBuilder, rng: np.random.Generator, pose: Pose, label: int) -> None:
    """Bicycle box (wheels and frame), rider's torso cylinder and head ellipsoid, one instance."""
    inst = b.new_instance()
    z0, rho = b.z(pose.x, pose.y), rng.uniform(0.2, 0.6)
    skin = Surface(label, inst, rho)
    b.box(pose=pose, z0=z0 + 0.05, size=Size(1.75, 0.12, 0.95), surface=skin)
    b.cylinder(x=pose.x, y=pose.y, z0=z0 + 0.9, z1=z0 + 1.5, radius=0.2, surface=skin)
    b.ellipsoid(center=(pose.x, pose.y, z0 + 1.65), axes=(0.1, 0.1, 0.13), surface=skin)


def bicycle(b: SceneBuilder, rng: np.random.Generator, pose: Pose) -> None:
    """A parked bicycle: one thin box."""
    inst = b.new_instance()
    b.box(pose=pose, size=Size(1.7, 0.1, 1.0), surface=Surface(Label.BICYCLE, inst, rng.uniform(0.2, 0.5)))


def _foliage(rng: np.random.Generator) -> Surface:
    return Surface(Label.VEGETATION, 0, rng.uniform(0.4, 0.7))


def foliage_free_path(rng: np.random.Generator, shortest: float, longest: float) -> float:
    """A free path in metres drawn log-uniformly from [shortest, longest]: exp(U(ln shortest, ln longest)),
    one uniform draw (module docstring)."""
    return math.exp(rng.uniform(math.log(shortest), math.log(longest)))


def tree(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, big: float = 1.0) -> None:
    """Trunk cylinder and an irregular porous crown: a main ellipsoid and 1 to 3 smaller ones around its
    rim (free path 0.15-1.2 m); ``big`` scales every size."""
    z0 = b.z(x, y)
    trunk_h, trunk_r = rng.uniform(1.5, 3.0) * big, rng.uniform(0.08, 0.25) * big
    crown_r, crown_h = rng.uniform(1.8, 3.5) * big, rng.uniform(1.5, 3.0) * big
    bark = Surface(Label.TRUNK, 0, rng.uniform(0.3, 0.5))
    b.cylinder(x=x, y=y, z0=z0 - 0.2, z1=z0 + trunk_h + 0.5 * crown_h, radius=trunk_r, surface=bark)
    leaves, free_path = _foliage(rng), foliage_free_path(rng, 0.15, 1.2)
    cz = z0 + trunk_h + crown_h * 0.6  # the crown reaches 0.4 crown_h below the trunk's top
    crown_y = crown_r * rng.uniform(0.85, 1.15)
    b.porous_ellipsoid(
        center=(x, y, cz), axes=(crown_r, crown_y, crown_h), free_path=free_path, surface=leaves
    )
    for _ in range(int(rng.integers(1, 4))):
        ang, s = rng.uniform(-math.pi, math.pi), rng.uniform(0.35, 0.6)
        off, dz = rng.uniform(0.5, 0.9), rng.uniform(-0.4, 0.5) * crown_h
        center = (x + off * crown_r * math.cos(ang), y + off * crown_y * math.sin(ang), cz + dz)
        axes = (s * crown_r, s * crown_r * rng.uniform(0.8, 1.2), s * crown_h * rng.uniform(0.8, 1.3))
        b.porous_ellipsoid(center=center, axes=axes, free_path=free_path, surface=leaves)


def bush(b: SceneBuilder, rng: np.random.Generator, x: float, y: float, big: float = 1.0) -> None:
    """One to three porous ellipsoids partly in the ground (free path 0.1-0.6 m)."""
    leaves, free_path = _foliage(rng), foliage_free_path(rng, 0.1, 0.6)
    for k in range(int(rng.integers(1, 4))):
        r = rng.uniform(0.4, 1.4) * big
        ax, az = r * rng.uniform(0.8, 1.6), r * rng.uniform(0.6, 1.0)
        dx, dy = (0.0, 0.0) if k == 0 else (rng.uniform(-1.0, 1.0) * r, rng.uniform(-1.0, 1.0) * r)
        center = (x + dx, y + dy, b.z(x + dx, y + dy) + 0.3 * r)
        b.porous_ellipsoid(center=center, axes=(ax, r, az), free_path=free_path, surface=leaves)


def hedge(
    b: SceneBuilder,
    rng: np.random.Generator,
    pose: Pose,
    length: float,
    height: tuple[float, float] = (1.2, 2.8),
    depth: tuple[float, float] = (0.6, 1.4),
    lift: float = 0.0,
) -> None:
    """A clipped hedge or shrub strip ``length`` long centred at the pose along its heading, standing
    ``lift`` metres above the ground (on a kerb, say): porous slab sections of 3 to 8 m, one depth and
    height per hedge drawn from the ranges (+-0.15 m height per section), free path 0.08-0.45 m."""
    deep, high = rng.uniform(*depth), rng.uniform(*height)
    leaves, free_path = _foliage(rng), foliage_free_path(rng, 0.08, 0.45)
    n = max(1, math.ceil(length / rng.uniform(3.0, 8.0)))
    for k in range(n):
        mid = (k + 0.5) / n * length - length / 2
        section = Size(length / n, deep, max(0.2, high + rng.uniform(-0.15, 0.15)))
        at = Pose(*_along(pose, mid), pose.yaw)
        z0 = b.z(at.x, at.y) + lift
        b.porous_slab(pose=at, size=section, free_path=free_path, surface=leaves, z0=z0, sink=0.1)


def grass(b: SceneBuilder, rng: np.random.Generator, pose: Pose, size: Size, lift: float = 0.0) -> None:
    """A patch of lawn or tall grass (terrain): a porous layer ``size`` (height 0.05-0.6 m typical)
    ``lift`` metres above the ground (on a kerb, say), free path 0.05-0.25 m, reaching 5 cm below so the
    two meet."""
    blades = Surface(Label.TERRAIN, 0, rng.uniform(0.35, 0.55))
    z0 = b.z(pose.x, pose.y) + lift
    b.porous_slab(pose=pose, size=size, free_path=rng.uniform(0.05, 0.25), surface=blades, z0=z0, sink=0.05)


def fence(b: SceneBuilder, rng: np.random.Generator, pose: Pose, length: float) -> None:
    """A fence ``length`` long along the pose's heading, 0.9-2.0 m high: a solid board fence, or a mesh
    fence that most rays pass (a 5 cm porous layer with a free path of 0.1 m: about 60 % pass it head-on)."""
    height = rng.uniform(0.9, 2.0)
    surface = Surface(Label.FENCE, 0, rng.uniform(0.3, 0.6))
    if rng.random() < 0.75:
        b.box(pose=pose, size=Size(length, rng.uniform(0.03, 0.08), height), surface=surface, sink=0.5)
    else:
        b.porous_slab(pose=pose, size=Size(length, 0.05, height), free_path=0.1, surface=surface, sink=0.1)


def pole(b: SceneBuilder, rng: np.random.Generator, pose: Pose, sign: bool) -> None:
    """A lamp post, or a thinner sign post with a sign plate facing along ``pose.yaw``."""
    z0 = b.z(pose.x, pose.y)
    height = rng.uniform(2.6, 3.2) if sign else rng.uniform(4.5, 9.0)
    radius = rng.uniform(0.04, 0.08) if sign else rng.uniform(0.08, 0.16)
    metal = Surface(Label.POLE, 0, rng.uniform(0.3, 0.6))
    b.cylinder(x=pose.x, y=pose.y, z0=z0 - 0.1, z1=z0 + height, radius=radius, surface=metal)
    if sign:
        size = rng.uniform(0.5, 0.9)
        b.box(
            pose=Pose(*_along(pose, 0.07), pose.yaw),
            z0=z0 + height - size,
            size=Size(0.04, size, size),
            surface=Surface(Label.TRAFFIC_SIGN, 0, 0.9),  # retro-reflective sheeting
        )
