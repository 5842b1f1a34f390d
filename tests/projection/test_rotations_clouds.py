"""Rotations of clouds and Euler-angle conventions (sphnet.projection.rotations)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from sphnet.errors import InputArrayError
from sphnet.projection.rotations import (
    random_rotation,
    random_rotations,
    rotate_points,
    rotation_matrix_paper,
    rotation_matrix_rpy,
    rotation_matrix_xyz,
    rotation_matrix_z,
    rotation_matrix_zyz,
    zyz_from_matrix,
)


def test_rpy_is_yaw_pitch_roll_about_fixed_axes() -> None:
    np.testing.assert_allclose(rotation_matrix_rpy(0, 0, math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rotation_matrix_rpy(math.pi / 2, 0, 0) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    r = rotation_matrix_rpy(0.1, -0.4, 2.0)
    np.testing.assert_allclose(r, Rotation.from_euler("xyz", [0.1, -0.4, 2.0]).as_matrix(), atol=1e-14)


def test_xyz_euler_matches_scipy_extrinsic_xyz() -> None:
    rng = np.random.default_rng(0)
    for angles in rng.uniform(-180, 180, size=(20, 3)):
        expected = Rotation.from_euler("xyz", angles, degrees=True).as_matrix()
        np.testing.assert_allclose(rotation_matrix_xyz(*angles, degrees=True), expected, atol=1e-14)
        np.testing.assert_allclose(rotation_matrix_xyz(*np.deg2rad(angles)), expected, atol=1e-14)


def test_paper_rotation_uses_one_angle_about_all_axes_and_180_degrees_is_identity() -> None:
    for angle in (0.0, 15.0, 90.0, 135.0):
        expected = Rotation.from_euler("xyz", [angle] * 3, degrees=True).as_matrix()
        np.testing.assert_allclose(rotation_matrix_paper(angle), expected, atol=1e-14)
    np.testing.assert_allclose(rotation_matrix_paper(180.0), np.eye(3), atol=1e-14)
    np.testing.assert_allclose(rotation_matrix_paper(math.pi, degrees=False), np.eye(3), atol=1e-14)


def test_zyz_angles_round_trip_including_gimbal_poles() -> None:
    assert zyz_from_matrix(rotation_matrix_z(0.3)) == pytest.approx((0.3, 0.0, 0.0), abs=1e-12)
    rng = np.random.default_rng(1)
    for rot in random_rotations(50, rng):
        alpha, beta, gamma = zyz_from_matrix(rot)
        assert 0 <= alpha < 2 * math.pi and 0 <= beta <= math.pi and 0 <= gamma < 2 * math.pi
        np.testing.assert_allclose(rotation_matrix_zyz(alpha, beta, gamma), rot, atol=1e-12)
    for beta in (0.0, math.pi):
        rot = rotation_matrix_zyz(1.0, beta, 0.5)
        np.testing.assert_allclose(rotation_matrix_zyz(*zyz_from_matrix(rot)), rot, atol=1e-12)
    expected = Rotation.from_matrix(rotation_matrix_zyz(0.4, 1.1, 2.5)).as_euler("ZYZ")
    np.testing.assert_allclose(
        zyz_from_matrix(rotation_matrix_zyz(0.4, 1.1, 2.5)), np.mod(expected, 2 * math.pi)
    )


def test_zyz_from_torch_matrix_and_bad_matrices() -> None:
    rot = rotation_matrix_zyz(0.2, 0.3, 0.4)
    assert zyz_from_matrix(torch.from_numpy(rot)) == pytest.approx((0.2, 0.3, 0.4), abs=1e-12)
    for bad in (np.eye(2), np.diag([1.0, 1.0, -1.0]), 2 * np.eye(3), np.full((3, 3), np.nan)):
        with pytest.raises(InputArrayError, match="rotation"):
            zyz_from_matrix(bad)


def test_random_rotations_are_proper_and_uniform_on_so3() -> None:
    rots = random_rotations(20000, 2)
    np.testing.assert_allclose(
        rots @ rots.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rots.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(rots), 1.0, atol=1e-12)
    # Haar measure: E[R] = 0 and E[R_ij^2] = 1/3 (standard error ~ 0.004 at 20000 samples)
    np.testing.assert_allclose(rots.mean(axis=0), 0.0, atol=0.02)
    np.testing.assert_allclose((rots**2).mean(axis=0), 1 / 3, atol=0.02)
    # rotation angle density (1 - cos w) / pi: mean angle pi/2 + 2/pi
    angle = np.arccos(np.clip((np.trace(rots, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert angle.mean() == pytest.approx(math.pi / 2 + 2 / math.pi, abs=0.02)


def test_z_only_random_rotations_keep_z_and_are_seeded() -> None:
    rots = random_rotations(500, 3, axis="z")
    np.testing.assert_allclose(rots[:, :, 2], np.broadcast_to([0, 0, 1], (500, 3)), atol=0)
    np.testing.assert_allclose(rots[:, 2, :], np.broadcast_to([0, 0, 1], (500, 3)), atol=0)
    yaw = np.mod(np.arctan2(rots[:, 1, 0], rots[:, 0, 0]), 2 * math.pi)
    assert yaw.mean() == pytest.approx(math.pi, abs=0.2)
    np.testing.assert_array_equal(random_rotation(7), random_rotation(np.random.default_rng(7)))
    with pytest.raises(InputArrayError, match="axis"):
        random_rotations(1, axis="x")


def test_rotate_points_keeps_dtype_and_agrees_for_numpy_and_torch() -> None:
    rng = np.random.default_rng(4)
    points = rng.normal(size=(100, 3)).astype(np.float32)
    rot = rotation_matrix_paper(30.0)
    shift = np.array([1.0, -2.0, 0.5])
    out = rotate_points(points, rot, shift)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, points.astype(np.float64) @ rot.T + shift, atol=1e-5)
    out_torch = rotate_points(torch.from_numpy(points), torch.from_numpy(rot), torch.from_numpy(shift))
    assert out_torch.dtype == torch.float32
    np.testing.assert_allclose(out_torch.numpy(), out, atol=1e-6)
    np.testing.assert_allclose(
        np.linalg.norm(rotate_points(points, rot), axis=1), np.linalg.norm(points, axis=1), rtol=1e-5
    )
