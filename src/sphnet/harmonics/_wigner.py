"""Wigner small-d functions by the three-term recursion in the degree l (Kostelec & Rockmore).

    d^l_mn(beta) = <l m| exp(-i beta J_y) |l n>,   d^1_{-1,0}(beta) = +sin(beta)/sqrt(2)

Start, for m >= |n| at l = m:

    d^m_mn(beta) = (-1)^(m-n) sqrt((2m)! / ((m+n)! (m-n)!)) cos(beta/2)^(m+n) sin(beta/2)^(m-n)

Recursion, from l to l + 1:

    sqrt(((l+1)^2 - m^2)((l+1)^2 - n^2)) / ((l+1)(2l+1)) d^{l+1}
        = (cos beta - m n / (l (l+1))) d^l - sqrt((l^2 - m^2)(l^2 - n^2)) / (l (2l+1)) d^{l-1}

The start is evaluated in log space (no overflow of the factorials, graceful underflow near the poles), the
recursion in float64. Every other (m, n) follows from the symmetries

    d^l_mn = (-1)^(m-n) d^l_nm = d^l_{-n,-m},     d^l_{-m,n}(beta) = (-1)^(l-n) d^l_mn(pi - beta).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from sphnet._checks import as_int
from sphnet.errors import ConfigError


def _recursion_tables(m: torch.Tensor, n: torch.Tensor, beta: torch.Tensor, l_max: int):
    """Run the recursion for the pairs (m_e, n_e), m_e >= |n_e|, sorted by m, for l < l_max.

    Yields ``(l, count, values)`` for every l: the first ``count`` pairs (those with m <= l) are active and
    ``values`` `[count, nbeta]` holds d^l_{m_e n_e}(beta) for them.
    """
    mf, nf = m.to(torch.float64), n.to(torch.float64)
    beta = beta.to(torch.float64).reshape(-1)
    cos_b = torch.cos(beta)[None, :]
    log_norm = 0.5 * (torch.lgamma(2 * mf + 1) - torch.lgamma(mf + nf + 1) - torch.lgamma(mf - nf + 1))
    log_c, log_s = torch.log(torch.cos(beta / 2)), torch.log(torch.sin(beta / 2))
    # cos(beta/2)^0 must be 1 even where log is -inf (beta = pi), likewise for sin at beta = 0.
    pow_c = torch.where((mf + nf)[:, None] == 0, 0.0, (mf + nf)[:, None] * log_c[None, :])
    pow_s = torch.where((mf - nf)[:, None] == 0, 0.0, (mf - nf)[:, None] * log_s[None, :])
    sign = 1.0 - 2.0 * torch.remainder(mf - nf, 2)[:, None]
    start = sign * torch.exp(log_norm[:, None] + pow_c + pow_s)

    counts = torch.searchsorted(m.contiguous(), torch.arange(l_max, dtype=m.dtype), right=True)
    d_prev = torch.zeros_like(start)
    d_cur = torch.zeros_like(start)
    for l in range(l_max):
        c = int(counts[l])
        c_old = int(counts[l - 1]) if l > 0 else 0
        if c_old > 0:
            # advance the pairs already running from degree l-1 to l
            lp = float(l - 1)
            mm, nn = mf[:c_old, None], nf[:c_old, None]
            a = (lp + 1) * (2 * lp + 1) / torch.sqrt(((lp + 1) ** 2 - mm**2) * ((lp + 1) ** 2 - nn**2))
            mn_term = mm * nn / (lp * (lp + 1)) if lp > 0 else torch.zeros_like(mm)
            b_coef = (
                (
                    torch.sqrt((lp**2 - mm**2).clamp_min(0) * (lp**2 - nn**2).clamp_min(0))
                    / (lp * (2 * lp + 1))
                )
                if lp > 0
                else torch.zeros_like(mm)
            )
            d_next = a * ((cos_b - mn_term) * d_cur[:c_old] - b_coef * d_prev[:c_old])
            d_prev[:c_old] = d_cur[:c_old]
            d_cur[:c_old] = d_next
        if c > c_old:
            d_cur[c_old:c] = start[c_old:c]
            d_prev[c_old:c] = 0.0
        yield l, c, d_cur[:c]


def wigner_d_packed(
    m: Sequence[int] | torch.Tensor, n: Sequence[int] | torch.Tensor, beta: torch.Tensor, l_max: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """d^l_{m_e n_e}(beta_j) for l in [m_e, l_max), packed entry after entry.

    Args:
        m, n: `[E]` orders with m_e >= |n_e|, sorted by m (non-decreasing).
        beta: `[nbeta]` angles.
        l_max: exclusive maximum degree.

    Returns:
        values: flat float64; entry e occupies ``values[offsets[e]:offsets[e+1]]`` viewed as
            `[l_max - m_e, nbeta]` (degree l = m_e + row).
        offsets: `[E + 1]` int64.
    """
    m = torch.as_tensor(m, dtype=torch.int64)
    n = torch.as_tensor(n, dtype=torch.int64)
    if (m < n.abs()).any() or (m[1:] < m[:-1]).any():
        raise ValueError("wigner_d_packed needs m >= |n| and m sorted")
    beta = torch.as_tensor(beta, dtype=torch.float64).reshape(-1)
    nb = beta.numel()
    sizes = (l_max - m).clamp_min(0) * nb
    offsets = torch.zeros(m.numel() + 1, dtype=torch.int64)
    offsets[1:] = torch.cumsum(sizes, 0)
    out = torch.zeros(int(offsets[-1]), dtype=torch.float64)
    j = torch.arange(nb, dtype=torch.int64)
    for l, c, values in _recursion_tables(m, n, beta, l_max):
        if c == 0:
            continue
        idx = offsets[:c, None] + (l - m[:c, None]) * nb + j[None, :]
        out[idx.reshape(-1)] = values.reshape(-1)
    return out, offsets


def _check_int(owner: str, name: str, value: object) -> int:
    """``value`` as a Python int when it is an integer >= 0 (:func:`sphnet._checks.as_int`)."""
    number = as_int(value)
    if number is None or number < 0:
        raise ConfigError(f"{owner}: {name} must be an int >= 0, got {value!r}")
    return number


def wigner_d_matrices(l_max: int, beta: torch.Tensor | float) -> list[torch.Tensor]:
    """All Wigner small-d matrices of degree l < l_max (an int >= 0) at the angles ``beta``.

    Returns:
        list over l of float64 `[*beta.shape, 2l+1, 2l+1]`, indexed [m+l, n+l].
    """
    l_max = _check_int("wigner_d_matrices", "l_max", l_max)
    beta = torch.as_tensor(beta, dtype=torch.float64)
    shape = beta.shape
    flat = beta.reshape(-1)
    # pairs m >= |n|, sorted by m
    pairs = [(mm, nn) for mm in range(l_max) for nn in range(-mm, mm + 1)]
    if not pairs:
        return []
    m = torch.tensor([p[0] for p in pairs], dtype=torch.int64)
    n = torch.tensor([p[1] for p in pairs], dtype=torch.int64)
    mats = [torch.zeros(flat.numel(), 2 * l + 1, 2 * l + 1, dtype=torch.float64) for l in range(l_max)]
    for l, c, values in _recursion_tables(m, n, flat, l_max):
        mm, nn = m[:c], n[:c]
        v = values.T  # [nbeta, c]
        d = mats[l]
        sign = (1 - 2 * torch.remainder(mm - nn, 2)).to(torch.float64)
        d[:, mm + l, nn + l] = v  # m >= |n|
        d[:, -mm + l, -nn + l] = v * sign  # d_{-m,-n} = (-1)^{m-n} d_{mn}
        d[:, nn + l, mm + l] = v * sign  # d_{nm} = (-1)^{m-n} d_{mn}
        d[:, -nn + l, -mm + l] = v  # d_{-n,-m} = d_{mn}
    return [d.reshape(*shape, 2 * l + 1, 2 * l + 1) for l, d in enumerate(mats)]


def wigner_d_matrix(l: int, beta: torch.Tensor | float) -> torch.Tensor:
    """Wigner small-d matrix of degree l (an int >= 0): float64 `[*beta.shape, 2l+1, 2l+1]`, [m+l, n+l]."""
    l = _check_int("wigner_d_matrix", "l", l)
    return wigner_d_matrices(l + 1, beta)[l]


def wigner_D_matrices(
    l_max: int, alpha: torch.Tensor | float, beta: torch.Tensor | float, gamma: torch.Tensor | float
) -> list[torch.Tensor]:
    """All Wigner D matrices D^l_mn(alpha, beta, gamma) = e^{i m alpha} d^l_mn(beta) e^{i n gamma}, l < l_max.

    The angles broadcast against each other. Returns a list over l of complex128
    `[*shape, 2l+1, 2l+1]`, indexed [m+l, n+l].
    """
    l_max = _check_int("wigner_D_matrices", "l_max", l_max)
    alpha, beta, gamma = torch.broadcast_tensors(
        *(torch.as_tensor(a, dtype=torch.float64) for a in (alpha, beta, gamma))
    )
    out = []
    for l, d in enumerate(wigner_d_matrices(l_max, beta)):
        k = torch.arange(-l, l + 1, dtype=torch.float64)
        phase_m = torch.exp(1j * alpha[..., None] * k)  # [..., 2l+1]
        phase_n = torch.exp(1j * gamma[..., None] * k)
        out.append(phase_m[..., :, None] * d * phase_n[..., None, :])
    return out


def wigner_D_matrix(
    l: int, alpha: torch.Tensor | float, beta: torch.Tensor | float, gamma: torch.Tensor | float
) -> torch.Tensor:
    """Wigner D matrix of degree l (see :func:`wigner_D_matrices`): complex128 `[..., 2l+1, 2l+1]`."""
    l = _check_int("wigner_D_matrix", "l", l)
    return wigner_D_matrices(l + 1, alpha, beta, gamma)[l]
