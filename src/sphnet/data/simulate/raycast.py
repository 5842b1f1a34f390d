"""Analytic ray casting of a :class:`~sphnet.data.simulate.scene.Scene` by a spinning LiDAR.

Conventions (see also :mod:`sphnet.data.sensors`):
    * Rays are cast in the *vehicle frame at sweep start* (the scene frame). Ray (beam b, column c) starts
      at ``o_c = t_mount + v * time_c`` (``v`` = ego velocity, ``time_c = c / (W * rate)``) and points along
      ``R_mount d_b,c`` with ``d = (cos e_b cos a, cos e_b sin a, sin e_b)``, ``a = 2 pi c / W + offset_b``.
    * Internally the ray grid is `[H, W]` with rows sorted by elevation, highest first (row 0 = top);
      ``RayBundle.ring_of_row`` maps rows back to the profile's beam (ring) order.
    * Output points are in firing order (column by column, beams in ring order within a column).

Intersection formulas (ray ``o + t d``, smallest ``t > EPS`` wins; ``EPS = 1e-6`` m):
    * ground plane ``z = g0 + gx x + gy y``: ``t = (g0 + gx ox + gy oy - oz) / (dz - gx dx - gy dy)``;
    * box (yaw psi): slab test in the box frame, ``t = max_i min(t1_i, t2_i)`` if that is
      ``<= min_i max(t1_i, t2_i)``;
    * vertical cylinder: ``|p_xy + t d_xy|^2 = r^2`` with ``z0 <= z <= z1``, plus the two caps;
    * ellipsoid: ``|(o - c + t d) / s|^2 = 1``.

Window culling: each primitive's bounding box (Minkowski-expanded by the ego displacement during the
sweep) is seen from the sensor under a range of elevations and azimuths; only the rays in that
row x column window (contiguous slices, split at the azimuth wrap) are tested; windows of at most
``_BATCH_AREA`` rays are gathered and tested together in one vectorised pass. Every intersection is
elementwise IEEE arithmetic and the winner per ray is the smallest (t, primitive id) in both paths, so
the windowed cast equals the brute-force cast bitwise.

Post-processing (one ``np.random.Generator`` per scan, drawn over the full grid in a fixed order):
    * range ``r = round((t + sigma n) / q) * q`` (noise ``sigma``, resolution ``q`` from the profile);
    * received power ``P = rho cos(theta) / t^2``; a return is kept with probability
      ``sigmoid((ln P - ln tau) / s) * (1 - p_random)``, ``tau = rho_ref / max_range^2`` by default
      (a target of reflectivity ``rho_ref`` at normal incidence is seen half the time at max range);
    * intensity ``= clip(rho (0.5 + 0.5 cos theta) + e, 0, 1)``, ``e`` uniform with std sigma_i.
"""

from __future__ import annotations

import functools
import math
import zlib
from dataclasses import dataclass, field

import numpy as np

from sphnet.data.sensors import Mount, Rig, SensorProfile, load_sensor
from sphnet.data.simulate.scene import Scene
from sphnet.errors import ConfigError

__all__ = [
    "RayBundle",
    "RigScan",
    "Scan",
    "SimulationOptions",
    "cast_grid",
    "make_rays",
    "scan_rig",
    "scan_scene",
    "sensor_seed",
]

EPS = 1e-6


@dataclass(frozen=True)
class SimulationOptions:
    """Knobs of the sensor model (defaults give a realistic scan; switch parts off for tests).

    Attributes:
        noise: add range noise and quantisation.
        dropout: drop returns by received power and at random.
        reference_reflectivity: rho_ref in ``tau = rho_ref / max_range^2`` (when power_threshold is None).
        power_threshold: tau, or None for the default.
        dropout_softness: s, width of the logistic in ln P.
        random_dropout: p_random, probability of losing any return.
        intensity_noise: sigma_i.
        ego_velocity: `[3]` m/s of the vehicle in its own frame during the sweep (translation only).
        compensate_ego_motion: express points in the sensor frame at sweep start instead of the sensor
            frame at each point's firing time (the raw, distorted output).
        windowed: use window culling (False: brute force, for tests).
    """

    noise: bool = True
    dropout: bool = True
    reference_reflectivity: float = 0.05
    power_threshold: float | None = None
    dropout_softness: float = 0.5
    random_dropout: float = 0.01
    intensity_noise: float = 0.03
    ego_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    compensate_ego_motion: bool = False
    windowed: bool = True

    def __post_init__(self) -> None:
        if len(self.ego_velocity) != 3 or not all(math.isfinite(v) for v in self.ego_velocity):
            raise ConfigError(f"ego_velocity must be three finite numbers (m/s), got {self.ego_velocity!r}")
        object.__setattr__(self, "ego_velocity", tuple(float(v) for v in self.ego_velocity))
        if not (0.0 <= self.random_dropout < 1.0) or self.dropout_softness <= 0:
            raise ConfigError("random_dropout must lie in [0, 1) and dropout_softness be > 0")


@dataclass(frozen=True)
class RayBundle:
    """Rays of one sweep; grids `[H, W]` have rows sorted by elevation (top first)."""

    profile: SensorProfile
    mount: Mount
    ring_of_row: np.ndarray  # [H] profile beam index of each row
    row_of_ring: np.ndarray  # [H] inverse permutation
    elevation: np.ndarray  # [H] radians, descending
    sensor_dirs: np.ndarray  # [3, H, W] unit directions in the sensor frame
    dirs: np.ndarray  # [3, H, W] unit directions in the vehicle frame
    origins: np.ndarray  # [3, 1, W] or [3, 1, 1] ray origins in the vehicle frame
    time: np.ndarray  # [W] firing time of each column, seconds from sweep start
    displacement: np.ndarray  # [3] ego displacement over the sweep, v * T
    max_offset: float  # max |azimuth offset|, radians

    @property
    def shape(self) -> tuple[int, int]:
        return self.dirs.shape[1], self.dirs.shape[2]


@functools.lru_cache(maxsize=32)
def make_rays(
    profile: SensorProfile,
    mount: Mount,
    ego_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> RayBundle:
    """Rays of ``profile`` mounted at ``mount`` (cached; the arrays are read-only)."""
    elev = profile.elevation_rad()
    ring_of_row = np.argsort(-elev, kind="stable")
    row_of_ring = np.argsort(ring_of_row, kind="stable")
    e = elev[ring_of_row][:, None]  # [H, 1]
    width = profile.columns
    az = 2.0 * np.pi * np.arange(width) / width  # [W]
    a = az[None, :] + profile.azimuth_offset_rad()[ring_of_row][:, None]  # [H, W]
    ce = np.cos(e)
    sensor_dirs = np.stack([ce * np.cos(a), ce * np.sin(a), np.broadcast_to(np.sin(e), a.shape)])  # [3, H, W]
    rot = mount.rotation()
    if np.array_equal(rot, np.eye(3)):
        dirs = sensor_dirs.copy()
    else:
        dirs = np.einsum("ij,jhw->ihw", rot, sensor_dirs)
    time = np.arange(width) / (width * profile.rate_hz)
    vel = np.asarray(ego_velocity, dtype=np.float64)
    if np.any(vel != 0):
        origins = (mount.translation()[:, None] + vel[:, None] * time[None, :])[:, None, :]  # [3, 1, W]
    else:
        origins = mount.translation()[:, None, None]  # [3, 1, 1]
    bundle = RayBundle(
        profile=profile,
        mount=mount,
        ring_of_row=ring_of_row,
        row_of_ring=row_of_ring,
        elevation=elev[ring_of_row],
        sensor_dirs=np.ascontiguousarray(sensor_dirs),
        dirs=np.ascontiguousarray(dirs),
        origins=origins,
        time=time,
        displacement=vel * profile.sweep_time,
        max_offset=float(np.max(np.abs(profile.azimuth_offset_rad()))),
    )
    for arr in (
        bundle.ring_of_row,
        bundle.row_of_ring,
        bundle.elevation,
        bundle.sensor_dirs,
        bundle.dirs,
        bundle.origins,
        bundle.time,
        bundle.displacement,
    ):
        arr.flags.writeable = False
    return bundle


# ---------------------------------------------------------------------------------------------- windows


def _windows(
    scene: Scene,
    rays: RayBundle,
    max_range: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per non-ground primitive: rows [r0, r1), columns [c0, c1) (c1 may exceed W: wraps) and a keep flag.

    Each primitive's bounding box (yawed, half extents grown by the ego displacement per local axis) is
    projected into the sensor frame at sweep start. Elevations are bounded with the box's z range and its
    horizontal distance range (a bounding circle); azimuths by the extreme azimuths of the 8 corners,
    valid unless the sensor's spin axis passes through the box (then: all columns).

    Returns (keep [P-1] bool, r0, r1, c0, c1 [P-1] int).
    """
    width = rays.shape[1]
    center, half, yaw = scene.bounding_boxes()  # [P-1, 3], [P-1, 3], [P-1]
    cos_y, sin_y = np.cos(yaw), np.sin(yaw)
    disp = rays.displacement
    if np.any(disp != 0):
        # a ray from o + delta hits p where a ray from o hits p - delta: Minkowski sum with the segment
        # [-disp, 0], i.e. shift by -disp / 2 and grow by |disp| / 2 per local axis
        center = center - disp / 2
        local = np.stack(
            [
                disp[0] * cos_y + disp[1] * sin_y,
                disp[1] * cos_y - disp[0] * sin_y,
                np.full_like(yaw, disp[2]),
            ],
            axis=1,
        )
        half = half + np.abs(local) / 2
    sel = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=np.float64)  # [8, 3]
    lx, ly, lz = (sel[None, :, :] * half[:, None, :]).transpose(2, 0, 1)  # [P-1, 8] each
    corners = np.stack(
        [
            center[:, None, 0] + lx * cos_y[:, None] - ly * sin_y[:, None],
            center[:, None, 1] + lx * sin_y[:, None] + ly * cos_y[:, None],
            center[:, None, 2] + lz,
        ],
        axis=-1,
    )  # [P-1, 8, 3]
    cs = rays.mount.vehicle_to_sensor(corners.reshape(-1, 3)).reshape(-1, 8, 3)
    mid = cs.mean(axis=1)  # [P-1, 3]
    radius_xy = np.sqrt(((cs[..., :2] - mid[:, None, :2]) ** 2).sum(-1)).max(1)
    radius_3d = np.sqrt((half**2).sum(-1))
    dist_xy = np.hypot(mid[:, 0], mid[:, 1])
    keep = np.sqrt((mid**2).sum(-1)) - radius_3d <= max_range
    zmin, zmax = cs[..., 2].min(1), cs[..., 2].max(1)
    rho_min = np.maximum(dist_xy - radius_xy, 0.0)
    rho_max = dist_xy + radius_xy
    if rays.mount.roll == 0 and rays.mount.pitch == 0:
        # upright sensor: exact horizontal distance range of the yawed footprint (rectangle)
        qx, qy = rays.mount.x - center[:, 0], rays.mount.y - center[:, 1]
        u = np.abs(qx * cos_y + qy * sin_y) - half[:, 0]
        v = np.abs(qy * cos_y - qx * sin_y) - half[:, 1]
        rho_min = np.hypot(np.maximum(u, 0.0), np.maximum(v, 0.0))
        rho_max = np.hypot(cs[..., 0], cs[..., 1]).max(1)
    e_hi = np.where(zmax >= 0, np.arctan2(zmax, rho_min), np.arctan2(zmax, rho_max))
    e_lo = np.where(zmin >= 0, np.arctan2(zmin, rho_max), np.arctan2(zmin, rho_min))
    neg_elev = -rays.elevation  # ascending
    r0 = np.searchsorted(neg_elev, -e_hi - 1e-9, side="left")
    r1 = np.searchsorted(neg_elev, -e_lo + 1e-9, side="right")
    # does the spin axis (line t_mount + s * R e_z) pass through the box? slab test in the box frame
    axis_o = rays.mount.translation()[None, :] - center
    axis_d = np.broadcast_to(rays.mount.rotation()[:, 2], center.shape)
    lo_o = np.stack(
        [
            axis_o[:, 0] * cos_y + axis_o[:, 1] * sin_y,
            axis_o[:, 1] * cos_y - axis_o[:, 0] * sin_y,
            axis_o[:, 2],
        ],
        1,
    )
    lo_d = np.stack(
        [
            axis_d[:, 0] * cos_y + axis_d[:, 1] * sin_y,
            axis_d[:, 1] * cos_y - axis_d[:, 0] * sin_y,
            axis_d[:, 2],
        ],
        1,
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - lo_o) / lo_d, (half - lo_o) / lo_d
    parallel = np.abs(lo_d) < 1e-12
    inside_slab = np.abs(lo_o) <= half
    s_lo = np.where(parallel, np.where(inside_slab, -np.inf, np.inf), np.fmin(t1, t2)).max(1)
    s_hi = np.where(parallel, np.where(inside_slab, np.inf, -np.inf), np.fmax(t1, t2)).min(1)
    full = s_lo <= s_hi
    a_c = np.arctan2(mid[:, 1], mid[:, 0])
    delta = np.arctan2(cs[..., 1], cs[..., 0]) - a_c[:, None]
    delta = (delta + np.pi) % (2 * np.pi) - np.pi
    step = 2 * np.pi / width
    c0 = np.floor((a_c + delta.min(1) - rays.max_offset) / step).astype(np.int64) - 1
    c1 = np.ceil((a_c + delta.max(1) + rays.max_offset) / step).astype(np.int64) + 2
    full |= (c1 - c0) >= width
    span = np.where(full, width, c1 - c0)
    c0 = np.where(full, 0, c0 % width)
    keep &= r1 > r0
    return keep, r0, r1, c0, c0 + span


# ----------------------------------------------------------------------------------------- intersectors


def _hit_box(
    dx: np.ndarray,
    dy: np.ndarray,
    dz: np.ndarray,
    ox: np.ndarray,
    oy: np.ndarray,
    oz: np.ndarray,
    cen: np.ndarray,
    half: np.ndarray,
    cos_y: float,
    sin_y: float,
) -> np.ndarray:
    """t `[h, w]` of the first entry into a yawed box (inf where missed)."""
    px, py, pz = ox - cen[0], oy - cen[1], oz - cen[2]
    lx = px * cos_y + py * sin_y
    ly = py * cos_y - px * sin_y
    ldx = dx * cos_y + dy * sin_y
    ldy = dy * cos_y - dx * sin_y
    hx, hy, hz = half
    ix = 1.0 / ldx
    t1, t2 = (-hx - lx) * ix, (hx - lx) * ix
    tn, tf = np.fmin(t1, t2), np.fmax(t1, t2)
    iy = 1.0 / ldy
    t1, t2 = (-hy - ly) * iy, (hy - ly) * iy
    tn, tf = np.fmax(tn, np.fmin(t1, t2)), np.fmin(tf, np.fmax(t1, t2))
    iz = 1.0 / dz
    t1, t2 = (-hz - pz) * iz, (hz - pz) * iz
    tn, tf = np.fmax(tn, np.fmin(t1, t2)), np.fmin(tf, np.fmax(t1, t2))
    return np.where((tn <= tf) & (tn > EPS), tn, np.inf)


def _hit_cylinder(
    dx: np.ndarray,
    dy: np.ndarray,
    dz: np.ndarray,
    ox: np.ndarray,
    oy: np.ndarray,
    oz: np.ndarray,
    cyl: np.ndarray,
    oz_min: float,
    oz_max: float,
) -> np.ndarray:
    """t `[h, w]` of the first hit of a capped vertical cylinder (inf where missed)."""
    cx, cy, z0, z1, r = cyl
    px, py = ox - cx, oy - cy
    a = dx * dx + dy * dy
    bh = px * dx + py * dy
    cc = px * px + py * py - r * r
    disc = bh * bh - a * cc
    t = (-bh - np.sqrt(disc)) / a
    z = oz + t * dz
    best = np.where((disc >= 0) & (t > EPS) & (z >= z0) & (z <= z1), t, np.inf)
    for zc, needed in ((z1, oz_max > z1), (z0, oz_min < z0)):  # a cap is visible only from its side
        if np.any(needed):
            tc = (zc - oz) / dz
            qx, qy = px + tc * dx, py + tc * dy
            best = np.where(needed & (tc > EPS) & (qx * qx + qy * qy <= r * r) & (tc < best), tc, best)
    return best


def _hit_ellipsoid(
    dx: np.ndarray,
    dy: np.ndarray,
    dz: np.ndarray,
    ox: np.ndarray,
    oy: np.ndarray,
    oz: np.ndarray,
    cen: np.ndarray,
    axes: np.ndarray,
) -> np.ndarray:
    """t `[h, w]` of the first hit of an axis-aligned ellipsoid (inf where missed)."""
    ax, ay, az = axes
    px, py, pz = (ox - cen[0]) / ax, (oy - cen[1]) / ay, (oz - cen[2]) / az
    qx, qy, qz = dx / ax, dy / ay, dz / az
    a = qx * qx + qy * qy + qz * qz
    bh = px * qx + py * qy + pz * qz
    cc = px * px + py * py + pz * pz - 1.0
    disc = bh * bh - a * cc
    t = (-bh - np.sqrt(disc)) / a
    return np.where((disc >= 0) & (t > EPS), t, np.inf)


_BATCH_AREA = 800  # windows up to this many rays are cast together (saves per-call overhead; tuned)


def _cast_small(
    scene: Scene,
    rays: RayBundle,
    t_best: np.ndarray,
    prim: np.ndarray,
    ks: np.ndarray,
    r0s: np.ndarray,
    r1s: np.ndarray,
    c0s: np.ndarray,
    c1s: np.ndarray,
    cos_y: np.ndarray,
    sin_y: np.ndarray,
    oz_min: float,
    oz_max: float,
) -> None:
    """Cast the small windows of primitives ``ks`` in one vectorised pass and merge into t_best/prim.

    Same intersection formulas with per-ray parameters (bitwise the same numbers as one call per
    primitive). The winner per ray is the smallest (t, primitive id), as in the primitive-by-primitive loop.
    """
    width = rays.shape[1]
    nr, nc = r1s[ks] - r0s[ks], c1s[ks] - c0s[ks]
    area = nr * nc
    owner = np.repeat(np.arange(len(ks)), area)  # window of each candidate ray
    local = np.arange(area.sum()) - np.repeat(np.cumsum(area) - area, area)
    row = r0s[ks][owner] + local // nc[owner]
    col = (c0s[ks][owner] + local % nc[owner]) % width
    flat = row * width + col
    kk = ks[owner]  # primitive index (0-based, no ground)
    d = np.take(rays.dirs.reshape(3, -1), flat, axis=1)
    o = rays.origins[:, 0, :]
    o = np.take(o, col, axis=1) if o.shape[1] > 1 else o[:, :1]
    t = np.full(len(flat), np.inf)
    n_box, n_cyl = scene.n_boxes, scene.n_cylinders
    for kind, lo, hi in (
        (0, 0, n_box),
        (1, n_box, n_box + n_cyl),
        (2, n_box + n_cyl, scene.n_primitives - 1),
    ):
        a, b = np.searchsorted(kk, lo), np.searchsorted(kk, hi)  # kk is sorted: one slice per kind
        if a == b:
            continue
        j = kk[a:b] - lo
        dm, om = d[:, a:b], (o[:, a:b] if o.shape[1] > 1 else o)
        if kind == 0:
            cen = np.take(np.ascontiguousarray(scene.box_center.T), j, axis=1)
            half = np.take(np.ascontiguousarray(scene.box_half.T), j, axis=1)
            t[a:b] = _hit_box(dm[0], dm[1], dm[2], om[0], om[1], om[2], cen, half, cos_y[j], sin_y[j])
        elif kind == 1:
            cyl = np.take(np.ascontiguousarray(scene.cyl.T), j, axis=1)
            t[a:b] = _hit_cylinder(dm[0], dm[1], dm[2], om[0], om[1], om[2], cyl, oz_min, oz_max)
        else:
            cen = np.take(np.ascontiguousarray(scene.ell_center.T), j, axis=1)
            axes = np.take(np.ascontiguousarray(scene.ell_axes.T), j, axis=1)
            t[a:b] = _hit_ellipsoid(dm[0], dm[1], dm[2], om[0], om[1], om[2], cen, axes)
    ok = np.flatnonzero(t < np.inf)
    if not len(ok):
        return
    flat, t, pid = flat[ok], t[ok], kk[ok] + 1
    tb, pb = t_best.reshape(-1), prim.reshape(-1)
    old_t = tb[flat]
    np.minimum.at(tb, flat, t)  # per ray: the smallest t of the old value and all candidates
    new_t = tb[flat]
    best = t == new_t
    f, p_best = flat[best], pid[best].astype(pb.dtype)
    pb[f[old_t[best] > new_t[best]]] = np.iinfo(pb.dtype).max  # old winner lost: forget its id
    np.minimum.at(pb, f, p_best)  # ties go to the smallest primitive id


def cast_grid(
    scene: Scene,
    rays: RayBundle,
    max_range: float | None = None,
    windowed: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Cast every ray of ``rays`` into ``scene``.

    Returns:
        t: `[H, W]` float64 distance along each (unit) ray to the first hit, inf where nothing is hit
            within ``max_range`` (default: the profile's).
        prim: `[H, W]` int32 primitive id of the hit (0 ground, see Scene), -1 where none.
    """
    max_range = rays.profile.max_range if max_range is None else float(max_range)
    height, width = rays.shape
    dx, dy, dz = rays.dirs
    ox, oy, oz = rays.origins
    g0, gx, gy = scene.ground
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        tg = (g0 + gx * ox + gy * oy - oz) / (dz - gx * dx - gy * dy)
        hit = tg > EPS
        t_best = np.where(hit, tg, np.inf)
        prim = np.where(hit, 0, -1).astype(np.int32)
        n_box, n_cyl = scene.n_boxes, scene.n_cylinders
        oz_min, oz_max = float(oz.min()), float(oz.max())
        cos_y, sin_y = np.cos(scene.box_yaw), np.sin(scene.box_yaw)
        if windowed:
            keep, r0s, r1s, c0s, c1s = _windows(scene, rays, max_range)
        else:
            n = scene.n_primitives - 1
            keep = np.ones(n, bool)
            r0s, r1s = np.zeros(n, np.int64), np.full(n, height)
            c0s, c1s = np.zeros(n, np.int64), np.full(n, width)
        area = (r1s - r0s) * (c1s - c0s)
        small = keep & (area <= _BATCH_AREA) if windowed else np.zeros_like(keep)
        for k in np.flatnonzero(keep & ~small):  # large windows: one primitive at a time
            r0, r1, c0, c1 = int(r0s[k]), int(r1s[k]), int(c0s[k]), int(c1s[k])
            spans = [(c0, c1)] if c1 <= width else [(c0, width), (0, c1 - width)]
            for a, b in spans:
                wdx, wdy, wdz = dx[r0:r1, a:b], dy[r0:r1, a:b], dz[r0:r1, a:b]
                wox, woy, woz = (
                    ox[:, a:b] if ox.shape[1] > 1 else ox,
                    oy[:, a:b] if oy.shape[1] > 1 else oy,
                    oz[:, a:b] if oz.shape[1] > 1 else oz,
                )
                if k < n_box:
                    t = _hit_box(
                        wdx,
                        wdy,
                        wdz,
                        wox,
                        woy,
                        woz,
                        scene.box_center[k],
                        scene.box_half[k],
                        cos_y[k],
                        sin_y[k],
                    )
                elif k < n_box + n_cyl:
                    t = _hit_cylinder(wdx, wdy, wdz, wox, woy, woz, scene.cyl[k - n_box], oz_min, oz_max)
                else:
                    j = k - n_box - n_cyl
                    t = _hit_ellipsoid(wdx, wdy, wdz, wox, woy, woz, scene.ell_center[j], scene.ell_axes[j])
                tb = t_best[r0:r1, a:b]
                closer = t < tb
                np.copyto(tb, t, where=closer)
                np.copyto(prim[r0:r1, a:b], k + 1, where=closer)
        if small.any():
            _cast_small(
                scene,
                rays,
                t_best,
                prim,
                np.flatnonzero(small),
                r0s,
                r1s,
                c0s,
                c1s,
                cos_y,
                sin_y,
                oz_min,
                oz_max,
            )
    far = t_best > max_range
    t_best[far] = np.inf
    prim[far] = -1
    return t_best, prim


# ------------------------------------------------------------------------------------------ scan output


@dataclass(frozen=True)
class Scan:
    """One simulated sweep, points in firing order.

    Attributes:
        sensor: profile name.
        points: `[N, 3]` float32, sensor frame (at each point's firing time unless ego motion is compensated).
        intensity: `[N]` float32 in [0, 1].
        semantic: `[N]` uint32 SemanticKITTI raw ids.  instance: `[N]` uint32 (0 for stuff).
        ring: `[N]` int32 beam index in the profile's order.  column: `[N]` int32.
        range: `[N]` float32 measured range, metres.  time: `[N]` float32 seconds from sweep start.
        mount, ego_velocity, compensated: the pose and motion the scan was taken with.
    """

    sensor: str
    points: np.ndarray
    intensity: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray
    ring: np.ndarray
    column: np.ndarray
    range: np.ndarray
    time: np.ndarray
    mount: Mount = field(default_factory=Mount)
    ego_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    compensated: bool = False

    def __len__(self) -> int:
        return len(self.range)

    @functools.cached_property
    def points_vehicle(self) -> np.ndarray:
        """`[N, 3]` float32, vehicle frame at sweep start: ``R p + t (+ v * time unless compensated)``."""
        p = self.mount.sensor_to_vehicle(self.points)
        if not self.compensated and any(self.ego_velocity):
            p += np.outer(self.time.astype(np.float64), self.ego_velocity)
        return p.astype(np.float32)


def sensor_seed(seed: int | tuple[int, ...], name: str) -> list[int]:
    """Entropy for the per-scan noise stream of sensor ``name``: independent of the other sensors."""
    base = [int(s) for s in (seed if isinstance(seed, tuple | list) else (seed,))]
    return [*base, zlib.crc32(name.encode())]


def _hit_points(
    idx: np.ndarray, t: np.ndarray, d: np.ndarray, o: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Hit points `[3, n]` and directions `[3, n]` of the rays ``idx`` (t `[N]`, d `[3, N]`, o `[3, N|1]`)."""
    di = np.take(d, idx, axis=1)
    oi = np.take(o, idx, axis=1) if o.shape[1] > 1 else o
    return oi + t[idx] * di, di


def _incidence_cos(scene: Scene, prim: np.ndarray, t: np.ndarray, d: np.ndarray, o: np.ndarray) -> np.ndarray:
    """|cos| `[N]` of the angle between ray and surface normal for rays d `[3, N]` from o `[3, N|1]` that hit
    primitive prim `[N]` at distance t `[N]` (entries with prim < 0: the ground formula, unused)."""
    nb, nc = scene.n_boxes, scene.n_cylinders
    g = np.array([-scene.ground[1], -scene.ground[2], 1.0])
    g /= np.sqrt(g @ g)
    cos = np.abs(d[0] * g[0] + d[1] * g[1] + d[2] * g[2])  # ground, on the whole grid
    idx = np.flatnonzero((prim >= 1) & (prim < 1 + nb))
    if len(idx):
        pi, di = _hit_points(idx, t, d, o)
        # box frame: the hit face is the one whose normalised coordinate |l_i| / h_i is largest
        tab = np.concatenate(
            [
                scene.box_center,
                np.cos(scene.box_yaw)[:, None],
                np.sin(scene.box_yaw)[:, None],
                1.0 / scene.box_half,
            ],
            axis=1,
        )
        tab = np.take(np.ascontiguousarray(tab.T), prim[idx] - 1, axis=1)  # [8, n]
        qx, qy = pi[0] - tab[0], pi[1] - tab[1]
        dx, dy = di[0], di[1]
        ax = np.abs(qx * tab[3] + qy * tab[4]) * tab[5]
        ay = np.abs(qy * tab[3] - qx * tab[4]) * tab[6]
        az = np.abs(pi[2] - tab[2]) * tab[7]
        cos[idx] = np.where(
            (ax >= ay) & (ax >= az),
            np.abs(dx * tab[3] + dy * tab[4]),
            np.where(ay >= az, np.abs(dy * tab[3] - dx * tab[4]), np.abs(di[2])),
        )
    idx = np.flatnonzero((prim >= 1 + nb) & (prim < 1 + nb + nc))
    if len(idx):
        pi, di = _hit_points(idx, t, d, o)
        cyl = np.take(np.ascontiguousarray(scene.cyl.T), prim[idx] - 1 - nb, axis=1)  # [5, n]
        qx, qy, pz = pi[0] - cyl[0], pi[1] - cyl[1], pi[2]
        rad = np.hypot(qx, qy)
        side = np.abs(rad - cyl[4]) < np.minimum(np.abs(pz - cyl[3]), np.abs(pz - cyl[2]))
        cos[idx] = np.where(side, np.abs(qx * di[0] + qy * di[1]) / np.maximum(rad, 1e-12), np.abs(di[2]))
    idx = np.flatnonzero(prim >= 1 + nb + nc)
    if len(idx):
        pi, di = _hit_points(idx, t, d, o)
        j = prim[idx] - 1 - nb - nc
        cen = np.take(np.ascontiguousarray(scene.ell_center.T), j, axis=1)
        inv2 = np.take(np.ascontiguousarray(1.0 / scene.ell_axes.T**2), j, axis=1)
        n = [(pi[i] - cen[i]) * inv2[i] for i in range(3)]
        cos[idx] = np.abs(n[0] * di[0] + n[1] * di[1] + n[2] * di[2]) / np.sqrt(
            n[0] * n[0] + n[1] * n[1] + n[2] * n[2]
        )
    return cos


def scan_scene(
    scene: Scene,
    sensor: SensorProfile | str,
    mount: Mount | None = None,
    options: SimulationOptions | None = None,
    rng: np.random.Generator | int | tuple[int, ...] | list[int] | None = None,
) -> Scan:
    """Simulate one sweep of ``sensor`` at ``mount`` (default: straight, profile height) over ``scene``.

    ``rng`` seeds the noise; default: ``sensor_seed(scene.seed, profile.name)``. The random draws cover
    the full ray grid in a fixed order, so they do not depend on which rays hit.
    """
    profile = load_sensor(sensor)
    mount = Mount.for_sensor(profile) if mount is None else mount
    options = SimulationOptions() if options is None else options
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(sensor_seed(scene.seed, profile.name) if rng is None else rng)
    rays = make_rays(profile, mount, options.ego_velocity)
    t, prim = cast_grid(scene, rays, windowed=options.windowed)
    height, width = rays.shape
    # everything below works on the flat ray grid [H * W] (row-major, rows sorted by elevation)
    t = t.ravel()
    prim = prim.ravel()
    hit = (prim >= 0) & (t >= profile.min_range)
    tt = np.where(hit, t, 1.0)
    pid = np.where(hit, prim, -1)
    d = rays.dirs.reshape(3, -1)  # [3, H*W]
    o = (
        np.broadcast_to(rays.origins, (3, height, width)).reshape(3, -1)
        if rays.origins.shape[2] > 1
        else rays.origins.reshape(3, 1)
    )
    cos_inc = _incidence_cos(scene, pid, tt, d, o)
    semantic = scene.label[pid]
    instance = scene.instance[pid]
    rho = scene.reflectivity[pid]
    g = np.flatnonzero(pid == 0)
    if len(g):
        pg, _ = _hit_points(g, tt, d[:2], o[:2])
        semantic[g], rho[g] = scene.ground_labels(pg[0], pg[1])
    noise = rng.standard_normal(height * width, dtype=np.float32)
    uniform = rng.random(height * width, dtype=np.float32)
    noise_i = rng.random(height * width, dtype=np.float32)  # uniform: cheaper than normal, same std below
    r = tt
    if options.noise:
        r = r + profile.range_noise * noise
        if profile.range_resolution > 0:
            r = np.round(r / profile.range_resolution) * profile.range_resolution
    keep = hit & (r >= profile.min_range) & (r <= profile.max_range)
    if options.dropout:
        tau = (
            options.power_threshold
            if options.power_threshold is not None
            else options.reference_reflectivity / profile.max_range**2
        )
        # float32 is precise enough for a probability and halves the cost of log / exp
        power = (np.maximum(rho * cos_inc, 1e-30) / (tt * tt)).astype(np.float32)
        z = (np.log(power) - np.float32(math.log(tau))) * np.float32(1.0 / options.dropout_softness)
        np.clip(z, -50.0, 50.0, out=z)
        keep &= uniform * (1.0 + np.exp(-z)) < np.float32(1.0 - options.random_dropout)
    # kept returns in firing order: view the grid as [W, ring]
    col, ring = np.nonzero(keep.reshape(height, width)[rays.row_of_ring].T)
    flat = rays.row_of_ring[ring] * width + col
    r_k = r[flat]
    if options.compensate_ego_motion:
        o_k = np.take(o, flat, axis=1) if o.shape[1] > 1 else o
        p_sensor = rays.mount.vehicle_to_sensor((o_k + r_k * np.take(d, flat, axis=1)).T)
    else:
        p_sensor = np.empty((len(flat), 3), dtype=np.float32)
        for i in range(3):
            p_sensor[:, i] = r_k * rays.sensor_dirs[i].reshape(-1)[flat]
    intensity = rho[flat] * (0.5 + 0.5 * cos_inc[flat])
    if options.intensity_noise > 0:
        intensity = intensity + options.intensity_noise * math.sqrt(12.0) * (noise_i[flat] - 0.5)
    return Scan(
        sensor=profile.name,
        points=np.ascontiguousarray(p_sensor, dtype=np.float32),
        intensity=np.clip(intensity, 0.0, 1.0).astype(np.float32),
        semantic=semantic[flat].astype(np.uint32),
        instance=instance[flat].astype(np.uint32),
        ring=ring.astype(np.int32),
        column=col.astype(np.int32),
        range=r_k.astype(np.float32),
        time=rays.time[col].astype(np.float32),
        mount=rays.mount,
        ego_velocity=options.ego_velocity,
        compensated=options.compensate_ego_motion,
    )


@dataclass(frozen=True)
class RigScan:
    """Merged sweep of a rig: arrays as in :class:`Scan` (vehicle frame), plus ``sensor_index`` `[N]`."""

    sensors: tuple[str, ...]
    points: np.ndarray  # [N, 3] float32 vehicle frame at sweep start
    intensity: np.ndarray  # [N] float32
    semantic: np.ndarray  # [N] uint32
    instance: np.ndarray  # [N] uint32
    sensor_index: np.ndarray  # [N] int32 index into sensors
    scans: tuple[Scan, ...]

    def __len__(self) -> int:
        return len(self.sensor_index)


def scan_rig(
    scene: Scene,
    rig: Rig,
    options: SimulationOptions | None = None,
    seed: int | tuple[int, ...] | None = None,
) -> RigScan:
    """Scan ``scene`` with every sensor of ``rig``; one cloud in the vehicle frame tagged by sensor.

    Sensor i draws its noise from ``sensor_seed((*seed, i), name)`` (seed defaults to the scene's).
    """
    base = scene.seed if seed is None else seed
    base_t = tuple(base) if isinstance(base, tuple | list) else (base,)
    scans = tuple(
        scan_scene(scene, prof, mnt, options, sensor_seed((*base_t, i), prof.name))
        for i, (prof, mnt) in enumerate(zip(rig.sensors, rig.mounts, strict=True))
    )
    return RigScan(
        sensors=tuple(s.sensor for s in scans),
        points=np.concatenate([s.points_vehicle for s in scans]),
        intensity=np.concatenate([s.intensity for s in scans]),
        semantic=np.concatenate([s.semantic for s in scans]),
        instance=np.concatenate([s.instance for s in scans]),
        sensor_index=np.concatenate([np.full(len(s), i, np.int32) for i, s in enumerate(scans)]),
        scans=scans,
    )
