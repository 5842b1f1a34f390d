import math

import numpy as np
import pytest
import torch
from harmonics_oracles import sph_harm

from sphnet.harmonics import dh_grid, dh_weights, so3_grid, so3_weights


@pytest.mark.parametrize("b", [1, 2, 5, 16])
def test_grid_points_follow_the_soft_definition(b):
    beta, alpha = dh_grid(b)
    j = np.arange(2 * b)
    np.testing.assert_allclose(beta.numpy(), np.pi * (2 * j + 1) / (4 * b), rtol=0, atol=1e-15)
    np.testing.assert_allclose(alpha.numpy(), 2 * np.pi * j / (2 * b), rtol=0, atol=1e-15)
    sb, sa, sg = so3_grid(b)
    assert torch.equal(sb, beta) and torch.equal(sa, alpha) and torch.equal(sg, alpha)


@pytest.mark.parametrize("b", [1, 2, 3, 8, 33])
def test_quadrature_integrates_one_exactly(b):
    assert float(dh_weights(b).sum()) * 2 * b == pytest.approx(4 * math.pi, rel=1e-14)
    assert float(so3_weights(b).sum()) * (2 * b) ** 2 == pytest.approx(8 * math.pi**2, rel=1e-14)


@pytest.mark.parametrize("b", [2, 4, 7])
def test_quadrature_integrates_bandlimited_products_exactly(b):
    # int Y_lm conj(Y_l'm') = delta for all degrees < b: products of degree < 2b are integrated exactly
    beta, alpha = dh_grid(b)
    B, A = np.meshgrid(beta.numpy(), alpha.numpy(), indexing="ij")
    w = dh_weights(b).numpy()[:, None]
    lms = [(l, m) for l in range(b) for m in range(-l, l + 1)]
    Y = np.stack([sph_harm(l, m, B, A) for l, m in lms])  # [lm, beta, alpha]
    gram = np.einsum("pjk,qjk,jk->pq", Y, Y.conj(), np.broadcast_to(w, B.shape))
    np.testing.assert_allclose(gram, np.eye(len(lms)), atol=1e-13)


def test_quadrature_is_not_exact_beyond_twice_the_bandwidth():
    # negative control: cos^(4b) beta has degree 4b and is not integrated exactly
    b = 3
    beta, _ = dh_grid(b)
    approx = float((dh_weights(b) * torch.cos(beta) ** (4 * b)).sum()) * 2 * b
    exact = 4 * math.pi / (4 * b + 1)
    assert abs(approx - exact) > 1e-6


def test_bad_bandwidth_raises_value_error():
    with pytest.raises(ValueError, match="positive int"):
        dh_grid(0)
    with pytest.raises(ValueError, match="positive int"):
        dh_weights(2.5)
