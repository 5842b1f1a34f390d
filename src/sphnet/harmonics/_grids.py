"""The SOFT / Driscoll–Healy grid of bandwidth b and its quadrature weights.

Grid (Kostelec & Rockmore), for j, k < 2b:

    beta_j  = pi (2 j + 1) / (4 b)        (polar angle, never a pole)
    alpha_k = gamma_k = 2 pi k / (2 b)    (azimuth and third Euler angle)

A point of S2 is omega(beta, alpha) = Rz(alpha) Ry(beta) e_z = (sin b cos a, sin b sin a, cos b), so +x at
z = 0 lands at alpha = 0, beta = pi/2.

Quadrature: ``dh_weights(b)[j]`` is w_j with  sum_{j,k} w_j f(beta_j, alpha_k) = int_{S2} f d omega  (area
4 pi), exact when f has degree < 2b, so exact for products of two signals of bandwidth b. On SO(3)
``so3_weights(b)[j]`` = w_j * 2 pi / (2b) integrates over the Haar measure d alpha sin(beta) d beta d gamma
(volume 8 pi^2).
"""

from __future__ import annotations

import math

import torch

from sphnet._checks import as_int
from sphnet.errors import ConfigError


def _check_bandwidth(b: int) -> int:
    """``b`` as a Python int when it is a positive integer (:func:`sphnet._checks.as_int`)."""
    value = as_int(b)
    if value is None or value < 1:
        raise ConfigError(f"bandwidth must be a positive int, got {b!r}")
    return value


def dh_grid(b: int) -> tuple[torch.Tensor, torch.Tensor]:
    """SOFT grid of S2 at bandwidth ``b``.

    Returns:
        beta: `[2b]` float64, beta_j = pi (2j+1) / (4b).
        alpha: `[2b]` float64, alpha_k = 2 pi k / (2b).
    """
    b = _check_bandwidth(b)
    j = torch.arange(2 * b, dtype=torch.float64)
    return math.pi * (2 * j + 1) / (4 * b), 2 * math.pi * j / (2 * b)


def so3_grid(b: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """SOFT grid of SO(3) at bandwidth ``b`` (ZYZ Euler angles, g = Rz(alpha) Ry(beta) Rz(gamma)).

    Returns:
        beta, alpha, gamma: each `[2b]` float64; gamma equals alpha.
    """
    beta, alpha = dh_grid(b)
    return beta, alpha, alpha.clone()


def dh_weights(b: int) -> torch.Tensor:
    """Quadrature weights of the SOFT grid on S2 (area measure, total 4 pi).

    w_j = (pi / b) * (2 / b) sin(beta_j) sum_{k<b} sin((2j+1)(2k+1) pi / (4b)) / (2k+1)

    Returns:
        `[2b]` float64; sum over beta and alpha of w_j is 4 pi.
    """
    b = _check_bandwidth(b)
    beta, _ = dh_grid(b)
    j = torch.arange(2 * b, dtype=torch.float64)[:, None]
    k = torch.arange(b, dtype=torch.float64)[None, :]
    series = (torch.sin((2 * j + 1) * (2 * k + 1) * math.pi / (4 * b)) / (2 * k + 1)).sum(dim=1)
    return (math.pi / b) * (2.0 / b) * torch.sin(beta) * series


def so3_weights(b: int) -> torch.Tensor:
    """Quadrature weights of the SOFT grid on SO(3) (Haar measure, total 8 pi^2).

    Returns:
        `[2b]` float64, w_j * 2 pi / (2b), indexed by beta.
    """
    b = _check_bandwidth(b)
    return dh_weights(b) * (math.pi / b)
