r"""From SO(3) to S2: integration (or max) over the third Euler angle gamma.

``integrate_gamma(x, "mean")`` computes the normalised integral over the fibre g(alpha, beta, .),

.. math::

    h(\omega(\beta, \alpha)) = \frac{1}{2\pi} \int_0^{2\pi} f(\alpha, \beta, \gamma)\, d\gamma
    \approx \frac{1}{2b} \sum_{k < 2b} f(\alpha, \beta, \gamma_k),

which is exact on the grid for signals of bandwidth b (only the n = 0 coefficients survive, and the 2b-point
mean of e^{i n gamma} is 0 for 0 < |n| < 2b). The result is an S2 signal and the map is rotation-equivariant
(h[f(Q^{-1} .)] = h[f](Q^{-1} .)). S2AE used the un-normalised integral (sum times 2 pi / 2b), 2 pi times
this. ``"max"`` takes the maximum over gamma instead (equivariant for alpha rolls only; not linear).

Tensor layout: `[..., beta, alpha, gamma]` (each 2b) -> `[..., beta, alpha]`.
"""

from __future__ import annotations

import math
from typing import Literal

import torch
from torch import nn

from sphnet._cache import tensor_cache
from sphnet.errors import ConfigError, InputArrayError
from sphnet.harmonics import so3_lmax, so3_offset
from sphnet.nn._arithmetic import s2_synthesis

__all__ = ["GammaReduction", "SO3ToS2", "integrate_gamma", "integrate_gamma_coefficients"]

GammaReduction = Literal["mean", "max"]


def integrate_gamma(x: torch.Tensor, reduction: GammaReduction = "mean") -> torch.Tensor:
    """Reduce the gamma axis: `[..., 2b, 2b, 2b]` -> `[..., 2b, 2b]` ("mean" = (1/2pi) integral, or "max")."""
    if x.ndim < 3 or not (x.shape[-1] == x.shape[-2] == x.shape[-3]) or x.shape[-1] % 2 or x.shape[-1] < 2:
        raise InputArrayError(f"integrate_gamma: expected [..., 2b, 2b, 2b], got {list(x.shape)}")
    if reduction == "mean":
        return x.mean(dim=-1)
    if reduction == "max":
        return x.amax(dim=-1)
    raise ConfigError(f"integrate_gamma: reduction must be 'mean' or 'max', got {reduction!r}")


@tensor_cache(maxsize=64)
def _n0_index(degrees: int) -> torch.Tensor:
    """Flat SO(3) indices of (l, m, n = 0), m = 0..l, in S2 order l (l+1)/2 + m."""
    return torch.tensor(
        [so3_offset(l) + (m + l) * (l + 1) for l in range(degrees) for m in range(l + 1)], dtype=torch.long
    )


def integrate_gamma_coefficients(coeffs: torch.Tensor, b: int) -> torch.Tensor:
    """Gamma-mean of an SO(3) signal given by its coefficients, on the S2 grid of bandwidth b.

    (1/2pi) int f(alpha, beta, gamma) d gamma = sum_l N_l sum_m c^l_{m0} D^l_{m0}(alpha, beta, 0)
    = sum_l sum_m (c^l_{m0} / sqrt(2 pi)) Y_lm(beta, alpha), since N_l sqrt(4 pi / (2l+1)) = 1 / sqrt(2 pi).

    coeffs `[..., P(L)]` complex (or real pairs `[..., P(L), 2]`) -> real `[..., 2b, 2b]` (b >= L); equals
    ``integrate_gamma(so3_ifft(coeffs, b))`` without the SO(3) synthesis.
    """
    axis = -1 if coeffs.is_complex() else -2  # pairs: the coefficient axis is the second last
    index = _n0_index(so3_lmax(coeffs.select(-1, 0) if axis == -2 else coeffs)).to(coeffs.device)
    return s2_synthesis(coeffs.index_select(axis, index) / math.sqrt(2 * math.pi), b)


class SO3ToS2(nn.Module):
    """Module form of :func:`integrate_gamma`."""

    def __init__(self, reduction: GammaReduction = "mean") -> None:
        super().__init__()
        if reduction not in ("mean", "max"):
            raise ConfigError(f"SO3ToS2: reduction must be 'mean' or 'max', got {reduction!r}")
        self.reduction: GammaReduction = reduction

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """`[..., 2b, 2b, 2b]` -> `[..., 2b, 2b]`."""
        return integrate_gamma(x, self.reduction)

    def extra_repr(self) -> str:
        return f"reduction={self.reduction!r}"
