"""S2 -> S2 layers for high bandwidths: sphere padding, grid filters (z-roll equivariant), zonal convolutions
(rotation equivariant), against independent oracles."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import integrate, special

from sphnet.harmonics import dh_grid
from sphnet.nn import S2GridConv, S2ZonalConv, pad_sphere
from sphnet.nn.s2local import zonal_degree_response
from sphnet.nn.testing import equivariance_error, s2_band_limit, s2_roll_alpha, s2_rotate


def _directions(b: int) -> np.ndarray:
    beta, alpha = (t.numpy() for t in dh_grid(b))
    bb, aa = np.meshgrid(beta, alpha, indexing="ij")
    return np.stack([np.sin(bb) * np.cos(aa), np.sin(bb) * np.sin(aa), np.cos(bb)], axis=-1)


def test_pad_sphere_puts_the_cell_nearest_beyond_each_edge_in_the_padding() -> None:
    b, pad = 6, 2
    d = _directions(b)  # [2b, 2b, 3]
    grid = torch.from_numpy(d).permute(2, 0, 1)  # the cell centres as 3 channels
    padded = pad_sphere(grid, pad).permute(1, 2, 0).numpy()  # [2b + 4, 2b + 4, 3]
    step_beta = math.pi / (2 * b)
    for j in range(-pad, 2 * b + pad):
        for k in (-pad, 0, 3, 2 * b + 1):
            # the cell one would reach by walking j rows / k columns on the sphere: across a pole the polar
            # angle folds back and the azimuth turns by pi
            beta = step_beta * (j + 0.5)
            alpha = 2 * math.pi * k / (2 * b)
            if beta < 0:
                beta, alpha = -beta, alpha + math.pi
            if beta > math.pi:
                beta, alpha = 2 * math.pi - beta, alpha + math.pi
            expected = [math.sin(beta) * math.cos(alpha), math.sin(beta) * math.sin(alpha), math.cos(beta)]
            np.testing.assert_allclose(padded[j + pad, k + pad], expected, atol=1e-12)


def test_grid_conv_commutes_exactly_with_column_rolls() -> None:
    torch.manual_seed(0)
    conv = S2GridConv(3, 5, 3).double()
    x = torch.randn(2, 3, 16, 16, dtype=torch.float64)
    error = equivariance_error(conv, x, lambda t: s2_roll_alpha(t, 3))
    assert error.max_rel <= 1e-14


def _sphere_neighbour(j: int, k: int, b: int) -> tuple[int, int]:
    """Row and column of the cell reached by walking to row j, column k of the 2b x 2b grid on the sphere."""
    if j < 0:  # across the north pole: the polar angle folds back, the azimuth turns by pi
        j, k = -1 - j, k + b
    elif j >= 2 * b:
        j, k = 4 * b - 1 - j, k + b
    return j, k % (2 * b)


@pytest.mark.parametrize("dilation", [1, 2, 3])
def test_dilated_grid_conv_sums_the_sphere_neighbours_d_cells_apart(dilation: int) -> None:
    torch.manual_seed(4)
    b = 4
    conv = S2GridConv(2, 3, 3, dilation=dilation).double()
    x = torch.randn(1, 2, 2 * b, 2 * b, dtype=torch.float64)
    y = conv(x)
    w, bias = conv.conv.weight.detach(), conv.conv.bias.detach()
    for j in range(2 * b):
        for k in range(2 * b):
            expected = bias.clone()
            for p in range(3):
                for q in range(3):
                    jj, kk = _sphere_neighbour(j + dilation * (p - 1), k + dilation * (q - 1), b)
                    expected += w[:, :, p, q] @ x[0, :, jj, kk]
            torch.testing.assert_close(y[0, :, j, k], expected, rtol=0, atol=1e-12)
    error = equivariance_error(conv, x, lambda t: s2_roll_alpha(t, 3))
    assert error.max_rel <= 1e-14


def test_zonal_degree_response_matches_the_funk_hecke_integral() -> None:
    b, rings, spacing = 12, 3, 0.2
    table = zonal_degree_response(b, rings, spacing).numpy()
    for k in range(rings):

        def hat(t: float, k: int = k) -> float:
            return max(0.0, 1.0 - abs(t - k * spacing) / spacing)

        lo, hi = max(0.0, (k - 1) * spacing), (k + 1) * spacing
        mass = integrate.quad(lambda t: hat(t) * math.sin(t), lo, hi, points=[k * spacing])[0]
        for l in (0, 1, 5, 11):
            value = integrate.quad(
                lambda t, l=l: hat(t) * special.eval_legendre(l, math.cos(t)) * math.sin(t),
                lo,
                hi,
                points=[k * spacing],
            )[0]
            assert table[k, l] == pytest.approx(value / mass, abs=1e-10)


def test_zonal_conv_commutes_with_an_arbitrary_rotation() -> None:
    torch.manual_seed(1)
    b = 8
    conv = S2ZonalConv(3, 4, b, rings=3, spacing=0.3).double()
    x = s2_band_limit(torch.randn(1, 3, 2 * b, 2 * b, dtype=torch.float64))
    error = equivariance_error(conv, x, lambda t: s2_rotate(t, 0.7, 1.1, -0.4))
    assert error.max_rel <= 1e-9  # exact up to rounding: a zonal kernel commutes with every rotation


def test_zonal_conv_of_a_constant_is_the_weight_sum_and_gradients_reach_every_weight() -> None:
    torch.manual_seed(2)
    b = 6
    conv = S2ZonalConv(2, 3, b).double()
    x = torch.ones(1, 2, 2 * b, 2 * b, dtype=torch.float64)
    expected = conv.weight.sum(dim=(0, 2))  # every hat has unit mass
    y = conv(x)
    assert torch.allclose(y, expected.view(1, -1, 1, 1).expand_as(y), atol=1e-10)
    small = S2ZonalConv(1, 2, 3).double()
    probe = torch.randn(1, 1, 6, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(small, (probe,))  # finite differences against autograd
    conv(torch.randn(1, 2, 2 * b, 2 * b, dtype=torch.float64)).square().sum().backward()
    assert conv.weight.grad is not None and bool((conv.weight.grad != 0).all())


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="odd"):
        S2GridConv(2, 2, 4)
    with pytest.raises(ValueError, match="dilation"):
        S2GridConv(2, 2, 3, dilation=0)
    with pytest.raises(ValueError, match="positive"):
        S2ZonalConv(2, 0, 8)
