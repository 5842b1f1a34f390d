r"""S2 -> S2 layers cheap enough for high bandwidths: a zonal (isotropic) convolution and a local grid filter.

Both map `[batch, in_channels, 2b, 2b]` to `[batch, out_channels, 2b, 2b]` on the SOFT grid of bandwidth b
(rows beta_j = pi (2j+1) / 4b, columns alpha_k = 2 pi k / 2b) and cost O((2b)^2) per channel pair, against
O(b^4) for an SO(3) layer, so they can work at the input bandwidth of a 64-beam scan (b = 100-128).

:class:`S2ZonalConv` convolves with kernels that depend only on the angle to the kernel's centre,

.. math::

    y_o(\omega) = \mathrm{bias}_o + \sum_i \int_{S^2} h_{io}(\omega \cdot \omega') f_i(\omega') d\omega',
    \qquad h_{io}(\theta) = \sum_k w_{iok} \phi_k(\theta) / \int \phi_k,

with hat functions phi_k centred on rings theta_k = k * spacing (k = 0 .. rings - 1, support
[theta_{k-1}, theta_{k+1}], clipped at 0). By Funk–Hecke, (h * f)_{lm} = A_l f_{lm} with
A_l = 2 pi \int h(theta) P_l(cos theta) sin(theta) d theta, so the layer is one S2 transform, a channel
mixing per degree and one inverse transform; it commutes exactly with every rotation (the only S2 -> S2
convolutions that do).

:class:`S2GridConv` is a k x k correlation in (beta, alpha) index space, padded with the sphere's own
neighbours: alpha wraps around, and the row beyond a pole is the row on the other side of it, half a turn
away (row -1-j, column k is row j, column k + b). Its kernels are anisotropic and local but equivariant only
to rotations about z by whole grid steps (exactly: a roll of the columns), and their footprint shrinks
towards the poles, where the grid's columns crowd together.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from sphnet._checks import check_positive_ints
from sphnet.errors import ConfigError, InputArrayError
from sphnet.nn._arithmetic import s2_analysis, s2_synthesis

__all__ = ["S2GridConv", "S2ZonalConv", "pad_sphere", "zonal_degree_response"]


def pad_sphere(x: torch.Tensor, pad: int) -> torch.Tensor:
    """Pad `[..., 2b, 2b]` SOFT-grid signals by ``pad`` cells with their neighbours on the sphere.

    Columns wrap around (alpha is periodic); above row 0 come rows 0, 1, ... seen across the north pole
    (alpha + pi, i.e. columns shifted by b), below the last row likewise across the south pole.
    Returns `[..., 2b + 2 pad, 2b + 2 pad]`.
    """
    if isinstance(pad, bool) or not isinstance(pad, int) or pad < 0:
        raise ConfigError(f"pad_sphere: pad must be an int >= 0, got {pad!r}")
    if not isinstance(x, torch.Tensor) or x.ndim < 2:
        got = list(x.shape) if isinstance(x, torch.Tensor) else type(x).__name__
        raise InputArrayError(f"pad_sphere: expected a signal [..., 2b, 2b], got {got}")
    if pad == 0:
        return x
    n_beta, n_alpha = x.shape[-2:]
    if n_alpha % 2 or pad > n_beta or pad > n_alpha:
        raise InputArrayError(
            f"pad_sphere: expected a 2b x 2b grid with pad <= 2b, got {list(x.shape)}, pad {pad}"
        )
    half = n_alpha // 2
    top = torch.roll(x[..., :pad, :].flip(-2), half, dims=-1)
    bottom = torch.roll(x[..., -pad:, :].flip(-2), half, dims=-1)
    x = torch.cat([top, x, bottom], dim=-2)
    return torch.cat([x[..., -pad:], x, x[..., :pad]], dim=-1)


def _check_s2_batch(owner: str, x: torch.Tensor, channels: int, side: int | None = None) -> None:
    """InputArrayError unless ``x`` is `[batch, channels, 2b, 2b]` (2b = ``side`` when given, b >= 1)."""
    ok = isinstance(x, torch.Tensor) and x.ndim == 4 and x.shape[1] == channels
    ok = ok and x.shape[-1] == x.shape[-2] and x.shape[-1] % 2 == 0 and x.shape[-1] >= 2
    if ok and side is not None:
        ok = x.shape[-1] == side
    if not ok:
        grid = "2b, 2b" if side is None else f"{side}, {side}"
        got = list(x.shape) if isinstance(x, torch.Tensor) else type(x).__name__
        raise InputArrayError(f"{owner}: expected input [batch, {channels}, {grid}], got {got}")


class S2GridConv(nn.Module):
    """k x k correlation on the SOFT grid with sphere padding (:func:`pad_sphere`); z-roll equivariant.

    Args:
        in_channels, out_channels: channel counts.
        kernel_size: k (odd).
        bias: add a learnable bias per output channel.
        dilation: d, the step between the kernel's taps in cells (Yu & Koltun, "Multi-scale context
            aggregation by dilated convolutions", ICLR 2016): a k x k kernel spans (k - 1) d + 1 cells.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int = 3,
        *,
        bias: bool = True,
        dilation: int = 1,
    ) -> None:
        super().__init__()
        check_positive_ints(
            "S2GridConv",
            in_channels=in_channels,
            out_channels=out_channels,
            kernel_size=kernel_size,
            dilation=dilation,
        )
        if kernel_size % 2 == 0:
            raise ConfigError(f"S2GridConv: kernel_size must be odd, got {kernel_size}")
        self.in_channels, self.out_channels, self.kernel_size = in_channels, out_channels, kernel_size
        self.dilation = dilation
        self.conv = nn.Conv2d(in_channels, out_channels, kernel_size, bias=bias, dilation=dilation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x `[batch, in, 2b, 2b]` -> `[batch, out, 2b, 2b]`."""
        _check_s2_batch("S2GridConv", x, self.in_channels)
        return self.conv(pad_sphere(x, self.dilation * (self.kernel_size // 2)))

    def extra_repr(self) -> str:
        extra = f", dilation={self.dilation}" if self.dilation > 1 else ""
        return f"{self.in_channels}, {self.out_channels}, kernel_size={self.kernel_size}{extra}"


def zonal_degree_response(bandwidth: int, rings: int, spacing: float, samples: int = 64) -> torch.Tensor:
    """A[k, l] = 2 pi int phi_k(theta) P_l(cos theta) sin(theta) d theta / (2 pi int phi_k sin), `[rings, b]`.

    phi_k is the hat function of ring k (centre k * spacing, support k -+ spacing, clipped at 0); the
    integral is Gauss–Legendre quadrature with ``samples`` nodes on each side of the hat's centre, where the
    integrand is smooth (a line times sin(theta) P_l(cos theta)), accurate to about 1e-12 for l < 128.
    Normalised so that A[k, 0] = 1: a constant input passes a hat with weight 1 unchanged.
    """
    nodes, weights = np.polynomial.legendre.leggauss(max(samples, bandwidth // 2 + 2))
    table = np.zeros((rings, bandwidth))
    for k in range(rings):
        centre = k * spacing
        # the hat has a kink at its centre: integrate each side separately, where the integrand is smooth
        segments = [(lo, hi) for lo, hi in ((centre - spacing, centre), (centre, centre + spacing)) if hi > 0]
        theta = np.concatenate(
            [0.5 * (hi - max(lo, 0.0)) * nodes + 0.5 * (hi + max(lo, 0.0)) for lo, hi in segments]
        )
        quad = np.concatenate([0.5 * (hi - max(lo, 0.0)) * weights for lo, hi in segments])
        w = quad * np.sin(theta) * np.clip(1.0 - np.abs(theta - centre) / spacing, 0, 1)
        x = np.cos(theta)
        p_prev, p = np.ones_like(x), x.copy()  # P_0, P_1 by Bonnet's recursion
        table[k, 0] = w.sum()
        if bandwidth > 1:
            table[k, 1] = (w * p).sum()
        for l in range(2, bandwidth):
            p_prev, p = p, ((2 * l - 1) * x * p - (l - 1) * p_prev) / l
            table[k, l] = (w * p).sum()
        table[k] /= table[k, 0]
    return torch.from_numpy(table)


class S2ZonalConv(nn.Module):
    """Isotropic spherical convolution with hat-ring kernels (module docstring); exactly equivariant.

    Args:
        in_channels, out_channels: channel counts.
        bandwidth: b of the input and output grids.
        rings: hat functions per kernel (ring 0 at the centre).
        spacing: angle between rings in radians (default: one grid row, pi / 2b).
        bias: add a learnable bias per output channel.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        bandwidth: int,
        rings: int = 3,
        spacing: float | None = None,
        *,
        bias: bool = True,
    ) -> None:
        super().__init__()
        check_positive_ints(
            "S2ZonalConv",
            in_channels=in_channels,
            out_channels=out_channels,
            bandwidth=bandwidth,
            rings=rings,
        )
        self.in_channels, self.out_channels, self.bandwidth, self.rings = (
            in_channels,
            out_channels,
            bandwidth,
            rings,
        )
        if spacing is not None and (
            isinstance(spacing, bool) or not isinstance(spacing, int | float) or not 0.0 < spacing <= math.pi
        ):
            raise ConfigError(f"S2ZonalConv: spacing must be an angle in (0, pi] radians, got {spacing!r}")
        self.spacing = math.pi / (2 * bandwidth) if spacing is None else float(spacing)
        self.weight = nn.Parameter(
            torch.randn(in_channels, out_channels, rings) / math.sqrt(in_channels * rings)
        )
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        # float64, rounded to the weights' dtype when used: exact after .double() as well
        response = zonal_degree_response(bandwidth, rings, self.spacing)
        self.register_buffer("_response", response, persistent=False)  # [rings, l]
        degree = torch.cat([torch.full((l + 1,), l) for l in range(bandwidth)])
        self.register_buffer("_degree", degree, persistent=False)  # packed S2 index -> l

    def degree_mixing(self) -> torch.Tensor:
        """M_l[o, i] = sum_k w_iok A[k, l]: `[b, out, in]` channel mixing per degree."""
        return torch.einsum("iok,kl->loi", self.weight, self._response.to(self.weight.dtype))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x `[batch, in, 2b, 2b]` -> `[batch, out, 2b, 2b]`."""
        _check_s2_batch("S2ZonalConv", x, self.in_channels, 2 * self.bandwidth)
        coeffs = s2_analysis(x)  # [batch, in, b (b + 1) / 2] (pairs [..., 2] in real arithmetic)
        mixing = self.degree_mixing()[self._degree]  # [n, out, in]
        if coeffs.is_complex():
            y = torch.einsum("noi,bin->bon", mixing.to(coeffs.dtype), coeffs)
        else:
            y = torch.einsum("noi,binz->bonz", mixing, coeffs)
        y = s2_synthesis(y, self.bandwidth)
        return y if self.bias is None else y + self.bias.view(1, -1, 1, 1)

    def extra_repr(self) -> str:
        return (
            f"{self.in_channels}, {self.out_channels}, bandwidth={self.bandwidth}, rings={self.rings}, "
            f"spacing={self.spacing:.4g}"
        )
