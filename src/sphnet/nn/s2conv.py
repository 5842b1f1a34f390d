r"""S2 -> SO(3) correlation with a localised kernel (the lifting layer), evaluated in the spectral domain.

What it computes (``S2Conv``): for an input f of ``in_channels`` signals on the S2 SOFT grid of bandwidth
``b_in`` and weights k on the points {x_s} of an :class:`~sphnet.nn.kernel_grids.S2KernelGrid`,

.. math::

    y_o(R) = \mathrm{bias}_o + \sum_i \sum_s \kappa\, k_{i o s}\, (P_{<L} f_i)(R x_s),
    \qquad \kappa = \mathrm{gain} / \sqrt{\mathrm{in\_channels} \cdot |\{x_s\}|},

an SO(3) signal sampled at R = Rz(alpha) Ry(beta) Rz(gamma) on the SOFT grid of bandwidth ``b_grid_out``
(default ``b_out``), with L = min(b_in, b_out) and P_{<L} the projection onto degrees l < L. Rotating the
input (f -> f(Q^{-1} .)) rotates the output (y -> y(Q^{-1} .)).

Spectral form (conventions of :mod:`sphnet.harmonics`; f = sum c_{lm} Y_{lm},
Y_{lm}(omega(beta, alpha)) = sqrt((2l+1)/4pi) D^l_{m0}(alpha, beta, 0), SO(3) basis N_l D^l_{mp},
N_l = sqrt((2l+1)/(8 pi^2))): with x_s = g_s e_z,
f(R x_s) = sum_l sqrt((2l+1)/4pi) sum_{m,p} c_{lm} D^l_{p0}(g_s) D^l_{mp}(R), hence

    y^l_{mp,o} = sqrt(2 pi) sum_i c_{lm,i} K^l_{p,io},   K^l_{p,io} = kappa sum_s k_{ios} D^l_{p0}(g_s),

for all m in [-l, l] (c_{l,-m} = (-1)^m conj(c_{lm})) and p >= 0 (half layout). On the ring grid
D^l_{p0}(alpha_a, beta_j, 0) = e^{i p alpha_a} d^l_{p0}(beta_j), so
K^l_p = sum_j d^l_{p0}(beta_j) W_j[p mod n_alpha] with W_j[q] = sum_a k_{ja} e^{2 pi i q a / n_alpha}. The
layer first mixes channels against W (no per-degree kernel is formed), then applies the d table:

    Z_{o,lm,jq} = sum_i c_{lm,i} W_{j,io}[q],
    y^l_{mp,o}  = sqrt(2 pi) sum_j d^l_{p0}(beta_j) Z_{o,lm,j(p mod n_alpha)}.

Tensor layouts: input `[batch, in_channels, beta, alpha]` (2 b_in each); output
`[batch, out_channels, beta, alpha, gamma]` (2 b_grid_out each); weight `[in_channels, out_channels, n_beta,
n_alpha]`; bias `[out_channels]`.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from sphnet._checks import check_ints_at_least, check_positive_ints
from sphnet.errors import ConfigError, InputArrayError
from sphnet.harmonics import s2_num_coeffs, so3_num_coeffs
from sphnet.nn._arithmetic import s2_analysis, so3_synthesis
from sphnet.nn.kernel_grids import S2KernelGrid
from sphnet.nn.so3conv import (
    _wigner_d_all,
    add_bias_to_coefficients,
    check_input_dtype,
    complex_dtype_of,
    kernel_dft_table,
)

__all__ = ["S2Conv"]


class S2Conv(nn.Module):
    """S2 -> SO(3) group correlation with weights on rings around the north pole (see module doc).

    Args:
        in_channels, out_channels: channel counts.
        b_in: bandwidth of the input S2 grid (2 b_in x 2 b_in).
        b_out: spectral bandwidth of the output (degrees l < min(b_in, b_out)).
        kernel_grid: where the weights live.
        b_grid_out: bandwidth of the output SO(3) grid (>= b_out; default b_out).
        bias: add a learnable bias per output channel.
        gain: kappa = gain / sqrt(in_channels * kernel_grid.size); weights start as N(0, 1), so in
            expectation over the weights the output's second moment is the input's mean over S2.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        b_in: int,
        b_out: int,
        kernel_grid: S2KernelGrid,
        b_grid_out: int | None = None,
        *,
        bias: bool = True,
        gain: float = 1.0,
    ) -> None:
        super().__init__()
        check_positive_ints(
            "S2Conv", in_channels=in_channels, out_channels=out_channels, b_in=b_in, b_out=b_out
        )
        b_grid_out = b_out if b_grid_out is None else b_grid_out
        check_ints_at_least("S2Conv", b_out, b_grid_out=b_grid_out)
        if not isinstance(kernel_grid, S2KernelGrid):
            raise ConfigError(
                f"S2Conv: kernel_grid must be an S2KernelGrid, got {type(kernel_grid).__name__}"
            )
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.b_in = b_in
        self.b_out = b_out
        self.b_grid_out = b_grid_out
        self.kernel_grid = kernel_grid
        self.degrees = L = min(b_in, b_out)
        self.scaling = gain / math.sqrt(in_channels * kernel_grid.size)
        self.weight = nn.Parameter(torch.randn(in_channels, out_channels, *kernel_grid.weight_shape))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None

        n_s2 = s2_num_coeffs(L)
        width = 2 * L - 1  # m + L - 1 in [0, 2L - 1)
        # gather into src = [c | (-1)^m conj(c) | 0] giving c_full [l, m + L - 1]
        gather = torch.full((L, width), 2 * n_s2, dtype=torch.long)
        sign = torch.empty(n_s2, dtype=torch.float64)
        for l in range(L):
            for m in range(0, l + 1):
                k = l * (l + 1) // 2 + m
                sign[k] = -1.0 if m % 2 else 1.0
                gather[l, m + L - 1] = k
                if m > 0:
                    gather[l, -m + L - 1] = n_s2 + k
        self.register_buffer("_gather", gather.reshape(-1), persistent=False)
        self.register_buffer("_sign", sign, persistent=False)
        # d^l_{p0}(beta_j) for p <= l, zero above: [L (l), L (p), n_beta]
        betas = torch.tensor(kernel_grid.betas, dtype=torch.float64)
        dtab = torch.zeros(L, L, kernel_grid.n_beta, dtype=torch.float64)
        for l, d in enumerate(_wigner_d_all(L, betas)):  # d: [j, m + l, n + l]
            dtab[l, : l + 1, :] = d[:, l:, l].T
        self.register_buffer("_dtab", dtab * math.sqrt(2 * math.pi), persistent=False)
        self.register_buffer("_p_mod", torch.arange(L) % kernel_grid.n_alpha, persistent=False)
        # flat half-layout SO(3) index (l, m, p) -> position in [L, 2L - 1, L]
        perm = [
            (l * width + (m + L - 1)) * L + p
            for l in range(L)
            for m in range(-l, l + 1)
            for p in range(l + 1)
        ]
        self.register_buffer("_perm", torch.tensor(perm, dtype=torch.long), persistent=False)
        self.num_coeffs = so3_num_coeffs(L)

    def kernel_dft(self) -> torch.Tensor:
        """W_j[q]_{io} = kappa sum_a k_{ioja} e^{2 pi i q a / n_alpha}, `[in, out, n_beta, n_alpha]`."""
        k = (self.weight * self.scaling).to(complex_dtype_of(self.weight.dtype))
        return torch.fft.ifft(k, dim=-1) * self.kernel_grid.n_alpha

    def kernel_dft_real(self) -> torch.Tensor:
        """:meth:`kernel_dft` as real pairs (by cos/sin tables): `[2, in, out, n_beta, n_alpha]`."""
        table = kernel_dft_table(self.kernel_grid.n_alpha, None, self.weight.dtype, self.weight.device)
        return torch.einsum("ioja,zaq->ziojq", self.weight * self.scaling, table)

    def _check_coefficients(self, coeffs: torch.Tensor) -> None:
        L = self.degrees
        shape = [self.in_channels, s2_num_coeffs(L)] + ([] if coeffs.is_complex() else [2])
        if list(coeffs.shape[1:]) != shape:
            raise InputArrayError(
                f"S2Conv.spectral_forward: expected coefficients [batch, {', '.join(map(str, shape))}], "
                f"got {list(coeffs.shape)}"
            )

    def spectral_forward(self, coeffs: torch.Tensor) -> torch.Tensor:
        """`[batch, in, L(L+1)/2]` S2 coefficients -> `[batch, out, P(L)]` SO(3) coefficients (no bias).

        Complex coefficients, or real pairs `[batch, in, L(L+1)/2, 2]` -> `[batch, out, P(L), 2]` (the same
        products in real arithmetic, :mod:`sphnet.nn._arithmetic`).
        """
        self._check_coefficients(coeffs)
        if not coeffs.is_complex():
            return self._spectral_forward_real(coeffs)
        L = self.degrees
        batch = coeffs.shape[0]
        sign = self._sign.to(coeffs.real.dtype)
        src = torch.cat([coeffs, coeffs.conj() * sign, coeffs.new_zeros(*coeffs.shape[:-1], 1)], dim=-1)
        c = src.index_select(-1, self._gather).view(batch, self.in_channels, L, 2 * L - 1)  # [b, i, l, m]
        z = torch.einsum("bilm,iojq->bolmjq", c, self.kernel_dft())  # channel mixing first
        z = z[..., self._p_mod]  # [b, o, l, m, j, p]: the residue q = p mod n_alpha
        y = torch.einsum("bolmjp,lpj->bolmp", z, self._dtab.to(coeffs.dtype))  # [b, o, l, m, p]
        # explicit sizes rather than -1, which is ambiguous for an empty batch
        return y.reshape(batch, self.out_channels, L * (2 * L - 1) * L).index_select(-1, self._perm)

    def _spectral_forward_real(self, coeffs: torch.Tensor) -> torch.Tensor:
        """:meth:`spectral_forward` on pairs `[batch, in, P_S2, 2]` -> `[batch, out, P(L), 2]`."""
        L = self.degrees
        batch = coeffs.shape[0]
        re, im = coeffs.unbind(-1)
        sign, zero = self._sign.to(re.dtype), re.new_zeros(*re.shape[:-1], 1)
        src = torch.stack([torch.cat([re, re * sign, zero], -1), torch.cat([im, -im * sign, zero], -1)])
        c = src.index_select(-1, self._gather).view(2, batch, self.in_channels, L, 2 * L - 1)
        z = torch.einsum("zbilm,wiojq->zwbolmjq", c, self.kernel_dft_real())  # all four real products
        z = torch.stack([z[0, 0] - z[1, 1], z[0, 1] + z[1, 0]])  # [re/im, b, o, l, m, j, q]
        z = z.index_select(-1, self._p_mod)  # the residue q = p mod n_alpha
        y = torch.einsum("ybolmjp,lpj->ybolmp", z, self._dtab.to(re.dtype))  # [re/im, b, o, l, m, p]
        y = y.reshape(2, batch, self.out_channels, L * (2 * L - 1) * L).index_select(-1, self._perm)
        return y.permute(1, 2, 3, 0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x `[batch, in, 2b_in, 2b_in]` -> `[batch, out, 2b_grid_out, 2b_grid_out, 2b_grid_out]`."""
        side = 2 * self.b_in
        if x.ndim != 4 or x.shape[1] != self.in_channels or tuple(x.shape[2:]) != (side, side):
            raise InputArrayError(
                f"S2Conv: expected input [batch, {self.in_channels}, {side}, {side}], got {list(x.shape)}"
            )
        check_input_dtype("S2Conv", x, self.weight)
        coeffs = s2_analysis(x, l_max=self.degrees)
        return so3_synthesis(
            add_bias_to_coefficients(self.spectral_forward(coeffs), self.bias), self.b_grid_out
        )

    def operation_counts(self, batch: int = 1) -> dict[str, int]:
        """Complex multiply-adds as executed (batch ``batch``).

        ``step_a``: channel mixing, L (2L-1) in n_beta n_alpha out;
        ``step_b``: the d table, L^2 (2L-1) n_beta out.
        """
        L, g = self.degrees, self.kernel_grid
        mixing = L * (2 * L - 1) * self.in_channels * g.n_beta * g.n_alpha * self.out_channels
        table = L * (2 * L - 1) * L * g.n_beta * self.out_channels
        return {"step_a": batch * mixing, "step_b": batch * table}

    def extra_repr(self) -> str:
        g = self.kernel_grid
        return (
            f"{self.in_channels}, {self.out_channels}, b_in={self.b_in}, b_out={self.b_out}, "
            f"b_grid_out={self.b_grid_out}, rings={tuple(round(b, 4) for b in g.betas)}, "
            f"n_alpha={g.n_alpha}, bias={self.bias is not None}"
        )
