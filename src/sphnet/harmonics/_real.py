r"""The S2 and SO(3) transforms in real arithmetic: dense matrix products only, no FFT, no complex dtype.

The same maps as :func:`~sphnet.harmonics.s2_fft`, :func:`~sphnet.harmonics.s2_ifft`,
:func:`~sphnet.harmonics.so3_fft` and :func:`~sphnet.harmonics.so3_ifft` (formulas in
:mod:`sphnet.harmonics._transforms`), for graphs that cannot hold complex tensors or ``torch.fft`` (ONNX,
TorchScript tracing). Complex coefficients travel as real pairs `[..., P, 2]` (real, imaginary), the
layout of ``torch.view_as_real``, so ``so3_fft_real(x) == torch.view_as_real(so3_fft(x))`` to rounding.

Each transform is three contractions with tables cached per (bandwidth, l_max, dtype, device):

- the DFT over alpha (and gamma) as a product with cos/sin tables of the orders m < L that are kept
  (X(beta, m) = sum_k f(beta, alpha_k) e^{-i m alpha_k}, real and imaginary parts apart);
- the Wigner step as one batched product over beta with a dense table d^l_mn(beta_j), zero where
  l < max(|m|, |n|), for every m = -(L-1)..L-1 (no mirror symmetry), times the quadrature weights and N_l;
- a gather between the padded [m, n, l] cube and the packed layout.

Synthesis of a real signal takes the real part of the half spectrum with weights omega_n = 2 for n > 0
and 1 for n = 0 (S2: omega_m), x = Re sum_{m, n >= 0} omega_n X(m, n) e^{i (m alpha + n gamma)}, which
is what ``torch.fft.irfft`` computes (it too drops the imaginary part of the n = 0 bin). The padded Wigner
table costs about three times the multiply-adds of the fast transforms: it is the export path, not the
training one.
"""

from __future__ import annotations

import math

import torch

from sphnet._cache import tensor_cache
from sphnet.errors import InputArrayError
from sphnet.harmonics._grids import dh_grid, dh_weights, so3_weights
from sphnet.harmonics._layout import s2_num_coeffs, so3_num_coeffs, so3_offset
from sphnet.harmonics._tables import s2_table
from sphnet.harmonics._transforms import _check_grid, _check_lmax, _grid_bandwidth
from sphnet.harmonics._wigner import wigner_d_matrices

__all__ = ["s2_fft_real", "s2_ifft_real", "so3_fft_real", "so3_ifft_real"]


def _pairs_lmax(coeffs: torch.Tensor, count, name: str) -> int:
    """Degree limit L of real pairs `[..., count(L), 2]`."""
    if not isinstance(coeffs, torch.Tensor) or coeffs.is_complex() or not coeffs.is_floating_point():
        raise InputArrayError(f"{name}: expected real coefficient pairs [..., P, 2], got a {type(coeffs)}")
    if coeffs.dim() < 2 or coeffs.shape[-1] != 2:
        raise InputArrayError(f"{name}: expected coefficient pairs [..., P, 2], got {list(coeffs.shape)}")
    size, l_max = coeffs.shape[-2], 0
    while count(l_max) < size:
        l_max += 1
    if count(l_max) != size:
        raise InputArrayError(f"{name}: coefficient axis of size {size} is not a whole number of degrees")
    return l_max


def _angles(b: int) -> torch.Tensor:
    """alpha_k = gamma_k = 2 pi k / 2b, `[2b]` float64."""
    return 2 * math.pi * torch.arange(2 * b, dtype=torch.float64) / (2 * b)


def _half_weights(l_max: int) -> torch.Tensor:
    """omega_n: 1 for n = 0, 2 for 0 < n < L (the n < 0 half of a real spectrum folded in), `[L]`."""
    return torch.where(torch.arange(l_max) == 0, 1.0, 2.0).double()


# --------------------------------------------------------------------------------------------------- S2


@tensor_cache(maxsize=32)
def _s2_tables(b: int, l_max: int, analysis: bool, dtype: torch.dtype, device: torch.device):
    """DFT table, Wigner table `[m, l, j]` and packed index `[P]` (into a flat [m, l] square) of S2.

    Analysis: dft `[2b (a), 2 (re, im), L (m)]` = (cos m alpha_a, -sin m alpha_a); wigner
    = w_j sqrt((2l+1)/4pi) d^l_m0(beta_j). Synthesis: dft `[2 (re, im), L (m), 2b (a)]`
    = omega_m (cos m alpha_a, -sin m alpha_a); wigner = sqrt((2l+1)/4pi) d^l_m0(beta_j).
    """
    L = l_max
    phase = _angles(b)[:, None] * torch.arange(L, dtype=torch.float64)[None, :]  # [a, m]
    d = s2_table(b)[:L, :, :L].permute(0, 2, 1)  # [m, l, j]: d^l_m0(beta_j), zero for l < m
    norms = torch.sqrt((2 * torch.arange(L, dtype=torch.float64) + 1) / (4 * math.pi))
    wigner = d * norms[None, :, None]
    if analysis:
        dft = torch.stack([torch.cos(phase), -torch.sin(phase)], dim=1)
        wigner = wigner * dh_weights(b)[None, None, :]
    else:
        omega = _half_weights(L)[:, None]
        dft = torch.stack([omega * torch.cos(phase).T, -omega * torch.sin(phase).T])
    index = torch.tensor([m * L + l for l in range(L) for m in range(l + 1)], dtype=torch.int64)
    return dft.to(device=device, dtype=dtype), wigner.to(device=device, dtype=dtype), index.to(device)


def s2_fft_real(x: torch.Tensor, l_max: int | None = None) -> torch.Tensor:
    """:func:`~sphnet.harmonics.s2_fft` in real arithmetic: real `[..., 2b, 2b]` -> pairs `[..., P, 2]`.

    P = s2_num_coeffs(l_max), packed S2 layout; equals ``torch.view_as_real(s2_fft(x, l_max))``.
    """
    b = _grid_bandwidth(x, 2, "s2_fft_real")
    L = _check_lmax(l_max, b, "s2_fft_real")
    lead = x.shape[:-2]
    dft, wigner, index = _s2_tables(b, L, True, x.dtype, x.device)
    X = torch.matmul(x.reshape(-1, 2 * b, 2 * b), dft.reshape(2 * b, 2 * L))  # [R, j, (re/im, m)]
    X = X.unflatten(-1, (2, L))
    c = torch.einsum("rjym,mlj->rmly", X, wigner)  # [R, m, l, re/im]
    c = c.reshape(c.shape[0], L * L, 2).index_select(1, index)
    return c.reshape(*lead, s2_num_coeffs(L), 2)


def s2_ifft_real(coeffs: torch.Tensor, b: int) -> torch.Tensor:
    """:func:`~sphnet.harmonics.s2_ifft` in real arithmetic: pairs `[..., P, 2]` -> real `[..., 2b, 2b]`."""
    L = _pairs_lmax(coeffs, s2_num_coeffs, "s2_ifft_real")
    b = _check_grid(b, L, "s2_ifft_real")
    lead = coeffs.shape[:-2]
    dft, wigner, index = _s2_tables(b, L, False, coeffs.dtype, coeffs.device)
    c = coeffs.reshape(-1, coeffs.shape[-2], 2)
    square = c.new_zeros(c.shape[0], L * L, 2).index_copy(1, index, c).view(-1, L, L, 2)  # [R, m, l, 2]
    X = torch.einsum("rmly,mlj->rjym", square, wigner)  # [R, j, re/im, m]
    x = torch.matmul(X.reshape(X.shape[0], 2 * b, 2 * L), dft.reshape(2 * L, 2 * b))
    return x.reshape(*lead, 2 * b, 2 * b)


# ------------------------------------------------------------------------------------------------ SO(3)


@tensor_cache(maxsize=32)
def _so3_wigner(b: int, l_max: int, analysis: bool, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """`[2L-1 (m + L - 1), L (n), L (l), 2b (j)]` N_l d^l_mn(beta_j) (times w'_j for the analysis)."""
    L = l_max
    beta, _ = dh_grid(b)
    table = torch.zeros(2 * L - 1, L, L, 2 * b, dtype=torch.float64)
    for l, d in enumerate(wigner_d_matrices(L, beta)):  # d: [j, m + l, n + l]
        table[L - 1 - l : L + l, : l + 1, l, :] = d[:, :, l:].permute(1, 2, 0) * math.sqrt(
            (2 * l + 1) / (8 * math.pi**2)
        )
    if analysis:
        table = table * so3_weights(b)
    return table.to(device=device, dtype=dtype)


@tensor_cache(maxsize=32)
def _so3_dft(b: int, l_max: int, analysis: bool, dtype: torch.dtype, device: torch.device):
    """The DFT tables over gamma (orders n = 0..L-1) and alpha (m = -(L-1)..L-1).

    Analysis (e^{-i(m alpha + n gamma)}): gamma `[2b (g), 2 (re, im), L (n)]`; alpha `[2 (z), 2b (a),
    2 (y), 2L-1 (m)]` mapping (re, im) z of the gamma spectrum to (re, im) y. Synthesis
    (e^{+i(m alpha + n gamma)}, real part, omega_n): alpha `[2 (z), 2L-1 (m), 2 (y), 2b (a)]`; gamma
    `[2 (y), L (n), 2b (g)]`.
    """
    L = l_max
    angles = _angles(b)
    n_phase = angles[:, None] * torch.arange(L, dtype=torch.float64)  # [g, n]
    m_phase = angles[:, None] * torch.arange(-(L - 1), L, dtype=torch.float64)  # [a, m]
    cos_m, sin_m = torch.cos(m_phase), torch.sin(m_phase)
    if analysis:
        gamma = torch.stack([torch.cos(n_phase), -torch.sin(n_phase)], dim=1)
        # (u + iv)(cos - i sin) = (u cos + v sin) + i (v cos - u sin)
        alpha = torch.stack(
            [torch.stack([cos_m, -sin_m], dim=1), torch.stack([sin_m, cos_m], dim=1)]
        )  # [z, a, y, m]
    else:
        # (u + iv)(cos + i sin) = (u cos - v sin) + i (u sin + v cos)
        alpha = torch.stack(
            [torch.stack([cos_m.T, sin_m.T], dim=1), torch.stack([-sin_m.T, cos_m.T], dim=1)]
        )  # [z, m, y, a]
        omega = _half_weights(L)[:, None]
        gamma = torch.stack([omega * torch.cos(n_phase).T, -omega * torch.sin(n_phase).T])  # [y, n, g]
    return gamma.to(device=device, dtype=dtype), alpha.to(device=device, dtype=dtype)


@tensor_cache(maxsize=32)
def _so3_index(l_max: int, device: torch.device) -> torch.Tensor:
    """`[P]` position of every packed (l, m, n) in the flat padded cube [m + L - 1, n, l]."""
    L = l_max
    index = torch.empty(so3_num_coeffs(L), dtype=torch.int64)
    for l in range(L):
        m = torch.arange(-l, l + 1)[:, None]
        n = torch.arange(l + 1)[None, :]
        index[so3_offset(l) : so3_offset(l + 1)] = (((m + L - 1) * L + n) * L + l).reshape(-1)
    return index.to(device)


def so3_fft_real(x: torch.Tensor, l_max: int | None = None) -> torch.Tensor:
    """:func:`~sphnet.harmonics.so3_fft` in real arithmetic: real `[..., 2b, 2b, 2b]` -> pairs `[..., P, 2]`.

    P = so3_num_coeffs(l_max), packed SO(3) layout; equals ``torch.view_as_real(so3_fft(x, l_max))``.
    """
    b = _grid_bandwidth(x, 3, "so3_fft_real")
    L = _check_lmax(l_max, b, "so3_fft_real")
    lead = x.shape[:-3]
    gamma, alpha = _so3_dft(b, L, True, x.dtype, x.device)
    wigner = _so3_wigner(b, L, True, x.dtype, x.device)
    A = torch.matmul(x.reshape(-1, 2 * b, 2 * b, 2 * b), gamma.reshape(2 * b, 2 * L))  # [R, j, a, (z, n)]
    A = A.unflatten(-1, (2, L))
    X = torch.einsum("rjazn,zaym->rmnyj", A, alpha)  # [R, m, n, re/im, j]
    c = torch.einsum("rmnyj,mnlj->rmnly", X, wigner)  # [R, m, n, l, re/im]
    c = c.reshape(c.shape[0], (2 * L - 1) * L * L, 2).index_select(
        1, _so3_index(L, x.device)
    )  # no -1: R may be 0
    return c.reshape(*lead, so3_num_coeffs(L), 2)


def so3_ifft_real(coeffs: torch.Tensor, b: int) -> torch.Tensor:
    """:func:`~sphnet.harmonics.so3_ifft` in real arithmetic: pairs `[..., P, 2]` -> `[..., 2b, 2b, 2b]`."""
    L = _pairs_lmax(coeffs, so3_num_coeffs, "so3_ifft_real")
    b = _check_grid(b, L, "so3_ifft_real")
    lead = coeffs.shape[:-2]
    gamma, alpha = _so3_dft(b, L, False, coeffs.dtype, coeffs.device)
    wigner = _so3_wigner(b, L, False, coeffs.dtype, coeffs.device)
    c = coeffs.reshape(-1, coeffs.shape[-2], 2)
    cube = c.new_zeros(c.shape[0], (2 * L - 1) * L * L, 2).index_copy(1, _so3_index(L, c.device), c)
    cube = cube.view(-1, 2 * L - 1, L, L, 2)  # [R, m, n, l, re/im]
    X = torch.einsum("rmnlz,mnlj->rjzmn", cube, wigner)  # [R, j, re/im, m, n]
    Y = torch.einsum("rjzmn,zmya->rjayn", X, alpha)  # [R, j, a, re/im, n]
    x = torch.matmul(Y.reshape(*Y.shape[:3], 2 * L), gamma.reshape(2 * L, 2 * b))  # [R, j, a, g]
    return x.reshape(*lead, 2 * b, 2 * b, 2 * b)
