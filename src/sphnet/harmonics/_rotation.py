"""Rotations of band-limited signals, applied to their coefficients.

The rotated signal is (L_R f)(x) = f(R^-1 x), R = g(alpha, beta, gamma) (ZYZ). With Y_lm(R x) =
sum_p D^l_mp(R) Y_lp(x) and D(R^-1) = D(R)^H, each degree transforms as

    S2:     c'_l = conj(D^l(R)) c_l              (vector over m)
    SO(3):  C'^l = conj(D^l(R)) C^l              (matrix over m, every column n)

Real signals stay real, so the packed half layouts are rotated as they are.
"""

from __future__ import annotations

import torch

from sphnet.errors import InputArrayError
from sphnet.harmonics._layout import s2_lmax, s2_num_coeffs, so3_lmax, so3_offset
from sphnet.harmonics._wigner import wigner_D_matrices


def _check_complex(coeffs: torch.Tensor, name: str) -> None:
    """InputArrayError unless ``coeffs`` is a complex64 / complex128 tensor (the imaginary parts of real
    input would otherwise be dropped in silence by the cast of the complex rotation matrices)."""
    if not isinstance(coeffs, torch.Tensor) or coeffs.dtype not in (torch.complex64, torch.complex128):
        got = coeffs.dtype if isinstance(coeffs, torch.Tensor) else type(coeffs).__name__
        raise InputArrayError(f"{name}: expected complex coefficients (complex64 or complex128), got {got}")


def _rotation_matrices(l_max: int, alpha, beta, gamma, like: torch.Tensor) -> list[torch.Tensor]:
    mats = wigner_D_matrices(l_max, alpha, beta, gamma)
    return [d.conj().to(device=like.device, dtype=like.dtype) for d in mats]


def so3_rotate_coeffs(coeffs: torch.Tensor, alpha, beta, gamma) -> torch.Tensor:
    """Coefficients of f(R^-1 g) from those of f: `[..., so3_num_coeffs(L)]` -> same shape.

    The angles may be floats or tensors broadcasting against ``coeffs.shape[:-1]``.
    """
    _check_complex(coeffs, "so3_rotate_coeffs")
    L = so3_lmax(coeffs)
    blocks = []
    for l, rot in enumerate(_rotation_matrices(L, alpha, beta, gamma, coeffs)):
        c = coeffs[..., so3_offset(l) : so3_offset(l + 1)].unflatten(-1, (2 * l + 1, l + 1))  # [..., m, n]
        blocks.append((rot @ c).flatten(-2))  # rot [..., p, m]
    return torch.cat(blocks, dim=-1)


def s2_rotate_coeffs(coeffs: torch.Tensor, alpha, beta, gamma) -> torch.Tensor:
    """Coefficients of f(R^-1 x) from those of f: `[..., s2_num_coeffs(L)]` -> same shape.

    The half layout (m >= 0) is expanded to all m with c_{l,-m} = (-1)^m conj(c_lm), rotated, and packed.
    """
    _check_complex(coeffs, "s2_rotate_coeffs")
    L = s2_lmax(coeffs)
    blocks = []
    for l, rot in enumerate(_rotation_matrices(L, alpha, beta, gamma, coeffs)):
        half = coeffs[..., s2_num_coeffs(l) : s2_num_coeffs(l + 1)]  # m = 0..l
        sign = torch.tensor([(-1.0) ** m for m in range(l, 0, -1)], dtype=half.real.dtype, device=half.device)
        full = torch.cat([sign * half[..., 1:].flip(-1).conj(), half], dim=-1)  # m = -l..l
        blocks.append((rot @ full[..., None])[..., l:, 0])
    return torch.cat(blocks, dim=-1)
