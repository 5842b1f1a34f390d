"""People in the simulated scenes: an articulated silhouette (legs apart, a torso broader than a leg),
one instance per person, and the streets' pedestrians near the sensor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphnet.data.sensors import Mount, SensorProfile
from sphnet.data.simulate import (
    Label,
    SceneBuilder,
    cast_grid,
    generate_scene,
    make_rays,
    objects,
    scan_scene,
)

# one horizontal beam, 0.05 deg per column: about 9 mm between rays 10 m ahead
RING = SensorProfile(name="ring", elevation_deg=(0.0,), columns=7200, max_range=100.0, min_range=0.5)
AHEAD_M = 10.0
SEEDS = range(12)


def _person(seed: int, label: int, heading: float) -> tuple[SceneBuilder, float]:
    """A person 10 m ahead (+x) on flat ground; returns the builder and the top of the head."""
    b = SceneBuilder("test", 0)
    objects.person(b, np.random.default_rng(seed), AHEAD_M, 0.0, label, heading)
    center, half, _ = b.build().bounding_boxes()
    return b, float((center[:, 2] + half[:, 2]).max())


def _runs_ahead(b: SceneBuilder, z: float) -> list[tuple[int, int]]:
    """[first, last] column of each run of consecutive hits of the ring at height ``z`` (ahead: columns
    around 0, which wrap)."""
    t, _ = cast_grid(b.build(), make_rays(RING, Mount(z=z)))
    hit = np.roll(np.isfinite(t[0]), RING.columns // 2)  # column 0 (straight ahead) moves to the middle
    edges = np.flatnonzero(np.diff(np.r_[0, hit.astype(np.int8), 0]))
    return [(int(a), int(c) - 1) for a, c in zip(edges[::2], edges[1::2], strict=True)]


@pytest.mark.parametrize("seed", SEEDS)
def test_standing_person_facing_the_sensor_shows_two_legs_and_a_broader_torso(seed):
    b, top = _person(seed, Label.PERSON, heading=math.pi)  # facing the sensor: the legs side by side
    assert 1.0 <= top <= 2.0
    legs = _runs_ahead(b, 0.25 * top)
    torso = _runs_ahead(b, 0.7 * top)
    assert len(legs) == 2, f"knee height {0.25 * top:.2f} m: {legs}"
    widths = [last - first + 1 for first, last in legs]
    span = torso[-1][1] - torso[0][0] + 1  # torso and arms
    assert span > 2 * max(widths)


@pytest.mark.parametrize("seed", SEEDS)
def test_walking_person_seen_from_the_side_has_the_legs_apart_in_stride(seed):
    b, top = _person(seed, Label.MOVING_PERSON, heading=math.pi / 2)  # walking across the line of sight
    gap = np.diff(np.ravel(_runs_ahead(b, 0.25 * top)))[1::2]  # columns between the runs
    assert len(gap) == 1 and gap[0] > 1
    standing, _ = _person(seed, Label.PERSON, heading=math.pi / 2)  # legs side by side: one behind the other
    assert len(_runs_ahead(standing, 0.25 * top)) == 1


def test_every_part_of_a_person_is_one_instance_with_its_label():
    b = SceneBuilder("test", 0)
    rng = np.random.default_rng(0)
    objects.person(b, rng, 5.0, 0.0, Label.MOVING_PERSON)
    objects.person(b, rng, -5.0, 0.0, Label.PERSON)
    scene = b.build()
    labels, instances = scene.label[1:], scene.instance[1:]  # primitive 0 is the ground
    parts = {int(i): set(labels[instances == i].tolist()) for i in np.unique(instances)}
    assert len(parts) == 2 and 0 not in parts  # one instance id per person, no stuff
    assert sorted(map(tuple, parts.values())) == [(Label.PERSON,), (Label.MOVING_PERSON,)]
    assert all(np.sum(instances == i) == 6 for i in parts)  # two legs, two arms, the torso, the head


def test_the_streets_show_people_near_the_sensor():
    """Pooled over 8 urban scenes seen by an HDL-64E, most person points lie within 25 m."""
    ranges = []
    for seed in range(8):
        scan = scan_scene(generate_scene("urban", seed), "hdl64e")
        person = np.isin(scan.semantic, (Label.PERSON, Label.MOVING_PERSON))
        ranges.append(np.linalg.norm(scan.points[person, :2], axis=1))
    near = np.concatenate(ranges)
    assert len(near) > 8 * 200
    assert np.mean(near < 25.0) > 0.5
