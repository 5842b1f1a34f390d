r"""Spectral resampling of SO(3) signals: exact degree truncation (pooling) and zero-padding (unpooling).

``SO3Resample(b_in, b_out)`` and its function form ``so3_resample(x, b_in, b_out)`` compute

.. math::

    y(g) = \sum_{l < \min(b_\mathrm{in}, b_\mathrm{out})} N_l \sum_{m, n} \hat f^l_{mn} D^l_{mn}(g),
    \qquad \hat f = \mathrm{so3\_fft}(f),

sampled on the SOFT grid of bandwidth b_out. With b_out < b_in this is pooling: the degrees l < b_out are
kept (a low-pass filter, unlike S2AE's fftshift of the flat coefficient axis) and resampled on the coarser
grid; with b_out > b_in it is unpooling: the signal is resampled on the finer grid, i.e. its spectrum is
padded with zeros (``sphnet.harmonics.so3_resize`` on the coefficients). The map is linear, commutes with
every rotation for band-limited inputs (and with alpha rolls common to both grids for any input), and gets
its gradient from autograd through the transforms (the exact adjoint).

Tensor layout: `[batch, channel, beta, alpha, gamma]` (any leading dims), each axis 2 b_in in and 2 b_out out.
"""

from __future__ import annotations

import torch
from torch import nn

from sphnet._checks import check_positive_ints
from sphnet.errors import InputArrayError
from sphnet.nn._arithmetic import so3_analysis, so3_synthesis

__all__ = ["SO3Resample", "so3_resample"]


def so3_resample(x: torch.Tensor, b_in: int, b_out: int) -> torch.Tensor:
    """Band-limit to l < min(b_in, b_out) and resample: `[..., 2b_in, 2b_in, 2b_in]` -> `[..., 2b_out]*3`."""
    check_positive_ints("so3_resample", b_in=b_in, b_out=b_out)
    side = 2 * b_in
    if x.ndim < 3 or tuple(x.shape[-3:]) != (side, side, side):
        raise InputArrayError(f"so3_resample: expected [..., {side}, {side}, {side}], got {list(x.shape)}")
    return so3_synthesis(so3_analysis(x, l_max=min(b_in, b_out)), b_out)


class SO3Resample(nn.Module):
    """Keep degrees l < min(b_in, b_out) and resample on the SOFT grid of bandwidth b_out (see module doc).

    b_out < b_in pools (exact degree truncation), b_out > b_in unpools (exact zero-padding of the spectrum).
    """

    def __init__(self, b_in: int, b_out: int) -> None:
        super().__init__()
        check_positive_ints("SO3Resample", b_in=b_in, b_out=b_out)
        self.b_in, self.b_out = b_in, b_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """`[..., 2b_in, 2b_in, 2b_in]` -> `[..., 2b_out, 2b_out, 2b_out]`."""
        return so3_resample(x, self.b_in, self.b_out)

    def extra_repr(self) -> str:
        return f"b_in={self.b_in}, b_out={self.b_out}"
