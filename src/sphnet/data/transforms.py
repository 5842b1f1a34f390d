"""Transforms of one point cloud: views a sensor does not give (sectors, occlusions, fewer beams) and
corrupted returns (range noise, dropout, fog, snow, crosstalk), for training augmentation
(:mod:`sphnet.training.augment`) and robustness studies (:mod:`sphnet.experiments.robustness`).

Every transform takes points `[N, 3]` (metres, sensor frame: origin at the optical centre, z along the
spin axis), labels `[N]` or None and intensity `[N]` or None, and returns a :class:`Cloud` of the same
three with rows removed or moved along their ray, the three always row-aligned and in input order (no row
is added). Random transforms also take a ``numpy.random.Generator``; each draws a fixed number of values in
a fixed order whatever its parameters, so one seed gives nested results across severities (the points a
30 % dropout removes are among those a 50 % dropout removes; noise of sigma 0.1 m is twice that of 0.05 m).
Rotations are :func:`sphnet.projection.rotations.rotate_points`.

Geometry (:mod:`sphnet.data.sensors`): range r = |p|; azimuth a = atan2(y, x) in degrees in [-180, 180),
counter-clockwise from +x; elevation e = atan2(z, hypot(x, y)) in degrees, positive up. An azimuth sector
(centre c, half-width h) holds the points with |wrap(a - c)| <= h, wrap(d) = (d + 180) mod 360 - 180;
h = 180 is the whole circle. Moving a point to range s along its ray is p' = p s / r.

Spurious returns (a fog or snow back-scatter, a crosstalk echo) keep their row but get label 0 (ignore:
they belong to no class of the taxonomy, so metrics skip them) and intensity 0 (a weak return).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sphnet.errors import InputArrayError

__all__ = [
    "BEAM_GAP_DEG",
    "MIN_RANGE_M",
    "BeamEstimate",
    "Cloud",
    "azimuth_deg",
    "crop_sectors",
    "crosstalk",
    "drop_beams",
    "drop_points",
    "elevation_deg",
    "estimate_beams",
    "fog",
    "in_sectors",
    "occlude_ego",
    "occlude_sectors",
    "range_noise",
    "ranges",
    "snow",
    "subsample_beams",
]

BEAM_GAP_DEG = 0.1
"""Degrees: :func:`estimate_beams`, clustering elevations (a cloud not in scan order), starts a new beam
where sorted elevations jump by more than this. The closest neighbouring beams of the shipped profiles are
0.17 deg apart (waymo_top), most 0.3 deg or more."""

MIN_RANGE_M = 0.01
"""Metres: range noise never moves a point closer than this (it cannot cross the sensor origin)."""

Array = np.ndarray


class Cloud(NamedTuple):
    """One cloud: points `[N, 3]` float32 metres, labels `[N]` or None, intensity `[N]` or None."""

    points: Array
    labels: Array | None
    intensity: Array | None

    def take(self, rows: Array) -> Cloud:
        """The rows ``rows`` (a bool mask `[N]` or indices) of all three arrays."""
        return Cloud(
            self.points[rows],
            None if self.labels is None else self.labels[rows],
            None if self.intensity is None else self.intensity[rows],
        )


def _cloud(points: Array, labels: Array | None, intensity: Array | None) -> Cloud:
    """Validated :class:`Cloud`: points as float32 `[N, 3]`, labels and intensity of N rows."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.dtype.kind not in "fiu":
        raise InputArrayError(f"points: expected a real array [N, 3], got {pts.dtype} {list(pts.shape)}")
    pts = pts.astype(np.float32, copy=False)
    n = pts.shape[0]
    out = []
    for name, arr in (("labels", labels), ("intensity", intensity)):
        if arr is not None:
            arr = np.asarray(arr)
            if arr.shape != (n,):
                raise InputArrayError(f"{name}: expected shape [{n}] (one per point), got {list(arr.shape)}")
        out.append(arr)
    return Cloud(pts, out[0], out[1])


def ranges(points: Array) -> Array:
    """r = |p| `[N]` float64, metres."""
    return np.linalg.norm(np.asarray(points, dtype=np.float64), axis=1)


def azimuth_deg(points: Array) -> Array:
    """a = atan2(y, x) `[N]` float64 in degrees, in [-180, 180)."""
    p = np.asarray(points, dtype=np.float64)
    return _wrap(np.degrees(np.arctan2(p[:, 1], p[:, 0])))


def elevation_deg(points: Array) -> Array:
    """e = atan2(z, hypot(x, y)) `[N]` float64 in degrees, positive above the sensor's horizon."""
    p = np.asarray(points, dtype=np.float64)
    return np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))


def _wrap(angle_deg: Array) -> Array:
    """(d + 180) mod 360 - 180, in [-180, 180)."""
    return np.mod(angle_deg + 180.0, 360.0) - 180.0


def in_sectors(
    points: Array, centre_deg: float | Sequence[float], half_width_deg: float | Sequence[float]
) -> Array:
    """`[N]` bool: the point lies in at least one azimuth sector, |wrap(a - c_i)| <= h_i.

    ``centre_deg`` and ``half_width_deg`` are numbers or sequences of one value per sector (a number is
    used for every sector); half-widths lie in [0, 180] degrees.
    """
    centres = np.atleast_1d(np.asarray(centre_deg, dtype=np.float64))
    halves = np.atleast_1d(np.asarray(half_width_deg, dtype=np.float64))
    if centres.ndim != 1 or halves.ndim != 1 or not np.all(np.isfinite(centres)):
        raise InputArrayError(f"sector centres: expected finite degrees, got {centre_deg!r}")
    if not np.all((halves >= 0) & (halves <= 180)):
        raise InputArrayError(f"sector half-widths: expected degrees in [0, 180], got {half_width_deg!r}")
    try:
        centres, halves = np.broadcast_arrays(centres, halves)
    except ValueError:
        raise InputArrayError(
            f"sectors: got {centres.size} centres and {halves.size} half-widths; give one of each per sector"
        ) from None
    a = azimuth_deg(points)
    inside = np.zeros(a.shape, dtype=bool)
    for c, h in zip(centres, halves, strict=True):
        inside |= np.abs(_wrap(a - c)) <= h
    return inside


def crop_sectors(
    points: Array,
    labels: Array | None = None,
    intensity: Array | None = None,
    *,
    centre_deg: float | Sequence[float] = 0.0,
    half_width_deg: float | Sequence[float] = 180.0,
) -> Cloud:
    """Keep exactly the points inside the azimuth sectors (:func:`in_sectors`): a sensor that sees only
    part of the circle (a forward-looking unit: centre 0, half-width 60 deg)."""
    cloud = _cloud(points, labels, intensity)
    return cloud.take(in_sectors(cloud.points, centre_deg, half_width_deg))


def occlude_sectors(
    points: Array,
    labels: Array | None = None,
    intensity: Array | None = None,
    *,
    centre_deg: float | Sequence[float],
    half_width_deg: float | Sequence[float],
) -> Cloud:
    """Remove exactly the points inside the azimuth sectors, at every range and elevation: a vertical
    wedge hidden by a mast or a pillar of the mount (half-widths of a few degrees)."""
    cloud = _cloud(points, labels, intensity)
    return cloud.take(~in_sectors(cloud.points, centre_deg, half_width_deg))


def occlude_ego(
    points: Array,
    labels: Array | None = None,
    intensity: Array | None = None,
    *,
    max_range_m: float,
    max_elevation_deg: float,
) -> Cloud:
    """Remove the near low part, r < max_range_m and e < max_elevation_deg: what the ego vehicle's body or
    a roof rack hides below the sensor."""
    if not max_range_m >= 0:
        raise InputArrayError(f"max_range_m: expected metres >= 0, got {max_range_m!r}")
    cloud = _cloud(points, labels, intensity)
    hidden = (ranges(cloud.points) < max_range_m) & (elevation_deg(cloud.points) < max_elevation_deg)
    return cloud.take(~hidden)


@dataclass(frozen=True)
class BeamEstimate:
    """Beams (rings of nearly constant elevation) found in one cloud by :func:`estimate_beams`.

    Attributes:
        beam: `[N]` int64 beam of every point, 0 = the highest beam.
        elevation_deg: `[B]` float64 median elevation of each beam, descending.
        counts: `[B]` int64 points per beam.
    """

    beam: Array
    elevation_deg: Array
    counts: Array

    @property
    def num_beams(self) -> int:
        """B, the number of beams with at least one point."""
        return int(self.counts.size)


def estimate_beams(points: Array, *, min_gap_deg: float = BEAM_GAP_DEG) -> BeamEstimate:
    """Beams of a cloud `[N, 3]` without ring indices: the rings of its scan order where the cloud is in a
    spinning LiDAR's native ring-by-ring order, else its elevations clustered at their gaps.

    Scan order (a KITTI ``.bin`` scan holds one ring after the other, each one turn of the spin cut at
    the same azimuth; range-image networks unfold it the same way). With azimuths a (:func:`azimuth_deg`),
    the spin direction d = sign(median_i wrap(a_(i+1) - a_i)) and the sweep angle from the first point
    s_i = (d (a_i - a_0)) mod 360 in [0, 360), W = max_i s_i, point i + 1 starts a new ring where
    s_(i+1) < s_i - W / 2 (the sweep jumps back by more than half a turn, or by more than half the sector
    a crop left) and the ring so far holds a point with 5 <= s <= W - 5 (it left the seam, so jitter at
    the seam starts no ring). The R rings are accepted when 8 <= R <= 256, at least 3/4 of them hold
    >= N / (4 R) points and cover at least half of the 1-degree bins of s the cloud occupies, and their
    median elevations run monotonically in file order up to 0.1 deg; beam b is the ring of the (b+1)-th
    highest median. Native scans cropped to azimuth sectors (:func:`crop_sectors` keeps the order) are
    supported: each ring still restarts its sweep at the first point's azimuth, so a ring cut into two
    pieces by the crop stays one ring; where the cloud leaves an empty sector of >= 10 deg that ends within
    5 deg before a_0 (the first ring began a little inside the crop's edge), s is measured from that edge
    instead. The seam is where the first point is: points that a later ring swept before a_0 at its start
    (a laser's own azimuth offset, a first ring that starts late) count to the ring before.

    Fallback, for shuffled or column-major clouds (the simulator writes firing order, column by column:
    :mod:`sphnet.data.simulate.raycast`) and implausible rings: sort the elevations e (:func:`elevation_deg`)
    in descending order; a new beam starts wherever two consecutive sorted values differ by more than
    ``min_gap_deg``. This recovers the beams exactly when the spread of elevations within a beam is below
    ``min_gap_deg`` and the gap between neighbouring beams above it: simulated scans (the spread is float32
    rounding, ~1e-5 deg) and sensors whose points share one optical centre. It under-counts where rings
    blur into each other (a real HDL-64E's lasers sit at different heights, so its near points leave their
    cone). Either way only beams that returned a point are counted.
    """
    if not min_gap_deg > 0:
        raise InputArrayError(f"min_gap_deg: expected degrees > 0, got {min_gap_deg!r}")
    pts = _cloud(points, None, None).points
    e = elevation_deg(pts)
    if e.size == 0:
        return BeamEstimate(np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
    rings = _scan_order_rings(azimuth_deg(pts), e)
    if rings is not None:
        ring, medians = rings
        order = np.argsort(-medians, kind="stable")
        beam = np.argsort(order)[ring]  # the rank of each ring's median from the top
        return BeamEstimate(beam, medians[order], np.bincount(beam).astype(np.int64))
    order = np.argsort(-e, kind="stable")
    sorted_e = e[order]
    sorted_beam = np.cumsum(np.concatenate([[True], sorted_e[:-1] - sorted_e[1:] > min_gap_deg])) - 1
    beam = np.empty(e.size, dtype=np.int64)
    beam[order] = sorted_beam
    counts = np.bincount(sorted_beam).astype(np.int64)
    medians = np.array([np.median(part) for part in np.split(sorted_e, np.cumsum(counts)[:-1])])
    return BeamEstimate(beam=beam, elevation_deg=medians, counts=counts)


# scan-order rings (estimate_beams states the rule): the seam margin, the empty sector that marks a crop,
# the plausible ring counts and the tolerance of their monotone elevations
_SEAM_DEG = 5.0
_CROP_GAP_DEG = 10.0
_RING_COUNTS = (8, 256)
_RING_ORDER_TOL_DEG = 0.1


def _scan_order_rings(a: Array, e: Array) -> tuple[Array, Array] | None:
    """Rings `[N]` int64 (0 = first in file order) and their median elevations `[R]` from the scan order of
    azimuths ``a`` and elevations ``e`` `[N]` (:func:`estimate_beams`), or None where they are implausible."""
    n = a.size
    if n < 2:
        return None
    spin = 1.0 if np.median(_wrap(np.diff(a))) >= 0 else -1.0
    s = np.mod(spin * (a - a[0]), 360.0)
    swept = np.sort(s)  # swept[0] = 0, the first point
    gaps = np.diff(np.append(swept, 360.0))  # the last gap closes the turn at the first point
    widest = int(np.argmax(gaps))
    if widest < n - 1 and gaps[widest] >= _CROP_GAP_DEG and swept[widest + 1] >= 360.0 - _SEAM_DEG:
        s = np.mod(s - swept[widest + 1], 360.0)  # a crop: sweep from its edge, just before the first point
    span = float(s.max())
    jumps = np.flatnonzero(s[1:] < s[:-1] - span / 2) + 1
    if jumps.size + 1 < _RING_COUNTS[0] or jumps.size > 4 * _RING_COUNTS[1]:
        return None  # too few restarts to be rings, or so many that the order is random
    left_seam = np.concatenate([[0], np.cumsum((s >= _SEAM_DEG) & (s <= span - _SEAM_DEG))])
    starts = [0]
    for i in jumps:
        if left_seam[i] > left_seam[starts[-1]]:
            starts.append(int(i))
    num = len(starts)
    if not _RING_COUNTS[0] <= num <= _RING_COUNTS[1]:
        return None
    counts = np.diff(np.append(starts, n))
    ring = np.repeat(np.arange(num), counts)
    bins = np.bincount(ring * 360 + np.minimum(s.astype(np.int64), 359), minlength=num * 360)
    bins = bins.reshape(num, 360) > 0
    full = (counts >= n / (4 * num)) & (bins.sum(axis=1) >= bins.any(axis=0).sum() / 2)
    if full.sum() < 0.75 * num:
        return None
    medians = np.array([np.median(part) for part in np.split(e, starts[1:])])
    steps = np.diff(medians)
    if not (np.all(steps <= _RING_ORDER_TOL_DEG) or np.all(steps >= -_RING_ORDER_TOL_DEG)):
        return None
    return ring, medians


def subsample_beams(
    points: Array,
    labels: Array | None = None,
    intensity: Array | None = None,
    *,
    step: int,
    offset: int = 0,
    min_gap_deg: float = BEAM_GAP_DEG,
) -> Cloud:
    """Keep every ``step``-th beam: the points of estimated beams b (:func:`estimate_beams`, 0 = top)
    with b mod step = offset, e.g. a 64-beam scan as a 32-beam sensor (step 2) or a 16-beam one (4)."""
    if isinstance(step, bool) or not isinstance(step, int | np.integer) or step < 1:
        raise InputArrayError(f"step: expected an integer >= 1, got {step!r}")
    if not 0 <= offset < step:
        raise InputArrayError(f"offset: expected an integer in 0..{step - 1}, got {offset!r}")
    cloud = _cloud(points, labels, intensity)
    beams = estimate_beams(cloud.points, min_gap_deg=min_gap_deg)
    return cloud.take(beams.beam % step == offset)


def drop_beams(
    points: Array,
    labels: Array | None,
    intensity: Array | None,
    rng: np.random.Generator,
    *,
    fraction: float,
    min_gap_deg: float = BEAM_GAP_DEG,
) -> Cloud:
    """Remove round(fraction * B) of the B estimated beams (:func:`estimate_beams`), chosen uniformly
    without replacement: dead lasers. Draws one permutation of the B beams."""
    _check_fraction("fraction", fraction)
    cloud = _cloud(points, labels, intensity)
    beams = estimate_beams(cloud.points, min_gap_deg=min_gap_deg)
    dropped = rng.permutation(beams.num_beams)[: round(fraction * beams.num_beams)]
    return cloud.take(~np.isin(beams.beam, dropped))


def drop_points(
    points: Array, labels: Array | None, intensity: Array | None, rng: np.random.Generator, *, fraction: float
) -> Cloud:
    """Remove round(fraction * N) points chosen uniformly without replacement (the first ones of one
    permutation of the N rows, so larger fractions remove supersets)."""
    _check_fraction("fraction", fraction)
    cloud = _cloud(points, labels, intensity)
    n = cloud.points.shape[0]
    keep = np.ones(n, dtype=bool)
    keep[rng.permutation(n)[: round(fraction * n)]] = False
    return cloud.take(keep)


def range_noise(
    points: Array, labels: Array | None, intensity: Array | None, rng: np.random.Generator, *, sigma_m: float
) -> Cloud:
    """Gaussian range error along each ray: r' = max(r + sigma_m n, MIN_RANGE_M), n ~ N(0, 1) per point,
    p' = p r' / r (the direction is kept). Draws N standard normals."""
    if not sigma_m >= 0:
        raise InputArrayError(f"sigma_m: expected metres >= 0, got {sigma_m!r}")
    cloud = _cloud(points, labels, intensity)
    n = rng.standard_normal(cloud.points.shape[0])
    r = ranges(cloud.points)
    return cloud._replace(points=_move(cloud.points, r, np.maximum(r + sigma_m * n, MIN_RANGE_M)))


def fog(
    points: Array,
    labels: Array | None,
    intensity: Array | None,
    rng: np.random.Generator,
    *,
    extinction_per_m: float,
    backscatter_range_m: float = 5.0,
    min_range_m: float = 0.5,
) -> Cloud:
    """Fog of extinction coefficient alpha = ``extinction_per_m`` (1/m; visibility ln(20) / alpha, about
    600 m at 0.005, 150 m at 0.02, 50 m at 0.06).

    The pulse of every ray is first scattered by the fog at s = E / alpha, E ~ Exp(1). If
    min_range_m <= s < min(r, backscatter_range_m) the sensor records that back-scatter (only near
    scattering returns enough light): the point moves to range s on its ray (label 0, intensity 0).
    Otherwise the hard return survives the two-way Beer-Lambert attenuation with probability
    exp(-2 alpha r), else it is removed. Draws 2 N values (E, then the survival uniforms).
    """
    if not extinction_per_m >= 0:
        raise InputArrayError(f"extinction_per_m: expected 1/m >= 0, got {extinction_per_m!r}")
    cloud = _cloud(points, labels, intensity)
    n = cloud.points.shape[0]
    e, u_survive = rng.standard_exponential(n), rng.random(n)
    r = ranges(cloud.points)
    s = e / extinction_per_m if extinction_per_m > 0 else np.full(n, np.inf)
    scattered = (s >= min_range_m) & (s < np.minimum(r, backscatter_range_m))
    survives = u_survive < np.exp(-2.0 * extinction_per_m * r)
    return _moved(cloud, scattered, r, np.where(scattered, s, r)).take(scattered | survives)


def snow(
    points: Array,
    labels: Array | None,
    intensity: Array | None,
    rng: np.random.Generator,
    *,
    rate: float,
    max_range_m: float = 15.0,
    min_range_m: float = 0.5,
) -> Cloud:
    """Snowfall: each return is, with probability ``rate``, replaced by the echo of a flake on its ray at
    range s ~ U[lo, hi], lo = min(min_range_m, r), hi = min(r, max_range_m) (label 0, intensity 0).
    Draws 2 N uniforms (hit, position)."""
    _check_fraction("rate", rate)
    cloud = _cloud(points, labels, intensity)
    n = cloud.points.shape[0]
    u_hit, u_pos = rng.random(n), rng.random(n)
    r = ranges(cloud.points)
    lo = np.minimum(min_range_m, r)
    hi = np.minimum(r, max_range_m)
    return _moved(cloud, u_hit < rate, r, lo + u_pos * np.maximum(hi - lo, 0.0))


def crosstalk(
    points: Array,
    labels: Array | None,
    intensity: Array | None,
    rng: np.random.Generator,
    *,
    fraction: float,
    max_range_m: float = 100.0,
    min_range_m: float = 0.5,
) -> Cloud:
    """Crosstalk from another LiDAR: each return is, with probability ``fraction``, moved along its ray to
    a random range s ~ U[min_range_m, max_range_m] (label 0, intensity 0). Draws 2 N uniforms."""
    _check_fraction("fraction", fraction)
    if not 0 <= min_range_m <= max_range_m:
        raise InputArrayError(f"crosstalk ranges: need 0 <= min <= max, got {min_range_m}, {max_range_m}")
    cloud = _cloud(points, labels, intensity)
    n = cloud.points.shape[0]
    u_hit, u_pos = rng.random(n), rng.random(n)
    r = ranges(cloud.points)
    return _moved(cloud, u_hit < fraction, r, min_range_m + u_pos * (max_range_m - min_range_m))


def _check_fraction(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise InputArrayError(f"{name}: expected a fraction in [0, 1], got {value!r}")


def _move(points: Array, r: Array, new_r: Array) -> Array:
    """p' = p new_r / r `[N, 3]` float32 (rows at the origin stay there)."""
    scale = np.divide(new_r, r, out=np.ones_like(r), where=r > 0)
    return (points * scale[:, None]).astype(np.float32)


def _moved(cloud: Cloud, rows: Array, r: Array, new_r: Array) -> Cloud:
    """The cloud with the points of ``rows`` `[N]` bool moved to ranges ``new_r`` and made spurious
    returns (label 0, intensity 0)."""
    points = cloud.points.copy()
    points[rows] = _move(cloud.points[rows], r[rows], new_r[rows])
    labels = None if cloud.labels is None else np.where(rows, 0, cloud.labels).astype(cloud.labels.dtype)
    intensity = None
    if cloud.intensity is not None:
        intensity = np.where(rows, 0, cloud.intensity).astype(cloud.intensity.dtype)
    return Cloud(points, labels, intensity)
