"""Kernel grids near the identity: points, rotations, distinctness, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from sphnet.errors import ConfigError
from sphnet.nn import S2KernelGrid, SO3KernelGrid, s2_near_identity_grid, so3_near_identity_grid


def test_s2_ring_at_right_angle_gives_the_four_axis_directions():
    beta, alpha = S2KernelGrid((math.pi / 2,), 4).points()
    xyz = torch.stack([beta.sin() * alpha.cos(), beta.sin() * alpha.sin(), beta.cos()], -1)
    expected = torch.tensor([[1.0, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=torch.float64)
    assert torch.allclose(xyz, expected, atol=1e-12)


def test_paper_so3_grid_has_64_distinct_rotations_at_the_ring_angle():
    grid = so3_near_identity_grid(math.pi / 16, n_alpha=8, n_gamma=8)
    alpha, beta, gamma = grid.rotations()
    assert grid.size == 64 and alpha.shape == (64,)
    mats = Rotation.from_euler("ZYZ", np.stack([alpha, beta, gamma], -1)).as_matrix()
    dist = np.abs(mats[:, None] - mats[None]).reshape(64, 64, -1).max(-1)
    assert (dist + np.eye(64) > 1e-6).all()  # no duplicated rotation (s2cnn's grid has 56 of 64)
    # each rotation moves the north pole by exactly the ring angle
    assert np.allclose(np.arccos(np.clip(mats[:, 2, 2], -1, 1)), math.pi / 16)


def test_untwisted_so3_grid_point_tilts_without_rotating_about_z():
    grid = SO3KernelGrid((0.3,), 4, 1)
    alpha, beta, gamma = grid.rotations()
    # H = Rz(a) Ry(b) Rz(-a): a rotation by b about the horizontal axis (-sin a, cos a, 0)
    for a, b, g in zip(alpha, beta, gamma, strict=True):
        rotvec = Rotation.from_euler("ZYZ", [float(a), float(b), float(g)]).as_rotvec()
        axis = np.array([-math.sin(a), math.cos(a), 0.0])
        assert np.allclose(rotvec, 0.3 * axis, atol=1e-12)


def test_near_identity_helpers_space_rings_up_to_max_beta():
    assert s2_near_identity_grid(0.6, 8, 3).betas == pytest.approx((0.2, 0.4, 0.6))
    assert so3_near_identity_grid(0.6, 8, 2, 4).weight_shape == (2, 8, 4)


@pytest.mark.parametrize("betas", [(), (0.0,), (math.pi,), (0.2, 0.2)])
def test_invalid_ring_angles_raise_config_error(betas):
    with pytest.raises(ConfigError, match="kernel grid"):
        S2KernelGrid(betas, 4)


def test_invalid_point_counts_raise_config_error():
    with pytest.raises(ConfigError, match="n_alpha"):
        S2KernelGrid((0.2,), 0)
    with pytest.raises(ConfigError, match="n_gamma"):
        SO3KernelGrid((0.2,), 4, 0)
