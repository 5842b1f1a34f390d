"""The offroad scene: a trail through meadows and woods on hilly terrain (RELLIS-3D / SemanticUSL-like).

:func:`generate` runs the steps in a fixed order, all drawing from one generator, so the order of the
steps and of the draws in each is part of what a seed means (``tests/data/test_simulate_pinned.py``):
a new step goes at the end to leave the primitives of the earlier steps unchanged. A step is a function
``(builder, rng, trail)``; :func:`spot` keeps things off the trail's axis at the origin.

Vegetation is porous (see :mod:`sphnet.data.simulate.objects`): tall grass and undergrowth are layers on
the ground, bushes and tree crowns volumes, so the terrain is seen through and among them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sphnet.data.simulate import objects
from sphnet.data.simulate.scene import Label, Pose, Scene, SceneBuilder, Size, Surface

__all__ = [
    "Trail",
    "dirt_paths",
    "generate",
    "hills",
    "meadows",
    "parked_cars",
    "sheds",
    "spot",
    "trail_verges",
    "undergrowth",
    "walkers",
    "woods",
]

PATH_REFLECTIVITY = 0.22  # dirt paths (raw label other-ground)


@dataclass(frozen=True)
class Trail:
    """The main trail through the origin: its heading there and its straight pieces (pose of the centre
    with the piece's heading, length, half width)."""

    heading: float
    pieces: tuple[tuple[Pose, float, float], ...]


def dirt_paths(b: SceneBuilder, rng: np.random.Generator) -> Trail:
    """A winding trail through the origin (the vehicle stands on it) and 0 to 2 side paths."""
    heading = rng.uniform(-math.pi, math.pi)
    pieces = []
    for start_sign in (1.0, -1.0):
        x, y, h = 0.0, 0.0, heading if start_sign > 0 else heading + math.pi
        for _ in range(5):
            seg = rng.uniform(15.0, 35.0)
            pose = Pose(x + seg / 2 * math.cos(h), y + seg / 2 * math.sin(h), h)
            half_width = rng.uniform(1.2, 2.0)
            b.region(
                pose=pose,
                half_length=seg / 2 + 1.0,
                half_width=half_width,
                label=Label.OTHER_GROUND,
                reflectivity=PATH_REFLECTIVITY,
            )
            pieces.append((pose, seg, half_width))
            x, y = x + seg * math.cos(h), y + seg * math.sin(h)
            h += rng.normal(0, 0.3)
    for _ in range(int(rng.integers(0, 3))):
        ang, dist = rng.uniform(-math.pi, math.pi), rng.uniform(10, 60)
        half_length, half_width = rng.uniform(15, 40), rng.uniform(0.8, 1.5)
        yaw = rng.uniform(-math.pi, math.pi)
        b.region(
            pose=Pose(dist * math.cos(ang), dist * math.sin(ang), yaw),
            half_length=half_length,
            half_width=half_width,
            label=Label.OTHER_GROUND,
            reflectivity=PATH_REFLECTIVITY,
        )
    return Trail(heading, tuple(pieces))


def spot(rng: np.random.Generator, heading: float, min_dist: float, max_dist: float) -> tuple[float, float]:
    """A random (x, y) at a distance in [min_dist, max_dist] of the origin (uniform in area), off the main
    path's axis (more than 2.5 m across it, or farther than 40 m)."""
    while True:
        ang, dist = rng.uniform(-math.pi, math.pi), math.sqrt(rng.uniform(min_dist**2, max_dist**2))
        x, y = dist * math.cos(ang), dist * math.sin(ang)
        across = abs(-x * math.sin(heading) + y * math.cos(heading))
        if across > 2.5 or dist > 40:
            return x, y


def hills(b: SceneBuilder, rng: np.random.Generator, trail: Trail) -> None:
    """Uneven terrain: 6 to 13 flat ellipsoids, mostly buried (hills and mounds)."""
    for _ in range(int(rng.integers(6, 14))):
        a, c = rng.uniform(6.0, 25.0), rng.uniform(0.6, 3.0)
        x, y = spot(rng, trail.heading, a + 4.0, 110.0)
        cz = b.z(x, y) - rng.uniform(0.55, 0.85) * c
        ay = a * rng.uniform(0.5, 1.0)
        b.ellipsoid(
            center=(x, y, cz), axes=(a, ay, c), surface=Surface(Label.TERRAIN, 0, rng.uniform(0.25, 0.4))
        )


def trail_verges(b: SceneBuilder, rng: np.random.Generator, trail: Trail) -> None:
    """Grass along both edges of every piece of the main trail (1 to 6 m wide, 0.1 to 0.7 m tall, on 80 %
    of the edges), starting 0.2 to 0.6 m beside the dirt."""
    for pose, length, half_width in trail.pieces:
        for side in (-1.0, 1.0):
            if rng.random() >= 0.8:
                continue
            width = rng.uniform(1.0, 6.0)
            off = side * (half_width + rng.uniform(0.2, 0.6) + width / 2)
            at = Pose(pose.x - off * math.sin(pose.yaw), pose.y + off * math.cos(pose.yaw), pose.yaw)
            objects.grass(b, rng, at, Size(length, width, rng.uniform(0.1, 0.7)))


def meadows(b: SceneBuilder, rng: np.random.Generator, trail: Trail) -> None:
    """8 to 20 patches of tall grass (5 to 30 m, 0.15 to 0.8 m tall) within 70 m, kept off the trail's
    axis near the origin."""
    for _ in range(int(rng.integers(8, 21))):
        x, y = spot(rng, trail.heading, 6.0, 70.0)
        across = abs(-x * math.sin(trail.heading) + y * math.cos(trail.heading))
        limit = math.inf if math.hypot(x, y) > 40 else 2 * (across - 2.5)  # off the axis near the origin
        size = Size(
            min(rng.uniform(5.0, 30.0), limit), min(rng.uniform(5.0, 30.0), limit), rng.uniform(0.15, 0.8)
        )
        objects.grass(b, rng, Pose(x, y, trail.heading), size)


def woods(b: SceneBuilder, rng: np.random.Generator, trail: Trail) -> None:
    """Scattered trees within 70 m and bushes within 50 m, then 1 to 3 belts of forest: a line of trees
    4 to 8 m apart, 30 to 80 m long, 15 to 60 m away, with bushes in between."""
    for _ in range(int(rng.integers(30, 60))):
        objects.tree(b, rng, *spot(rng, trail.heading, 4.0, 70.0), big=rng.uniform(0.8, 1.4))
    for _ in range(int(rng.integers(30, 60))):
        objects.bush(b, rng, *spot(rng, trail.heading, 3.0, 50.0), big=rng.uniform(0.8, 1.5))
    for _ in range(int(rng.integers(1, 4))):
        cx, cy = spot(rng, trail.heading, 15.0, 60.0)
        yaw, length = rng.uniform(-math.pi, math.pi), rng.uniform(30.0, 80.0)
        t = -length / 2
        while t < length / 2:
            dx, dy = rng.uniform(-3.0, 3.0), t
            x = cx + dy * math.cos(yaw) - dx * math.sin(yaw)
            y = cy + dy * math.sin(yaw) + dx * math.cos(yaw)
            objects.tree(b, rng, x, y, big=rng.uniform(0.9, 1.5))
            if rng.random() < 0.6:
                objects.bush(
                    b, rng, x + rng.uniform(-3, 3), y + rng.uniform(-3, 3), big=rng.uniform(0.8, 1.5)
                )
            t += rng.uniform(4.0, 8.0)


def undergrowth(b: SceneBuilder, rng: np.random.Generator, trail: Trail) -> None:
    """4 to 10 thickets of shrubs within 50 m: porous layers 3 to 15 m across, 0.5 to 1.8 m tall, free path
    0.1-0.8 m."""
    for _ in range(int(rng.integers(4, 11))):
        x, y = spot(rng, trail.heading, 6.0, 50.0)
        size = Size(rng.uniform(3.0, 15.0), rng.uniform(3.0, 15.0), rng.uniform(0.5, 1.8))
        leaves = Surface(Label.VEGETATION, 0, rng.uniform(0.4, 0.7))
        pose = Pose(x, y, rng.uniform(-math.pi, math.pi))
        b.porous_slab(
            pose=pose, size=size, free_path=objects.foliage_free_path(rng, 0.1, 0.8), surface=leaves, sink=0.1
        )


def sheds(b: SceneBuilder, rng: np.random.Generator, trail: Trail) -> None:
    """0 to 2 sheds or huts, half of them with a fence beside."""
    for _ in range(int(rng.integers(0, 3))):
        x, y = spot(rng, trail.heading, 15.0, 80.0)
        yaw = rng.uniform(-math.pi, math.pi)
        size = Size(rng.uniform(4, 12), rng.uniform(3, 8), rng.uniform(2.5, 6))
        wall = Surface(Label.BUILDING, 0, rng.uniform(0.2, 0.5))
        b.box(pose=Pose(x, y, yaw), size=size, surface=wall, sink=1.5)
        if rng.random() < 0.5:
            fence = Pose(x + 8 * math.cos(yaw + 1.2), y + 8 * math.sin(yaw + 1.2), yaw)
            objects.fence(b, rng, fence, rng.uniform(8, 25))


def walkers(b: SceneBuilder, rng: np.random.Generator, trail: Trail) -> None:
    """1 to 6 people within 30 m, standing or walking."""
    for _ in range(int(rng.integers(1, 7))):
        x, y = spot(rng, trail.heading, 3.0, 30.0)
        objects.person(b, rng, x, y, Label.PERSON if rng.random() < 0.5 else Label.MOVING_PERSON)


def parked_cars(b: SceneBuilder, rng: np.random.Generator, trail: Trail) -> None:
    """0 or 1 parked car within 40 m, any heading."""
    for _ in range(int(rng.integers(0, 2))):
        x, y = spot(rng, trail.heading, 8.0, 40.0)
        objects.car(b, rng, Pose(x, y, rng.uniform(-math.pi, math.pi)), Label.CAR)


def generate(seed: int | tuple[int, ...]) -> Scene:
    """The offroad scene of ``seed``: trails, hills, grass along the trail and in meadows, woods,
    undergrowth, sheds, people, cars (in this draw order)."""
    rng = np.random.default_rng(seed)
    b = SceneBuilder(
        "offroad",
        seed,
        ground=(0.0, *rng.uniform(-0.04, 0.04, 2)),
        ground_label=Label.TERRAIN,
        ground_reflectivity=0.3,
    )
    trail = dirt_paths(b, rng)
    hills(b, rng, trail)
    trail_verges(b, rng, trail)
    meadows(b, rng, trail)
    woods(b, rng, trail)
    undergrowth(b, rng, trail)
    sheds(b, rng, trail)
    walkers(b, rng, trail)
    parked_cars(b, rng, trail)
    return b.build()
