"""Cloud transforms: sector and occlusion geometry, beams estimated against the profiles, noise statistics,
seeded randomness, and labels / intensity that stay with their points."""

from __future__ import annotations

import numpy as np
import pytest

from sphnet.data import transforms as T
from sphnet.data.sensors import load_sensor
from sphnet.data.simulate import generate_scene, scan_scene
from sphnet.errors import InputArrayError


def _cloud(n: int = 20_000, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points at ranges 2..60 m in every direction; labels 1..N name the rows, intensity = label / N."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    points = (d * rng.uniform(2.0, 60.0, size=(n, 1))).astype(np.float32)
    labels = np.arange(1, n + 1, dtype=np.int64)
    return points, labels, labels / n


def _aligned(out: T.Cloud, points: np.ndarray) -> None:
    """Every row kept unchanged still carries its own label and intensity."""
    rows = out.labels - 1
    assert np.array_equal(out.points, points[rows])
    assert np.allclose(out.intensity, out.labels / len(points))
    assert np.all(np.diff(rows) > 0)  # input order


def _reference_angle_gap(a: np.ndarray, c: float) -> np.ndarray:
    """|a - c| on the circle, degrees, via unit complex numbers (independent of the module's wrap)."""
    return np.abs(np.degrees(np.angle(np.exp(1j * np.radians(a - c)))))


def test_crop_keeps_exactly_the_points_inside_the_sectors_and_occlusion_removes_them() -> None:
    points, labels, intensity = _cloud()
    azimuth = np.degrees(np.arctan2(points[:, 1].astype(np.float64), points[:, 0]))
    centres, halves = [170.0, -60.0], [25.0, 40.0]
    inside = (_reference_angle_gap(azimuth, 170.0) <= 25.0) | (_reference_angle_gap(azimuth, -60.0) <= 40.0)
    kept = T.crop_sectors(points, labels, intensity, centre_deg=centres, half_width_deg=halves)
    assert np.array_equal(kept.labels - 1, np.flatnonzero(inside))  # 170 +- 25 wraps through 180
    _aligned(kept, points)
    occluded = T.occlude_sectors(points, labels, intensity, centre_deg=centres, half_width_deg=halves)
    assert np.array_equal(occluded.labels - 1, np.flatnonzero(~inside))
    _aligned(occluded, points)
    whole = T.crop_sectors(points, labels, intensity, half_width_deg=180.0)
    assert np.array_equal(whole.points, points)
    front = T.crop_sectors(points, None, None, centre_deg=0.0, half_width_deg=30.0)
    assert front.labels is None and front.intensity is None
    assert np.all(_reference_angle_gap(T.azimuth_deg(front.points), 0.0) <= 30.0)


def test_ego_occlusion_removes_the_near_low_points_only() -> None:
    points, labels, intensity = _cloud()
    r = np.linalg.norm(points.astype(np.float64), axis=1)
    e = np.degrees(np.arcsin(points[:, 2] / r))
    out = T.occlude_ego(points, labels, intensity, max_range_m=10.0, max_elevation_deg=-15.0)
    assert np.array_equal(out.labels - 1, np.flatnonzero(~((r < 10.0) & (e < -15.0))))
    _aligned(out, points)


@pytest.mark.parametrize("sensor", ["hdl64e", "vlp16", "os1_64"])
def test_beams_estimated_from_elevation_match_the_profile(sensor: str) -> None:
    profile = load_sensor(sensor)
    scan = scan_scene(generate_scene("urban", (11, 0)), profile)
    assert len(np.unique(scan.ring)) == profile.beams  # every beam returned points in this scene
    beams = T.estimate_beams(scan.points)  # firing order (column by column): the elevation clustering
    assert beams.num_beams == profile.beams and beams.counts.sum() == len(scan.points)
    # one estimated beam per ring, numbered from the top
    order = np.argsort(-np.asarray(profile.elevation_deg))
    assert np.array_equal(order[beams.beam], scan.ring)
    assert np.allclose(beams.elevation_deg, np.sort(profile.elevation_deg)[::-1], atol=1e-3)
    # every other beam of the top-down order, and dead lasers
    rows = np.arange(len(scan.points))
    half = T.subsample_beams(scan.points, rows, None, step=2, offset=1)
    top_down = np.argsort(order)[scan.ring[half.labels]]  # position of each kept point's ring from the top
    assert np.all(top_down % 2 == 1) and len(np.unique(top_down)) == profile.beams // 2
    assert T.estimate_beams(half.points).num_beams == profile.beams // 2
    dropped = T.drop_beams(scan.points, None, None, np.random.default_rng(0), fraction=0.25)
    assert T.estimate_beams(dropped.points).num_beams == profile.beams - round(0.25 * profile.beams)


def _laser_heights(elevation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Metres above the optical centre of each laser `[L]`, like an HDL-64E's two blocks: the upper half of
    the elevations at 0.2 m, the lower half at 0.1 m, each laser within 5 mm of its block."""
    upper = np.argsort(np.argsort(-elevation)) < elevation.size // 2
    return np.where(upper, 0.2, 0.1) + rng.uniform(-0.005, 0.005, elevation.size)


def _spinning_scan(spin: float = 1.0, top_first: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """An HDL-64E-like sweep in its native order, ring after ring, each ring one turn of azimuth (spin +1:
    counter-clockwise) of 1000 columns cut at 0 deg like a KITTI scan. The lasers sit at their own heights
    (:func:`_laser_heights`), so points at 3..40 m leave their cone by 0.1..3.8 deg and neighbouring rings
    overlap in elevation. 10 % of the returns are missing (never a ring's first, at the cut); the second
    return of every 8th ring lies just behind the cut (jitter at the seam, which must start no ring). Returns
    points `[N, 3]` float32 and the ring of every point numbered from the top `[N]`."""
    rng = np.random.default_rng(7)
    elevation = np.radians(np.asarray(load_sensor("hdl64e").elevation_deg))
    if not top_first:
        elevation = elevation[::-1]
    lasers, columns = elevation.size, 1000
    jitter = rng.uniform(-0.4, 0.4, (lasers, columns))
    jitter[:, 0] = 0.0
    jitter[::8, 1] = -1.05  # column -0.05: behind the cut
    azimuth = spin * np.radians(360.0 * (np.arange(columns) + jitter) / columns)
    r = rng.uniform(3.0, 40.0, (lasers, columns))
    keep = rng.random((lasers, columns)) >= 0.1
    keep[:, 0] = keep[::8, 1] = True
    e = elevation[:, None]
    z = _laser_heights(elevation, rng)[:, None] + r * np.sin(e)
    grid = np.stack([r * np.cos(e) * np.cos(azimuth), r * np.cos(e) * np.sin(azimuth), z], axis=-1)
    from_top = np.argsort(np.argsort(-elevation))
    ring = np.broadcast_to(from_top[:, None], keep.shape)
    return grid[keep].astype(np.float32), ring[keep]


@pytest.mark.parametrize(("spin", "top_first"), [(1.0, True), (-1.0, False)])
def test_beams_follow_the_scan_order_where_rings_overlap_in_elevation(spin: float, top_first: bool) -> None:
    points, ring = _spinning_scan(spin, top_first)
    e = T.elevation_deg(points)
    lowest = np.array([e[ring == b].min() for b in range(64)])
    highest = np.array([e[ring == b].max() for b in range(64)])
    assert np.all(highest[1:] > lowest[:-1])  # every ring reaches into the one above: no elevation gap
    beams = T.estimate_beams(points)
    assert np.array_equal(beams.beam, ring)  # every ring exactly, numbered from the top
    assert np.array_equal(beams.counts, np.bincount(ring))
    assert np.allclose(beams.elevation_deg, [np.median(e[ring == b]) for b in range(64)])
    assert np.all(np.diff(beams.elevation_deg) < 0)
    rows = np.arange(len(points))
    for offset in (0, 1):
        half = T.subsample_beams(points, rows, None, step=2, offset=offset)
        assert np.array_equal(np.unique(ring[half.labels]), np.arange(offset, 64, 2))
        assert np.array_equal(half.labels, np.flatnonzero(ring % 2 == offset))
        assert T.estimate_beams(half.points).num_beams == 32  # still in scan order: 32 rings
    quarter = T.subsample_beams(points, rows, None, step=4, offset=3)
    assert np.array_equal(np.unique(ring[quarter.labels]), np.arange(3, 64, 4))
    dropped = T.drop_beams(points, rows, None, np.random.default_rng(0), fraction=0.25)
    assert len(np.unique(ring[dropped.labels])) == 64 - 16


def test_beams_of_a_shuffled_scan_are_clustered_from_elevation() -> None:
    points, _ = _spinning_scan()
    rng = np.random.default_rng(1)
    first, second = rng.permutation(len(points)), rng.permutation(len(points))
    beams = T.estimate_beams(points[first])
    # the clustering signature: beams sorted with the elevations, the same whatever the order
    by_elevation = np.argsort(-T.elevation_deg(points[first]), kind="stable")
    assert np.all(np.diff(beams.beam[by_elevation]) >= 0)
    again = T.estimate_beams(points[second])
    assert np.array_equal(beams.beam[np.argsort(first)], again.beam[np.argsort(second)])
    assert beams.num_beams < 64 // 2  # the blurred rings merge
    few = points[first[:300]]  # few enough for a believable number of restarts, of rings a few points long
    few_beams = T.estimate_beams(few).beam[np.argsort(-T.elevation_deg(few), kind="stable")]
    assert np.all(np.diff(few_beams) >= 0)
    native = T.estimate_beams(points)
    assert not np.all(np.diff(native.beam[np.argsort(-T.elevation_deg(points), kind="stable")]) >= 0)


@pytest.mark.parametrize(("centre", "half_width"), [(0.0, 60.0), (180.0, 60.0), (-90.0, 30.0), (90.0, 135.0)])
def test_beams_of_a_cropped_native_scan_are_its_rings(centre: float, half_width: float) -> None:
    # a sector through the cut (0 deg) leaves every ring in two pieces, one at each end of its sweep
    points, ring = _spinning_scan()
    rows = np.arange(len(points))
    crop = T.crop_sectors(points, rows, None, centre_deg=centre, half_width_deg=half_width)
    beams = T.estimate_beams(crop.points)
    assert np.array_equal(beams.beam, ring[crop.labels])


@pytest.mark.parametrize("sensor", ["hdl64e", "vlp16"])
def test_beams_of_a_simulated_scan_in_ring_order_with_laser_heights(sensor: str) -> None:
    # the simulator writes firing order (column by column), which the clustering handles (test above);
    # row by row and with every laser raised to its own height, only the scan order separates the rings
    profile = load_sensor(sensor)
    scan = scan_scene(generate_scene("urban", (11, 0)), profile)
    from_top = np.argsort(np.argsort(-np.asarray(profile.elevation_deg)))[scan.ring]
    rows = np.lexsort((scan.column, from_top))
    points = scan.points[rows].copy()
    points[:, 2] += _laser_heights(np.asarray(profile.elevation_deg), np.random.default_rng(3))[
        scan.ring[rows]
    ]
    shuffled = np.random.default_rng(4).permutation(len(points))
    assert T.estimate_beams(points[shuffled]).num_beams != profile.beams  # elevations no longer separate them
    beams = T.estimate_beams(points)
    assert np.array_equal(beams.beam, from_top[rows])


def test_range_noise_moves_points_along_their_ray_with_the_stated_sigma() -> None:
    points, labels, intensity = _cloud(200_000)
    sigma = 0.05
    out = T.range_noise(points, labels, intensity, np.random.default_rng(3), sigma_m=sigma)
    r0 = np.linalg.norm(points.astype(np.float64), axis=1)
    r1 = np.linalg.norm(out.points.astype(np.float64), axis=1)
    err = r1 - r0
    # float32 storage adds ~4e-6 m at 60 m; bounds are 5 standard errors of the mean and of the std
    assert abs(err.mean()) < 5 * sigma / np.sqrt(err.size)
    assert abs(err.std() / sigma - 1.0) < 5 / np.sqrt(2 * err.size) + 1e-3
    cos = np.einsum("ij,ij->i", points / r0[:, None], out.points / r1[:, None])
    assert cos.min() > 1 - 1e-9
    assert np.array_equal(out.labels, labels) and np.array_equal(out.intensity, intensity)
    twice = T.range_noise(points, labels, intensity, np.random.default_rng(3), sigma_m=2 * sigma)
    r2 = np.linalg.norm(twice.points.astype(np.float64), axis=1)
    assert np.allclose(r2 - r0, 2 * err, atol=1e-4)  # one draw, scaled by sigma
    clean = T.range_noise(points, labels, intensity, np.random.default_rng(3), sigma_m=0.0)
    assert np.array_equal(clean.points, points)


def test_point_dropout_removes_the_stated_count_and_nests_across_fractions() -> None:
    points, labels, intensity = _cloud(10_000)
    kept = {
        f: T.drop_points(points, labels, intensity, np.random.default_rng(5), fraction=f) for f in (0.3, 0.5)
    }
    assert len(kept[0.3].points) == 7000 and len(kept[0.5].points) == 5000
    assert set(kept[0.5].labels) <= set(kept[0.3].labels)
    _aligned(kept[0.5], points)


@pytest.mark.parametrize(
    ("name", "call"),
    [
        ("drop_points", lambda p, l, i, rng: T.drop_points(p, l, i, rng, fraction=0.4)),
        ("drop_beams", lambda p, l, i, rng: T.drop_beams(p, l, i, rng, fraction=0.5)),
        ("range_noise", lambda p, l, i, rng: T.range_noise(p, l, i, rng, sigma_m=0.1)),
        ("fog", lambda p, l, i, rng: T.fog(p, l, i, rng, extinction_per_m=0.03)),
        ("snow", lambda p, l, i, rng: T.snow(p, l, i, rng, rate=0.05)),
        ("crosstalk", lambda p, l, i, rng: T.crosstalk(p, l, i, rng, fraction=0.05)),
    ],
)
def test_random_transforms_are_fixed_by_the_seed(name: str, call) -> None:
    points, labels, intensity = _cloud(5000)
    a = call(points, labels, intensity, np.random.default_rng(1))
    b = call(points, labels, intensity, np.random.default_rng(1))
    c = call(points, labels, intensity, np.random.default_rng(2))
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True)), name
    assert not np.array_equal(a.points, c.points) or not np.array_equal(a.labels, c.labels), name
    assert len(a.points) == len(a.labels) == len(a.intensity)


def test_weather_and_crosstalk_make_spurious_returns_on_the_same_rays() -> None:
    points, labels, intensity = _cloud(100_000)
    r0 = np.linalg.norm(points.astype(np.float64), axis=1)
    alpha = 0.06
    out = T.fog(points, labels, intensity, np.random.default_rng(0), extinction_per_m=alpha)
    spurious = out.labels == 0
    assert np.all(out.intensity[spurious] == 0)
    survivors = out.labels[~spurious] - 1
    assert np.array_equal(out.points[~spurious], points[survivors])
    # back-scatter: P(0.5 m <= E / alpha < 5 m) (every range here exceeds 5 m or nearly so)
    scatter = np.exp(-alpha * 0.5) - np.exp(-alpha * np.minimum(r0, 5.0))
    assert abs(spurious.sum() / len(points) - scatter.mean()) < 0.01
    expected = ((1 - scatter) * np.exp(-2 * alpha * r0)).mean()
    assert abs(len(survivors) / len(points) - expected) < 0.01
    r_fog = np.linalg.norm(out.points[spurious].astype(np.float64), axis=1)
    assert r_fog.min() >= 0.5 - 1e-4 and r_fog.max() <= 5.0 + 1e-4
    for moved in (
        out,
        T.snow(points, labels, intensity, np.random.default_rng(0), rate=0.05),
        T.crosstalk(points, labels, intensity, np.random.default_rng(0), fraction=0.05),
    ):
        assert len(moved.points) == len(moved.labels) == len(moved.intensity)
    snowy = T.snow(points, labels, intensity, np.random.default_rng(0), rate=0.05)
    flakes = snowy.labels == 0
    assert abs(flakes.mean() - 0.05) < 0.005 and len(snowy.points) == len(points)
    r_flake = np.linalg.norm(snowy.points[flakes].astype(np.float64), axis=1)
    assert np.all(r_flake <= np.minimum(r0[flakes], 15.0) + 1e-4) and np.all(r_flake >= 0.5 - 1e-4)
    cos = np.einsum("ij,ij->i", snowy.points[flakes] / r_flake[:, None], points[flakes] / r0[flakes, None])
    assert cos.min() > 1 - 1e-9
    cross = T.crosstalk(points, labels, intensity, np.random.default_rng(0), fraction=0.05)
    echoes = cross.labels == 0
    r_echo = np.linalg.norm(cross.points[echoes].astype(np.float64), axis=1)
    assert abs(echoes.mean() - 0.05) < 0.005 and r_echo.min() >= 0.5 - 1e-4 and r_echo.max() <= 100 + 1e-3
    assert np.array_equal(cross.points[~echoes], points[~echoes])
    clear = T.fog(points, labels, intensity, np.random.default_rng(0), extinction_per_m=0.0)
    assert np.array_equal(clear.points, points) and np.array_equal(clear.labels, labels)


def test_bad_arguments_name_what_is_wrong() -> None:
    points, labels, _ = _cloud(100)
    with pytest.raises(InputArrayError, match="half-widths"):
        T.crop_sectors(points, half_width_deg=200.0)
    with pytest.raises(InputArrayError, match=r"points: expected a real array \[N, 3\]"):
        T.crop_sectors(points[:, :2])
    with pytest.raises(InputArrayError, match=r"labels: expected shape \[100\]"):
        T.occlude_ego(points, labels[:5], None, max_range_m=1.0, max_elevation_deg=0.0)
    with pytest.raises(InputArrayError, match="fraction"):
        T.drop_points(points, None, None, np.random.default_rng(0), fraction=1.5)
    with pytest.raises(InputArrayError, match="step"):
        T.subsample_beams(points, step=0)
    with pytest.raises(InputArrayError, match="sectors: got 2 centres and 3 half-widths"):
        T.crop_sectors(points, centre_deg=[0, 1], half_width_deg=[1, 2, 3])
