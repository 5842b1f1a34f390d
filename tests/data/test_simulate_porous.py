"""Porous foliage volumes: exponential free paths, depth spread, determinism, windowed == brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphnet.data.sensors import Mount, SensorProfile
from sphnet.data.simulate import (
    Label,
    Pose,
    SceneBuilder,
    SimulationOptions,
    Size,
    Surface,
    cast_grid,
    make_rays,
    scan_scene,
)
from sphnet.data.simulate.primitives import ray_uniform

IDEAL = SimulationOptions(noise=False, dropout=False, intensity_noise=0.0)
LEAVES = Surface(Label.VEGETATION, 0, 0.5)
WALL = Surface(Label.BUILDING, 0, 0.5)
# 40 beams 8 deg high, 0.1 deg apart in azimuth: thousands of rays through an object 20 m ahead
NARROW = SensorProfile(
    name="narrow", elevation_deg=tuple(np.linspace(4.0, -4.0, 40)), columns=3600, min_range=0.5
)
RING = SensorProfile(name="ring", elevation_deg=(0.0,), columns=20_000, min_range=0.1)  # one horizontal beam


def _crown_and_box(free_path: float = 0.6) -> SceneBuilder:
    """A porous crown 20 m ahead (+x) and a solid box of the same size 20 m behind (-x), no ground hits."""
    b = SceneBuilder("test", 0, ground=(-50.0, 0.0, 0.0))
    b.porous_ellipsoid(center=(20.0, 0.0, 0.0), axes=(3.0, 3.0, 3.0), free_path=free_path, surface=LEAVES)
    b.box(pose=Pose(-20.0, 0.0), size=Size(6.0, 6.0, 6.0), surface=WALL, z0=-3.0)
    return b


def test_returns_of_a_crown_spread_in_depth_far_more_than_those_of_a_solid_box():
    scan = scan_scene(_crown_and_box().build(), NARROW, Mount(z=0.0), IDEAL)
    crown, box = scan.range[scan.semantic == Label.VEGETATION], scan.range[scan.semantic == Label.BUILDING]
    assert len(crown) > 1000 and len(box) > 1000
    # the box face is flat (its depth varies by 20 (1 / cos a - 1) < 0.2 m over the face); the crown's
    # returns come from the whole first metres of foliage
    assert np.std(box) < 0.1
    assert np.std(crown) > 5 * np.std(box)
    assert np.percentile(crown, 90) - np.percentile(crown, 10) > 1.0


@pytest.mark.parametrize("free_path", [0.25, 0.8])
def test_depth_inside_a_volume_is_exponential_with_the_mean_free_path(free_path):
    """Horizontal rays entering a 12 m deep layer at x = 10: the depth ``t - t_in`` of the hit is
    exponential with mean ``free_path`` (mean and median within 5 and 8 % over ~6,700 rays); none passes
    (``exp(-12 / free_path)`` < 1e-6)."""
    b = SceneBuilder("test", 0, ground=(-50.0, 0.0, 0.0))
    b.porous_slab(
        pose=Pose(16.0, 0.0), size=Size(12.0, 200.0, 20.0), free_path=free_path, surface=LEAVES, z0=-10.0
    )
    t, prim = cast_grid(b.build(), make_rays(RING, Mount(z=0.0)))
    az = np.deg2rad(np.arange(RING.columns) * 360 / RING.columns)
    cols = np.flatnonzero(np.cos(az) > 0.5)  # within 60 deg of +x: the chord is >= 12 m
    depth = t[0, cols] - 10.0 / np.cos(az[cols])  # the near face x = 10 is 10 / cos a away
    assert (prim[0, cols] == 1).all()
    assert depth.min() >= 0.0
    assert np.mean(depth) == pytest.approx(free_path, rel=0.05)
    assert np.median(depth) == pytest.approx(free_path * math.log(2.0), rel=0.08)


def test_share_of_rays_passing_a_thin_layer_follows_beer_lambert():
    b = SceneBuilder("test", 0, ground=(-50.0, 0.0, 0.0))
    b.porous_slab(pose=Pose(10.5, 0.0), size=Size(1.0, 200.0, 20.0), free_path=1.0, surface=LEAVES, z0=-10.0)
    _, prim = cast_grid(b.build(), make_rays(RING, Mount(z=0.0)))
    az = np.deg2rad(np.arange(RING.columns) * 360 / RING.columns)
    cols = np.flatnonzero(np.cos(az) > np.cos(np.deg2rad(20.0)))  # within 20 deg of +x
    chord = 1.0 / np.cos(az[cols])  # path length through the 1 m layer
    passed = prim[0, cols] < 0
    assert passed.mean() == pytest.approx(np.exp(-chord).mean(), abs=0.02)


def test_porous_hits_are_deterministic_and_the_windowed_cast_equals_brute_force():
    scene = _crown_and_box().build()
    rays = make_rays(NARROW, Mount(x=0.3, z=0.2, pitch=2.0))
    t_w, p_w = cast_grid(scene, rays, windowed=True)
    t_b, p_b = cast_grid(scene, rays, windowed=False)
    assert np.array_equal(t_w, t_b) and np.array_equal(p_w, p_b)
    t_again, _ = cast_grid(_crown_and_box().build(), rays)
    assert np.array_equal(t_w, t_again)
    # another free path moves the hits: the draw belongs to the volume, not only to the ray
    t_other, _ = cast_grid(_crown_and_box(free_path=0.3).build(), rays)
    assert not np.array_equal(t_w, t_other)


def test_ray_uniform_is_uniform_and_leaf_incidence_is_uniform_in_cos():
    d = make_rays(NARROW, Mount()).dirs.reshape(3, -1)
    u = ray_uniform(d, np.uint64(12345))
    assert 0.0 < u.min() and u.max() < 1.0
    hist = np.histogram(u, bins=10, range=(0.0, 1.0))[0] / len(u)
    np.testing.assert_allclose(hist, 0.1, atol=0.01)
    assert np.corrcoef(u[:-1], u[1:])[0, 1] == pytest.approx(0.0, abs=0.02)  # neighbouring rays
    scan = scan_scene(_crown_and_box().build(), NARROW, Mount(z=0.0), IDEAL)
    leaf = scan.semantic == Label.VEGETATION
    # intensity = rho (0.5 + 0.5 |cos|) with |cos| uniform: mean 0.75 rho, spread over [0.5, 1] rho
    assert np.mean(scan.intensity[leaf]) == pytest.approx(0.75 * 0.5, rel=0.05)
    assert scan.intensity[leaf].min() < 0.27 and scan.intensity[leaf].max() > 0.48


def test_foliage_free_path_is_log_uniform_within_its_bounds_from_one_draw():
    from sphnet.data.simulate.objects import foliage_free_path

    rng, twin = np.random.default_rng(3), np.random.default_rng(3)
    paths = np.array([foliage_free_path(rng, 0.1, 0.8) for _ in range(20_000)])
    twin.uniform(size=20_000)
    assert rng.uniform() == twin.uniform()  # one uniform per draw: a scene's later draws keep their order
    assert paths.min() >= 0.1 and paths.max() <= 0.8
    # log-uniform: ln(path) is uniform on [ln 0.1, ln 0.8]; each third of it holds a third of the draws
    edges = np.exp(np.linspace(math.log(0.1), math.log(0.8), 4))
    thirds = np.histogram(paths, bins=edges)[0] / paths.size
    np.testing.assert_allclose(thirds, 1 / 3, atol=0.015)
    assert abs(np.median(paths) - math.sqrt(0.1 * 0.8)) < 0.01  # the geometric mean of the bounds
