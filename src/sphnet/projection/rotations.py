"""Rotations of point clouds.

Convention: right-handed frames, z up, angles in radians unless a name says degrees; rotations act on column
vectors, p' = R p (rows of a cloud `[N, 3]`: p' = p R^T).

- ``rotation_matrix_rpy(roll, pitch, yaw)`` = Rz(yaw) Ry(pitch) Rx(roll): roll about x first, then pitch about
  y, then yaw about z, all about the fixed axes (the ROS convention).
- xyz-Euler, the paper's rotation study: ``scipy.spatial.transform.Rotation.from_euler('xyz', [a, b, c])``
  (lower case = extrinsic, fixed axes) = Rz(c) Ry(b) Rx(a), i.e. the same matrix as rpy with
  (roll, pitch, yaw) = (a, b, c). The study rotates every cloud by the same angle a about all three axes,
  Rz(a) Ry(a) Rx(a) (:func:`rotation_matrix_paper`); at a = 180 degrees this is the identity, as the paper
  remarks.
- ZYZ Euler angles of ``sphnet.harmonics``: g = Rz(alpha) Ry(beta) Rz(gamma), alpha, gamma in [0, 2 pi),
  beta in [0, pi]. Rz(alpha) moves the sphere's grid by +alpha in azimuth: a point at azimuth a goes to
  a + alpha.
  Worked number: :func:`zyz_from_matrix` of Rz(0.3) is (0.3, 0.0, 0.0).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from sphnet.errors import InputArrayError

__all__ = [
    "random_rotation",
    "random_rotations",
    "rotate_points",
    "rotation_matrix_paper",
    "rotation_matrix_rpy",
    "rotation_matrix_xyz",
    "rotation_matrix_z",
    "rotation_matrix_zyz",
    "zyz_from_matrix",
]


def _axis_rotation(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def rotation_matrix_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix Rz(yaw) @ Ry(pitch) @ Rx(roll), angles in radians. Returns `[3, 3]` float64."""
    return _axis_rotation(2, yaw) @ _axis_rotation(1, pitch) @ _axis_rotation(0, roll)


def rotation_matrix_z(angle: float) -> np.ndarray:
    """Rotation about z by ``angle`` radians, Rz(angle) `[3, 3]` float64."""
    return _axis_rotation(2, angle)


def rotation_matrix_xyz(x: float, y: float, z: float, *, degrees: bool = False) -> np.ndarray:
    """Extrinsic xyz-Euler rotation Rz(z) @ Ry(y) @ Rx(x) `[3, 3]` float64.

    Equals ``scipy.spatial.transform.Rotation.from_euler('xyz', [x, y, z], degrees=degrees).as_matrix()``.
    """
    scale = math.pi / 180.0 if degrees else 1.0
    return rotation_matrix_rpy(x * scale, y * scale, z * scale)


def rotation_matrix_paper(angle: float, *, degrees: bool = True) -> np.ndarray:
    """The paper's rotation-study rotation: xyz-Euler with the same angle about x, y and z, Rz(a) Ry(a) Rx(a).

    ``angle`` is in degrees by default, as in the study (S2AE ``SphSampling_KITTI.ipynb``). Returns `[3, 3]`.
    """
    return rotation_matrix_xyz(angle, angle, angle, degrees=degrees)


def rotation_matrix_zyz(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """g = Rz(alpha) @ Ry(beta) @ Rz(gamma) `[3, 3]` float64 (the SO(3) grid convention of harmonics)."""
    return _axis_rotation(2, alpha) @ _axis_rotation(1, beta) @ _axis_rotation(2, gamma)


def _check_rotation(rotation: object) -> np.ndarray:
    r = np.asarray(
        rotation.detach().cpu() if isinstance(rotation, torch.Tensor) else rotation, dtype=np.float64
    )
    if r.shape != (3, 3):
        raise InputArrayError(f"rotation: expected a [3, 3] matrix, got shape {list(r.shape)}")
    if not np.all(np.isfinite(r)):
        raise InputArrayError("rotation: expected finite entries, got NaN or inf")
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise InputArrayError(
            "rotation: expected an orthonormal matrix with determinant +1 (R R^T = I within 1e-6)"
        )
    return r


def zyz_from_matrix(rotation: np.ndarray | torch.Tensor) -> tuple[float, float, float]:
    """ZYZ Euler angles (alpha, beta, gamma) with R = Rz(alpha) Ry(beta) Rz(gamma).

    beta = arccos(R[2, 2]) in [0, pi]; alpha = atan2(R[1, 2], R[0, 2]), gamma = atan2(R[2, 1], -R[2, 0]), both
    mod 2 pi. At the gimbal poles (sin beta < 1e-9) only alpha +- gamma is defined: gamma = 0 and
    alpha = atan2(R[1, 0], R[0, 0]) (beta = 0) or atan2(-R[1, 0], -R[0, 0]) (beta = pi).

    Raises:
        InputArrayError: not a `[3, 3]` rotation matrix.
    """
    r = _check_rotation(rotation)
    beta = math.acos(max(-1.0, min(1.0, r[2, 2])))
    sin_beta = math.hypot(r[0, 2], r[1, 2])
    if sin_beta > 1e-9:
        alpha = math.atan2(r[1, 2], r[0, 2])
        gamma = math.atan2(r[2, 1], -r[2, 0])
        beta = math.atan2(sin_beta, r[2, 2])
    elif r[2, 2] > 0:
        alpha, gamma, beta = math.atan2(r[1, 0], r[0, 0]), 0.0, 0.0
    else:
        alpha, gamma, beta = math.atan2(-r[1, 0], -r[0, 0]), 0.0, math.pi
    two_pi = 2.0 * math.pi
    return alpha % two_pi, beta, gamma % two_pi


def _generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def random_rotations(
    count: int, rng: np.random.Generator | int | None = None, *, axis: str = "so3"
) -> np.ndarray:
    """``count`` random rotations `[count, 3, 3]` float64.

    axis = "so3": uniform (Haar) on SO(3), from unit quaternions q = n / |n| with n ~ N(0, I_4).
    axis = "z": Rz(theta) with theta ~ U[0, 2 pi) (yaw-only augmentation).
    ``rng`` is a numpy Generator or a seed.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise InputArrayError(f"count: expected a non-negative int, got {count!r}")
    gen = _generator(rng)
    if axis == "z":
        theta = gen.uniform(0.0, 2.0 * math.pi, size=count)
        out = np.zeros((count, 3, 3))
        out[:, 0, 0], out[:, 0, 1] = np.cos(theta), -np.sin(theta)
        out[:, 1, 0], out[:, 1, 1] = np.sin(theta), np.cos(theta)
        out[:, 2, 2] = 1.0
        return out
    if axis != "so3":
        raise InputArrayError(f"axis: expected 'so3' or 'z', got {axis!r}")
    q = gen.normal(size=(count, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


def random_rotation(rng: np.random.Generator | int | None = None, *, axis: str = "so3") -> np.ndarray:
    """One random rotation `[3, 3]` float64; see :func:`random_rotations`."""
    return random_rotations(1, rng, axis=axis)[0]


def rotate_points(
    points: np.ndarray | torch.Tensor,
    rotation: np.ndarray | torch.Tensor,
    translation: np.ndarray | torch.Tensor | None = None,
) -> np.ndarray | torch.Tensor:
    """Apply p' = R p + t to every row of ``points`` `[N, 3]`; the dtype (and, for torch, device) is kept.

    Computed in float64 and cast back. numpy in, numpy out; torch in, torch out.
    """
    if isinstance(points, torch.Tensor):
        rot = torch.as_tensor(np.asarray(_as_numpy(rotation), dtype=np.float64), device=points.device)
        out = points.to(torch.float64) @ rot.T
        if translation is not None:
            out = out + torch.as_tensor(
                np.asarray(_as_numpy(translation), dtype=np.float64), device=points.device
            )
        return out.to(points.dtype)
    out = points @ np.asarray(_as_numpy(rotation), dtype=np.float64).T
    if translation is not None:
        out = out + np.asarray(_as_numpy(translation), dtype=np.float64)
    return out.astype(points.dtype, copy=False)


def _as_numpy(value: object) -> object:
    return value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else value
