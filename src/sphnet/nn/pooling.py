r"""Spectral pooling and unpooling of SO(3) signals: exact degree truncation and zero-padding.

``SO3Pool(b_in, b_out)`` (b_out <= b_in) and ``SO3Unpool(b_in, b_out)`` (b_out >= b_in) both compute

.. math::

    y(g) = \sum_{l < \min(b_\mathrm{in}, b_\mathrm{out})} N_l \sum_{m, n} \hat f^l_{mn} D^l_{mn}(g),
    \qquad \hat f = \mathrm{so3\_fft}(f),

sampled on the SOFT grid of bandwidth b_out: pooling keeps the degrees l < b_out (a low-pass filter, unlike
S2AE's fftshift of the flat coefficient axis) and resamples on the coarser grid; unpooling resamples a
signal of bandwidth b_in on the finer grid, i.e. pads its spectrum with zeros. Both are linear, commute with
every rotation for band-limited inputs (and with alpha rolls common to both grids for any input), and get
their gradients from autograd through the transforms (the exact adjoint).

Tensor layout: `[batch, channel, beta, alpha, gamma]` (any leading dims), each axis 2 b_in in and 2 b_out out.
"""

from __future__ import annotations

import torch
from torch import nn

from sphnet.errors import ConfigError
from sphnet.harmonics import so3_fft, so3_ifft, so3_num_coeffs
from sphnet.nn._checks import check_positive_ints

__all__ = ["SO3Pool", "SO3Unpool", "so3_coefficients", "so3_resample"]


def so3_resample(x: torch.Tensor, b_in: int, b_out: int) -> torch.Tensor:
    """Band-limit to l < min(b_in, b_out) and resample: `[..., 2b_in, 2b_in, 2b_in]` -> `[..., 2b_out]*3`."""
    side = 2 * b_in
    if x.ndim < 3 or tuple(x.shape[-3:]) != (side, side, side):
        raise ValueError(f"so3_resample: expected [..., {side}, {side}, {side}], got {list(x.shape)}")
    return so3_ifft(so3_fft(x, l_max=min(b_in, b_out)), b_out)


def so3_coefficients(x: torch.Tensor, degrees: int) -> torch.Tensor:
    """Spectrum with exactly ``degrees`` degrees: truncated, or zero-padded when x has fewer.

    x `[..., 2b, 2b, 2b]` -> complex `[..., P(degrees)]`; equals ``so3_fft(so3_resample(x, b, b'))`` for any
    grid b' >= degrees, without the grid round trip.
    """
    b = x.shape[-1] // 2
    coeffs = so3_fft(x, l_max=min(b, degrees))
    missing = so3_num_coeffs(degrees) - coeffs.shape[-1]
    return torch.nn.functional.pad(coeffs, (0, missing)) if missing > 0 else coeffs


class SO3Pool(nn.Module):
    """Keep degrees l < b_out and resample on the SOFT grid of bandwidth b_out (b_out <= b_in)."""

    def __init__(self, b_in: int, b_out: int) -> None:
        super().__init__()
        check_positive_ints("SO3Pool", b_in=b_in, b_out=b_out)
        if b_out > b_in:
            raise ConfigError(f"SO3Pool: b_out must be <= b_in = {b_in}, got {b_out} (use SO3Unpool)")
        self.b_in, self.b_out = b_in, b_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """`[..., 2b_in, 2b_in, 2b_in]` -> `[..., 2b_out, 2b_out, 2b_out]`."""
        return so3_resample(x, self.b_in, self.b_out)

    def extra_repr(self) -> str:
        return f"b_in={self.b_in}, b_out={self.b_out}"


class SO3Unpool(nn.Module):
    """Zero-pad the spectrum (degrees b_in <= l < b_out are 0), resample on the finer grid (b_out >= b_in)."""

    def __init__(self, b_in: int, b_out: int) -> None:
        super().__init__()
        check_positive_ints("SO3Unpool", b_in=b_in, b_out=b_out)
        if b_out < b_in:
            raise ConfigError(f"SO3Unpool: b_out must be >= b_in = {b_in}, got {b_out} (use SO3Pool)")
        self.b_in, self.b_out = b_in, b_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """`[..., 2b_in, 2b_in, 2b_in]` -> `[..., 2b_out, 2b_out, 2b_out]`."""
        return so3_resample(x, self.b_in, self.b_out)

    def extra_repr(self) -> str:
        return f"b_in={self.b_in}, b_out={self.b_out}"
