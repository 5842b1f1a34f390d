"""Simulator geometry: windowed cast vs brute force, closed forms, tilt, ego motion, class shares."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sphnet.data.sensors import Mount, SensorProfile, list_sensors, load_sensor
from sphnet.data.simulate import (
    MountRanges,
    SimulationOptions,
    cast_grid,
    generate_scene,
    make_rays,
    sample_mount,
    scan_scene,
)
from sphnet.data.simulate.scene import SceneBuilder
from sphnet.errors import ConfigError

IDEAL = SimulationOptions(noise=False, dropout=False, intensity_noise=0.0)

# a small sensor with non-uniform beams and per-beam azimuth offsets, so windows and wrap-around matter
SMALL = SensorProfile(
    name="small",
    elevation_deg=(8.0, 3.0, 1.0, -0.5, -2.0, -4.0, -7.0, -11.0, -16.0, -24.0),
    columns=400,
    azimuth_offset_deg=(2.0, -1.5, 0.0, 3.0, -3.0, 0.5, 1.0, -2.5, 0.0, 1.5),
    max_range=100.0,
)


@pytest.mark.parametrize(
    ("kind", "seed", "mount", "velocity"),
    [
        ("urban", 1, Mount(z=1.73), (0.0, 0.0, 0.0)),
        ("urban", 2, Mount(x=0.5, y=-0.3, z=1.6, roll=4.0, pitch=-9.0, yaw=25.0), (0.0, 0.0, 0.0)),
        ("urban", 3, Mount(z=1.8), (12.0, 1.0, 0.0)),
        ("offroad", 4, Mount(z=1.1, pitch=6.0), (5.0, 0.0, 0.2)),
    ],
)
def test_windowed_cast_equals_brute_force_bitwise(kind, seed, mount, velocity):
    scene = generate_scene(kind, seed)
    rays = make_rays(SMALL, mount, velocity)
    t_w, p_w = cast_grid(scene, rays, windowed=True)
    t_b, p_b = cast_grid(scene, rays, windowed=False)
    assert np.array_equal(p_w, p_b)
    assert np.array_equal(t_w, t_b)  # bitwise, inf included
    assert (p_w > 0).mean() > 0.1  # objects were actually hit, not only the ground


def test_windowed_scan_equals_brute_force_scan_with_noise_and_dropout():
    scene = generate_scene("urban", 5)
    a = scan_scene(scene, SMALL, rng=7)
    b = scan_scene(scene, SMALL, options=SimulationOptions(windowed=False), rng=7)
    assert a.points.tobytes() == b.points.tobytes()
    assert a.semantic.tobytes() == b.semantic.tobytes()


def _flat_world():
    return SceneBuilder("flat", 0, ground=(0.0, 0.0, 0.0), ground_label=72).build()


@pytest.mark.parametrize("name", list_sensors())
def test_ranges_to_flat_ground_match_closed_form_per_beam(name):
    """On the plane z = 0 seen from height h, beam e < 0 returns r = h / sin(-e); beams e >= 0 see nothing."""
    prof = load_sensor(name)
    h = 1.9
    scan = scan_scene(_flat_world(), prof, Mount(z=h), IDEAL, rng=0)
    elev = np.deg2rad(np.asarray(prof.elevation_deg))
    expected = h / np.sin(-elev[scan.ring])
    np.testing.assert_allclose(scan.range, expected, rtol=2e-6)
    np.testing.assert_allclose(scan.points[:, 2], -h, atol=1e-4)
    seen = np.unique(scan.ring)
    want = np.flatnonzero(
        (elev < 0)
        & (h / np.sin(np.maximum(-elev, 1e-12)) <= prof.max_range)
        & (h / np.sin(np.maximum(-elev, 1e-12)) >= prof.min_range)
    )
    assert np.array_equal(seen, want)
    # every column of a seen beam returns once
    assert len(scan) == len(want) * prof.columns


def test_same_seed_gives_identical_scans_and_another_seed_differs():
    a = scan_scene(generate_scene("urban", 11), "hdl32e")
    b = scan_scene(generate_scene("urban", 11), "hdl32e")
    c = scan_scene(generate_scene("urban", 12), "hdl32e")
    for field in ("points", "intensity", "semantic", "instance", "ring", "column"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes()
    assert a.points.tobytes() != c.points.tobytes()


def _assert_tilted_cloud_lies_on_the_straight_one(
    scene, sensor: str | SensorProfile, tilt: Mount, radius: float, columns: int
) -> None:
    """The tilted sensor's points, taken to the vehicle frame, lie on the surfaces a denser straight sensor
    at the same place sees (nearest neighbour within ``radius``), with the same labels."""
    tilted = scan_scene(scene, sensor, tilt, IDEAL)
    # the sensor-frame points are the vehicle-frame points seen through the mount (exact up to float32)
    np.testing.assert_allclose(tilt.sensor_to_vehicle(tilted.points), tilted.points_vehicle, atol=2e-3)
    origin = np.array([tilt.x, tilt.y, tilt.z])
    rel = tilted.points_vehicle - origin
    near = np.linalg.norm(rel, axis=1) < radius
    elev = np.degrees(np.arcsin(rel[near, 2] / np.linalg.norm(rel[near], axis=1)))
    top, bottom = min(elev.max() + 1.0, 89.0), max(elev.min() - 1.0, -89.0)
    dense = SensorProfile(
        name="dense",
        elevation_deg=tuple(np.arange(top, bottom, -0.25)),
        columns=columns,
        max_range=120.0,
        min_range=load_sensor(sensor).min_range,
    )
    straight = scan_scene(scene, dense, Mount(x=tilt.x, y=tilt.y, z=tilt.z), IDEAL)
    dist, idx = cKDTree(straight.points_vehicle).query(tilted.points_vehicle[near])
    assert np.median(dist) < 0.05  # sampling spacing of the dense scan within the radius
    assert np.mean(dist < 0.25) > 0.97
    assert (tilted.semantic[near] == straight.semantic[idx]).mean() > 0.95


def test_tilted_mount_gives_rotated_cloud_of_straight_one():
    """Static scene: a tilted HDL-64E's cloud in the vehicle frame lies on what a straight sensor sees
    (the porous foliage too: its returns scatter, but within the crowns and hedges the straight sensor
    samples densely)."""
    tilt = Mount(z=1.73, roll=2.0, pitch=5.0, yaw=10.0)
    _assert_tilted_cloud_lies_on_the_straight_one(generate_scene("urban", 6), "hdl64e", tilt, 30.0, 4096)
    # a tilt changes which points are seen: the clouds are not trivially equal
    tilted = scan_scene(generate_scene("urban", 6), "hdl64e", tilt, IDEAL)
    assert tilted.points_vehicle[:, 2].max() > 1.73 + 5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_randomised_tilted_mounts_give_rotated_clouds_of_straight_ones(seed):
    """The same for mounts drawn as randomised datasets draw them (roll and pitch up to +-30 deg, any
    yaw, 0.3-3 m high, up to 0.5 m off the vehicle origin), seen by a VLP-16 within 20 m."""
    tilt = sample_mount(np.random.default_rng(seed), MountRanges(max_xy_m=0.5))
    _assert_tilted_cloud_lies_on_the_straight_one(
        generate_scene("urban", 20 + seed), "vlp16", tilt, 20.0, 2048
    )


def test_ego_motion_compensation_shifts_points_by_the_displacement():
    scene = generate_scene("urban", 7)
    vel = (10.0, 0.0, 0.0)
    raw = scan_scene(scene, "vlp16", None, SimulationOptions(noise=False, dropout=False, ego_velocity=vel))
    comp = scan_scene(
        scene,
        "vlp16",
        None,
        SimulationOptions(noise=False, dropout=False, ego_velocity=vel, compensate_ego_motion=True),
    )
    np.testing.assert_allclose(raw.points + np.outer(raw.time, vel), comp.points, atol=1e-3)
    assert raw.time.max() == pytest.approx(0.1 * (1 - 1 / 1800), rel=1e-4)
    static = scan_scene(scene, "vlp16", None, IDEAL)
    assert len(static) != len(raw) or static.points.tobytes() != raw.points.tobytes()


def test_dropout_removes_a_plausible_share_and_favours_far_dark_returns():
    scene = generate_scene("urban", 8)
    full = scan_scene(scene, "hdl64e", None, SimulationOptions(dropout=False))
    kept = scan_scene(scene, "hdl64e", None, SimulationOptions())
    assert 0.75 < len(kept) / len(full) < 0.99
    assert np.median(kept.range) < np.median(full.range)  # far returns go first


def test_scan_fields_are_consistent():
    scan = scan_scene(generate_scene("urban", 9), "pandora40")
    assert scan.points.dtype == np.float32 and scan.points.shape == (len(scan), 3)
    np.testing.assert_allclose(np.linalg.norm(scan.points, axis=1), scan.range, rtol=1e-5)
    assert 0.0 <= scan.intensity.min() and scan.intensity.max() <= 1.0
    assert scan.ring.max() < 40 and scan.column.max() < 1800
    assert (scan.range >= 0.5).all() and (scan.range <= 200.0).all()
    # firing order: columns never decrease
    assert (np.diff(scan.column) >= 0).all()


# Plausible bands of per-class point shares for the urban scene at 64 beams (hdl64e, 4 scenes pooled).
# Real SemanticKITTI has road ~0.2, sidewalk ~0.14, building ~0.13, vegetation ~0.27, terrain ~0.08,
# car ~0.04; our streets put more of the near field on the road and parking lanes and less on the
# (narrower) sidewalks. The five-class comparison with SemanticKITTI is in test_simulate_shares.py.
URBAN_BANDS = {
    "road+parking": ((40, 44), 0.20, 0.65),
    "sidewalk": ((48,), 0.02, 0.25),
    "building": ((50,), 0.03, 0.35),
    "vegetation+trunk": ((70, 71), 0.10, 0.45),
    "terrain": ((72,), 0.02, 0.25),
    "vehicles": ((10, 13, 18, 252, 257, 258), 0.02, 0.30),
    "persons+riders": ((30, 31, 253, 254), 0.0005, 0.03),
    "pole+sign": ((80, 81), 0.0003, 0.02),
    "fence+structure": ((51, 52), 0.001, 0.10),
}


def test_urban_class_shares_fall_in_plausible_bands_at_64_beams():
    labels = np.concatenate([scan_scene(generate_scene("urban", s), "hdl64e").semantic for s in range(4)])
    for name, (ids, lo, hi) in URBAN_BANDS.items():
        share = np.isin(labels, ids).mean()
        assert lo <= share <= hi, f"{name}: share {share:.4f} outside [{lo}, {hi}]"


def test_offroad_scene_is_mostly_terrain_and_vegetation():
    labels = scan_scene(generate_scene("offroad", 0), "os1_64").semantic
    assert np.isin(labels, (72, 49)).mean() > 0.4
    assert 0.05 < np.isin(labels, (70, 71)).mean() < 0.6
    assert np.isin(labels, (40, 48)).mean() == 0.0  # no roads or sidewalks off road


def test_unknown_scene_kind_raises_config_error():
    with pytest.raises(ConfigError, match="urban"):
        generate_scene("beach", 0)
