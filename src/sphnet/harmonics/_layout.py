"""Packed layouts of the spectra of real signals, and the band-limit rule.

Band limit: a signal of bandwidth b lives on a 2b-point grid per axis and has degrees l < b; ``l_max`` is
always exclusive.

S2, degrees l < L, orders m = 0..l (c_{l,-m} = (-1)^m conj(c_lm) is implied):
    flat index  l (l + 1) / 2 + m,          size  L (L + 1) / 2
SO(3), degrees l < L, m = -l..l, n = 0..l (c^l_{-m,-n} = (-1)^(m-n) conj(c^l_mn) is implied):
    flat index  so3_offset(l) + (m + l)(l + 1) + n,   size  sum_{l<L} (2l+1)(l+1)

Both are degree-major, so truncating to degrees l < L' is the prefix ``c[..., :num_coeffs(L')]`` and
zero-padding is ``torch.nn.functional.pad(c, (0, num_coeffs(L'') - num_coeffs(L)))``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from sphnet._checks import as_int
from sphnet.errors import ConfigError, InputArrayError


def s2_num_coeffs(l_max: int) -> int:
    """Number of stored S2 coefficients of a real signal with degrees l < l_max: L(L+1)/2."""
    return l_max * (l_max + 1) // 2


def so3_offset(l: int) -> int:
    """Flat index of (l, m = -l, n = 0) in the SO(3) layout: sum_{l' < l} (2l'+1)(l'+1)."""
    squares, plain = (l - 1) * l * (2 * l - 1) // 6, l * (l - 1) // 2
    return 2 * squares + 3 * plain + l


def so3_num_coeffs(l_max: int) -> int:
    """Number of stored SO(3) coefficients of a real signal with degrees l < l_max."""
    return so3_offset(l_max)


def _check_degree(owner: str, name: str, value: object, limit: int | None = None) -> int:
    """``value`` as a Python int when it is an integer 0 <= value (< limit when given); ConfigError else."""
    number = as_int(value)
    if number is None or number < 0 or (limit is not None and number >= limit):
        bound = f"0 <= {name} < {limit}" if limit is not None else f"{name} >= 0"
        raise ConfigError(f"{owner}: {name} must be an int with {bound}, got {value!r}")
    return number


def _lmax_from_size(size: int, count) -> int:
    l_max = 0
    while count(l_max) < size:
        l_max += 1
    if count(l_max) != size:
        raise InputArrayError(f"coefficient axis of size {size} is not a whole number of degrees")
    return l_max


def s2_lmax(coeffs: torch.Tensor) -> int:
    """The exclusive maximum degree L of S2 coefficients `[..., L(L+1)/2]`."""
    return _lmax_from_size(coeffs.shape[-1], s2_num_coeffs)


def so3_lmax(coeffs: torch.Tensor) -> int:
    """The exclusive maximum degree L of SO(3) coefficients `[..., so3_num_coeffs(L)]`."""
    return _lmax_from_size(coeffs.shape[-1], so3_num_coeffs)


def so3_degree_block(coeffs: torch.Tensor, l: int) -> torch.Tensor:
    """View of degree l: `[..., 2l+1, l+1]`, rows m = -l..l, columns n = 0..l (0 <= l < L)."""
    l = _check_degree("so3_degree_block", "l", l, so3_lmax(coeffs))
    return coeffs[..., so3_offset(l) : so3_offset(l + 1)].unflatten(-1, (2 * l + 1, l + 1))


def s2_degree_block(coeffs: torch.Tensor, l: int) -> torch.Tensor:
    """View of degree l: `[..., l+1]`, orders m = 0..l (0 <= l < L)."""
    l = _check_degree("s2_degree_block", "l", l, s2_lmax(coeffs))
    return coeffs[..., s2_num_coeffs(l) : s2_num_coeffs(l + 1)]


def s2_resize(coeffs: torch.Tensor, l_max: int) -> torch.Tensor:
    """Truncate (l < l_max) or zero-pad S2 coefficients to degrees l < l_max (an int >= 0)."""
    return _resize(coeffs, s2_num_coeffs(_check_degree("s2_resize", "l_max", l_max)))


def so3_resize(coeffs: torch.Tensor, l_max: int) -> torch.Tensor:
    """Truncate (l < l_max) or zero-pad SO(3) coefficients to degrees l < l_max (an int >= 0)."""
    return _resize(coeffs, so3_num_coeffs(_check_degree("so3_resize", "l_max", l_max)))


def _resize(coeffs: torch.Tensor, size: int) -> torch.Tensor:
    have = coeffs.shape[-1]
    return coeffs[..., :size] if size <= have else F.pad(coeffs, (0, size - have))


def so3_degree_norms(l_max: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """N_l = sqrt((2l+1) / (8 pi^2)) per stored coefficient, `[so3_num_coeffs(l_max)]`."""
    return torch.cat(
        [
            torch.full(((2 * l + 1) * (l + 1),), math.sqrt((2 * l + 1) / (8 * math.pi**2)), dtype=dtype)
            for l in range(l_max)
        ]
    )


def s2_degree_norms(l_max: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """sqrt((2l+1) / (4 pi)) per stored coefficient, `[s2_num_coeffs(l_max)]`."""
    return torch.cat(
        [torch.full((l + 1,), math.sqrt((2 * l + 1) / (4 * math.pi)), dtype=dtype) for l in range(l_max)]
    )


def s2_make_real(coeffs: torch.Tensor) -> torch.Tensor:
    """Project arbitrary coefficients onto those of a real signal: the m = 0 entries become real."""
    l_max = s2_lmax(coeffs)
    zero = torch.tensor([s2_num_coeffs(l) for l in range(l_max)], device=coeffs.device)
    out = coeffs.clone()
    out[..., zero] = out[..., zero].real.to(coeffs.dtype)
    return out


def so3_make_real(coeffs: torch.Tensor) -> torch.Tensor:
    """Project arbitrary coefficients onto those of a real signal.

    Only the n = 0 column is constrained: c^l_{-m,0} = (-1)^m conj(c^l_{m,0}); it is replaced by the
    average of itself and its mirror image.
    """
    out = coeffs.clone()
    for l in range(so3_lmax(coeffs)):
        col = so3_degree_block(out, l)[..., :, 0]  # [..., 2l+1], m = -l..l
        sign = torch.tensor(
            [(-1.0) ** abs(m) for m in range(-l, l + 1)], dtype=col.real.dtype, device=col.device
        )
        mirror = sign * col.flip(-1).conj()
        so3_degree_block(out, l)[..., :, 0] = 0.5 * (col + mirror)
    return out
