"""Exact Fourier transforms on the sphere S2 and the rotation group SO(3), on the SOFT grid.

Grid (Kostelec & Rockmore; SOFT / Driscoll–Healy with half-offset polar samples), bandwidth b, j, k < 2b:

    beta_j = pi (2j + 1) / (4b),    alpha_k = gamma_k = 2 pi k / (2b)

S2 signals are `[..., beta, alpha]` (2b x 2b); SO(3) signals are `[..., beta, alpha, gamma]` (2b x 2b x 2b).
A point of S2 is omega(beta, alpha) = (sin beta cos alpha, sin beta sin alpha, cos beta), z up.

Rotations are ZYZ Euler angles, g(alpha, beta, gamma) = Rz(alpha) Ry(beta) Rz(gamma), and

    D^l_mn(alpha, beta, gamma) = e^{i m alpha} d^l_mn(beta) e^{i n gamma}
    d^l_mn(beta) = <l m| exp(-i beta J_y) |l n>,   d^1_{-1,0}(beta) = +sin(beta) / sqrt(2)

(the convention of s2cnn: the complex conjugate of the quantum-mechanics D, still a representation,
D(g h) = D(g) D(h)). Spherical harmonics are its n = 0 column, with the Condon–Shortley phase:
Y_lm(beta, alpha) = sqrt((2l+1)/4pi) D^l_m0(alpha, beta, 0) = ``scipy.special.sph_harm_y(l, m, beta, alpha)``.

Normalisation: orthonormal bases, so Parseval holds without factors.

    S2:     f(omega) = sum_{l<L} sum_{|m|<=l} c_lm Y_lm(omega),            int |f|^2 d omega = sum |c_lm|^2
    SO(3):  f(g) = sum_{l<L} sum_{|m|,|n|<=l} c^l_mn N_l D^l_mn(g),  N_l = sqrt((2l+1) / (8 pi^2))

Coefficients of real signals are stored once (packed, degree-major; see ``_layout``): S2 keeps m >= 0
(c_{l,-m} = (-1)^m conj(c_lm)); SO(3) keeps n >= 0 and every m (c^l_{-m,-n} = (-1)^(m-n) conj(c^l_mn)).

    S2 index:    l (l+1) / 2 + m                          (s2_num_coeffs(L) = L (L+1) / 2)
    SO(3) index: so3_offset(l) + (m + l)(l + 1) + n       (so3_num_coeffs(L) = sum_{l<L} (2l+1)(l+1))

Worked example: the real function f = Y_10 = sqrt(3/4pi) cos(beta) at b = 2 has exactly one coefficient,
c_10 = 1, at index 1 * 2 / 2 + 0 = 1:

>>> import math, torch
>>> from sphnet.harmonics import dh_grid, s2_fft
>>> beta, alpha = dh_grid(2)
>>> f = math.sqrt(3 / (4 * math.pi)) * torch.cos(beta)[:, None].expand(4, 4)
>>> c = s2_fft(f)
>>> [round(abs(v), 12) for v in c.tolist()]
[0.0, 1.0, 0.0]

``s2_fft_real``, ``s2_ifft_real``, ``so3_fft_real`` and ``so3_ifft_real`` are the same transforms in real
arithmetic (dense matrix products, coefficients as real pairs `[..., P, 2]` = ``torch.view_as_real``), for
graphs without complex tensors or FFT (ONNX export); they cost more and are not used in training.

Transforms are plain torch (FFT, batched matmul, gather), float32 or float64, CPU or CUDA, with exact
gradients (the SO(3) ones through hand-written adjoints, checked by gradcheck). Wigner-d tables come from a
stable three-term recursion in float64 and are cached in memory per (bandwidth, dtype, device); nothing is
written to disk. ``clear_caches()`` frees them.
"""

from sphnet._cache import clear_caches
from sphnet.harmonics._grids import dh_grid, dh_weights, so3_grid, so3_weights
from sphnet.harmonics._layout import (
    s2_degree_block,
    s2_lmax,
    s2_make_real,
    s2_num_coeffs,
    s2_resize,
    so3_degree_block,
    so3_lmax,
    so3_make_real,
    so3_num_coeffs,
    so3_offset,
    so3_resize,
)
from sphnet.harmonics._real import s2_fft_real, s2_ifft_real, so3_fft_real, so3_ifft_real
from sphnet.harmonics._rotation import s2_rotate_coeffs, so3_rotate_coeffs
from sphnet.harmonics._transforms import s2_fft, s2_ifft, so3_fft, so3_ifft
from sphnet.harmonics._wigner import wigner_D_matrices, wigner_d_matrices, wigner_D_matrix, wigner_d_matrix

__all__ = [
    "clear_caches",
    "dh_grid",
    "dh_weights",
    "s2_degree_block",
    "s2_fft",
    "s2_fft_real",
    "s2_ifft",
    "s2_ifft_real",
    "s2_lmax",
    "s2_make_real",
    "s2_num_coeffs",
    "s2_resize",
    "s2_rotate_coeffs",
    "so3_degree_block",
    "so3_fft",
    "so3_fft_real",
    "so3_grid",
    "so3_ifft",
    "so3_ifft_real",
    "so3_lmax",
    "so3_make_real",
    "so3_num_coeffs",
    "so3_offset",
    "so3_resize",
    "so3_rotate_coeffs",
    "so3_weights",
    "wigner_D_matrices",
    "wigner_D_matrix",
    "wigner_d_matrices",
    "wigner_d_matrix",
]
