"""Fast S2 and SO(3) Fourier transforms of real signals on the SOFT grid (plain torch: fft, bmm, gather).

S2, orthonormal spherical harmonics Y_lm (see the package docstring):

    c_lm = sum_j w_j sqrt((2l+1)/4pi) d^l_m0(beta_j) X(beta_j, m),
    X(beta, m) = sum_k f(beta, alpha_k) e^{-i m alpha_k}
    f(beta_j, alpha_k) = sum_m e^{i m alpha_k} sum_l sqrt((2l+1)/4pi) d^l_m0(beta_j) c_lm

SO(3), orthonormal N_l D^l_mn, N_l = sqrt((2l+1)/(8 pi^2)):

    c^l_mn = N_l sum_j w'_j d^l_mn(beta_j) X(beta_j, m, n),   X = 2-D DFT over (alpha, gamma)
    f(beta_j, alpha, gamma) = sum_{m,n} e^{i(m alpha + n gamma)} sum_l N_l d^l_mn(beta_j) c^l_mn

w_j and w'_j are ``dh_weights`` and ``so3_weights``. Only n >= 0 (SO(3)) or m >= 0 (S2) is computed: real
FFTs, and the orders of negative m are read on the mirrored beta grid (d^l_{-m,n}(beta) =
(-1)^(l-n) d^l_mn(pi - beta)), so the Wigner step costs sum_k (k+1)(L-k) 2b multiply-adds per row, a third of
the padded [m, n, l] product.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from sphnet._cache import tensor_cache
from sphnet._checks import as_int
from sphnet.errors import ConfigError, InputArrayError
from sphnet.harmonics._grids import dh_weights, so3_weights
from sphnet.harmonics._layout import (
    s2_degree_norms,
    s2_lmax,
    s2_num_coeffs,
    so3_degree_norms,
    so3_lmax,
    so3_num_coeffs,
)
from sphnet.harmonics._tables import s2_table, so3_plan, so3_table

_REAL_DTYPES = (torch.float32, torch.float64)
_COMPLEX_DTYPES = (torch.complex64, torch.complex128)


def _grid_bandwidth(x: torch.Tensor, ndim: int, name: str) -> int:
    """b of a real signal `x` on the SOFT grid: every one of its last ``ndim`` axes has size 2b >= 2.

    Raises InputArrayError for anything but a float32 / float64 tensor of that form.
    """
    if not isinstance(x, torch.Tensor):
        raise InputArrayError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
    if x.dtype not in _REAL_DTYPES:
        raise InputArrayError(
            f"{name}: expected a real floating-point (float32 or float64) signal, got dtype {x.dtype}"
        )
    axes = "[..., beta, alpha, gamma]" if ndim == 3 else "[..., beta, alpha]"
    # comparisons rather than a set of the sizes: under torch.jit.trace the sizes are tensors
    if x.dim() < ndim or any(s != x.shape[-1] for s in x.shape[-ndim:]) or x.shape[-1] % 2 or x.shape[-1] < 2:
        raise InputArrayError(
            f"{name}: expected a signal {axes} (b >= 1) with every grid axis of equal even size 2b, "
            f"got shape {tuple(x.shape)}"
        )
    return int(x.shape[-1]) // 2  # a Python int for the table caches, also under torch.jit.trace


def _check_lmax(l_max: int | None, b: int, name: str) -> int:
    if l_max is None:
        return b
    value = as_int(l_max)
    if value is None or not 1 <= value <= b:
        raise ConfigError(f"{name}: l_max must be an int with 1 <= l_max <= b = {b}, got {l_max!r}")
    return value


def _check_coeffs(c: torch.Tensor, name: str, lmax) -> int:
    """L of packed coefficients `c` (``lmax`` reads it from the size); InputArrayError unless complex64 /
    complex128 with at least one degree."""
    if not isinstance(c, torch.Tensor) or c.dtype not in _COMPLEX_DTYPES:
        raise InputArrayError(
            f"{name}: expected complex coefficients (complex64 or complex128), got "
            f"{c.dtype if isinstance(c, torch.Tensor) else type(c).__name__}"
        )
    if c.dim() < 1 or c.shape[-1] == 0:
        raise InputArrayError(
            f"{name}: coeffs must be [..., P] with P >= 1 (at least degree 0), got shape {tuple(c.shape)}"
        )
    return lmax(c)


def _check_grid(b: int, l_max: int, name: str) -> int:
    value = as_int(b)
    if value is None or value < l_max:
        raise ConfigError(f"{name}: grid bandwidth b must be an int >= l_max = {l_max}, got {b!r}")
    return value


@tensor_cache(maxsize=64)
def _quadrature(kind: str, b: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    return (dh_weights(b) if kind == "s2" else so3_weights(b)).to(device=device, dtype=dtype)


def _half_weights(l_max: int) -> torch.Tensor:
    """omega_n per stored SO(3) coefficient: 2 for n > 0 (it stands for n and -n as well), 1 for n = 0."""
    return torch.cat([(1.0 + (torch.arange(l + 1) > 0).double()).repeat(2 * l + 1) for l in range(l_max)])


@tensor_cache(maxsize=64)
def _so3_gather(l_max: int, device: torch.device, dtype: torch.dtype, adjoint: bool):
    """Row maps between packed coefficients and the product buffer, whose rows are `[Ntot, R, 2]`.

    Every coefficient and every product input moves as one row of 2R numbers (all signals at once).

    Returns:
        coeff_rows: `[P]` product row of every coefficient; coeff_scale: `[P]` sign * N_l (times omega_n for
            the adjoint of the inverse).
        product_rows: `[Ntot]` coefficient row feeding every product input (P = a zero row for missing
            slots); product_scale: `[Ntot]` sign * N_l (divided by omega_n for the adjoint of the forward).
    """
    plan = so3_plan(l_max)
    norms = so3_degree_norms(l_max)
    omega = _half_weights(l_max) if adjoint else torch.ones(1, dtype=torch.float64)
    coeff_scale = plan.coeff_sign * norms * omega
    per_coeff = torch.cat([norms / omega, torch.zeros(1, dtype=torch.float64)])
    product_scale = plan.product_sign * per_coeff[plan.product_from_coeff]
    return (
        plan.coeff_from_product.to(device),
        coeff_scale.to(device=device, dtype=dtype),
        plan.product_from_coeff.to(device),
        product_scale.to(device=device, dtype=dtype),
    )


def _so3_analysis(x: torch.Tensor, l_max: int, weighted: bool = True, adjoint: bool = False) -> torch.Tensor:
    """c = sign N_l sum_j [w_j] d^l_mn(beta_j) X(beta_j, m, n) for `x` `[R, 2b, 2b, 2b]` (no autograd)."""
    R, b, L = x.shape[0], x.shape[-1] // 2, l_max
    plan = so3_plan(L)
    coeff_rows, coeff_scale, _, _ = _so3_gather(L, x.device, x.dtype, adjoint)
    table = so3_table(b, x.dtype, x.device)
    spectrum = torch.fft.rfft2(x).permute(1, 2, 3, 0)  # [beta, m bins, n bins, R]
    # one pass that moves the signals innermost (every (beta, m, n) becomes a run of 2R numbers) and applies
    # the quadrature weights
    X = torch.empty(spectrum.shape, dtype=spectrum.dtype, device=x.device)
    if weighted:
        torch.mul(spectrum, _quadrature("so3", b, x.device, x.dtype)[:, None, None, None], out=X)
    else:
        X.copy_(spectrum)
    X = torch.view_as_real(X)  # [beta, m bins, n bins, R, 2]
    # negative orders are read on the mirrored beta grid: d^l_{-m,n}(beta) = (-1)^(l-n) d^l_mn(pi - beta);
    # neg[j, a - 1] holds order m = -a at beta_{2b-1-j}
    neg = X[:, 2 * b - L + 1 :].flip(0, 1)
    products = X.new_empty(plan.block_start[-1] * 2 * R)
    # rows grow with k: row k's C and D (absent at t = k), row 0's D (absent at t = 0) and, at k = 0, B are
    # read before anything is written there, so one zero fill keeps every absent slot zero
    scratch = X.new_zeros(L, 2 * b, 4, R, 2)  # [t, beta, slot, R, re/im]
    for k in range(L):
        g = scratch[: k + 1]
        g[:, :, 0] = X[:, k, : k + 1].transpose(0, 1)  # A: (m, n) = (k, t)
        if k > 0:
            g[:, :, 1] = neg[:, k - 1, : k + 1].transpose(0, 1)  # B: (-k, t)
            g[:k, :, 2] = X[:, :k, k].transpose(0, 1)  # C: (t, k)
            g[1:k, :, 3] = neg[:, : k - 1, k].transpose(0, 1)  # D: (-t, k)
        s0, s1 = plan.block_start[k] * 2 * R, plan.block_start[k + 1] * 2 * R
        torch.bmm(
            table[k][:, : L - k, :],
            g.view(k + 1, 2 * b, 8 * R),
            out=products[s0:s1].view(k + 1, L - k, 8 * R),
        )
    c = products.view(-1, R, 2).index_select(0, coeff_rows) * coeff_scale[:, None, None]  # [P, R, 2]
    return torch.view_as_complex(c.transpose(0, 1).contiguous())  # [R, P]


def _so3_synthesis(c: torch.Tensor, b: int, adjoint: bool = False) -> torch.Tensor:
    """x(beta_j, alpha, gamma) = sum_mn e^{i(m alpha + n gamma)} sum_l N_l d^l_mn(beta_j) c^l_mn, c `[R, P]`.

    (No autograd.)
    """
    R, L = c.shape[0], so3_lmax(c)
    dtype = c.real.dtype
    plan = so3_plan(L)
    _, _, product_rows, product_scale = _so3_gather(L, c.device, dtype, adjoint)
    table = so3_table(b, dtype, c.device)
    cr = F.pad(torch.view_as_real(c).transpose(0, 1), (0, 0, 0, 0, 0, 1))  # [P+1, R, 2], a zero row
    g = (cr.index_select(0, product_rows) * product_scale[:, None, None]).view(-1)  # inputs `[Ntot, R, 2]`
    X = g.new_zeros(2 * b, 2 * b, b + 1, R, 2)  # [beta, m bins, n bins, R, re/im]
    neg = g.new_zeros(2 * b, L - 1, L, R, 2)  # neg[j, a - 1]: order m = -a at beta_{2b-1-j}
    scratch = g.new_empty(L, 2 * b, 4, R, 2)  # [t, beta, slot, R, re/im]
    for k in range(L):
        s0, s1 = plan.block_start[k] * 2 * R, plan.block_start[k + 1] * 2 * R
        y = scratch[: k + 1]
        torch.bmm(
            table[k][:, : L - k, :].transpose(1, 2),
            g[s0:s1].view(k + 1, L - k, 8 * R),
            out=y.view(k + 1, 2 * b, 8 * R),
        )
        X[:, k, : k + 1] = y[:, :, 0].transpose(0, 1)  # A: (k, t)
        if k > 0:
            neg[:, k - 1, : k + 1] = y[:, :, 1].transpose(0, 1)  # B: (-k, t)
            X[:, :k, k] = y[:k, :, 2].transpose(0, 1)  # C: (t, k)
            neg[:, : k - 1, k] = y[1:k, :, 3].transpose(0, 1)  # D: (-t, k)
    X[:, 2 * b - L + 1 :, :L] = neg.flip(0, 1)
    x = torch.fft.irfft2(torch.view_as_complex(X), s=(2 * b, 2 * b), dim=(1, 2), norm="forward")
    return x.permute(3, 0, 1, 2).contiguous()  # [R, beta, alpha, gamma]


class _SO3FFT(torch.autograd.Function):
    """c = A x. Its adjoint for real x and half-stored c is A^T g = w_j * B(g / omega_n) (B = synthesis)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, l_max: int) -> torch.Tensor:
        ctx.b = x.shape[-1] // 2
        return _so3_analysis(x, l_max)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        b = ctx.b
        w = _quadrature("so3", b, grad.device, grad.real.dtype)[:, None, None]
        return _SO3IFFT.apply(grad, b, True) * w, None


class _SO3IFFT(torch.autograd.Function):
    """x = B c. Its adjoint is B^T g = omega_n * A_unweighted(g)."""

    @staticmethod
    def forward(ctx, c: torch.Tensor, b: int, adjoint: bool = False) -> torch.Tensor:
        ctx.l_max, ctx.adjoint = so3_lmax(c), adjoint
        return _so3_synthesis(c, b, adjoint)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        if ctx.adjoint:  # the adjoint of (c -> B(c / omega)) is (g -> A_unweighted(g) / omega * omega)
            return _so3_analysis(grad, ctx.l_max, weighted=False), None, None
        return _so3_analysis(grad, ctx.l_max, weighted=False, adjoint=True), None, None


@tensor_cache(maxsize=64)
def _s2_device_plan(l_max: int, device: torch.device, dtype: torch.dtype):
    l_idx = torch.tensor([l for l in range(l_max) for _ in range(l + 1)], dtype=torch.int64)
    m_idx = torch.tensor([m for l in range(l_max) for m in range(l + 1)], dtype=torch.int64)
    flat_lm = (l_idx * l_max + m_idx).to(device)  # position of (l, m) in a padded [l, m] square
    norms = s2_degree_norms(l_max).to(device=device, dtype=dtype)
    return flat_lm, norms


def _empty_like_batch(x: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """The (empty) result of a transform of an empty batch `x`: zeros of ``shape`` in the other domain
    (complex for a real `x`, real for a complex one), still attached to `x`'s graph."""
    dtype = {
        torch.float32: torch.complex64,
        torch.float64: torch.complex128,
        torch.complex64: torch.float32,
        torch.complex128: torch.float64,
    }[x.dtype]
    anchor = x.sum().real * 0 if x.requires_grad else 0
    return torch.zeros(shape, dtype=dtype, device=x.device) + anchor


def so3_fft(x: torch.Tensor, l_max: int | None = None) -> torch.Tensor:
    """SO(3) Fourier transform of real signals.

    Args:
        x: real `[..., beta, alpha, gamma]`, every axis 2b (SOFT grid).
        l_max: exclusive degree limit, 1 <= l_max <= b (default b).

    Returns:
        complex `[..., so3_num_coeffs(l_max)]` in the packed SO(3) layout (n >= 0).
    """
    b = _grid_bandwidth(x, 3, "so3_fft")
    L = _check_lmax(l_max, b, "so3_fft")
    lead = x.shape[:-3]
    if x.numel() == 0:  # an empty batch: FFT back ends refuse zero-sized transforms
        return _empty_like_batch(x, (*lead, so3_num_coeffs(L)))
    c = _SO3FFT.apply(x.reshape(-1, 2 * b, 2 * b, 2 * b), L)
    return c.reshape(*lead, c.shape[-1])


def so3_ifft(coeffs: torch.Tensor, b: int) -> torch.Tensor:
    """Synthesis of real SO(3) signals from packed coefficients.

    Args:
        coeffs: complex `[..., so3_num_coeffs(L)]`, packed SO(3) layout.
        b: bandwidth of the output grid, b >= L (b > L zero-pads the spectrum).

    Returns:
        real `[..., 2b, 2b, 2b]` (beta, alpha, gamma).
    """
    L = _check_coeffs(coeffs, "so3_ifft", so3_lmax)
    b = _check_grid(b, L, "so3_ifft")
    lead = coeffs.shape[:-1]
    if coeffs.numel() == 0:
        return _empty_like_batch(coeffs, (*lead, 2 * b, 2 * b, 2 * b))
    x = _SO3IFFT.apply(coeffs.reshape(-1, coeffs.shape[-1]), b)
    return x.reshape(*lead, 2 * b, 2 * b, 2 * b)


def s2_fft(x: torch.Tensor, l_max: int | None = None) -> torch.Tensor:
    """Spherical harmonic transform of real signals.

    Args:
        x: real `[..., beta, alpha]`, both axes 2b (SOFT grid).
        l_max: exclusive degree limit, 1 <= l_max <= b (default b).

    Returns:
        complex `[..., s2_num_coeffs(l_max)]` in the packed S2 layout (m >= 0).
    """
    b = _grid_bandwidth(x, 2, "s2_fft")
    L = _check_lmax(l_max, b, "s2_fft")
    lead, dtype, device = x.shape[:-2], x.dtype, x.device
    R = math.prod(lead)
    if R == 0:
        return _empty_like_batch(x, (*lead, s2_num_coeffs(L)))
    flat_lm, norms = _s2_device_plan(L, device, dtype)
    table = s2_table(b, dtype, device)[:L, :, :L]  # [m, beta, l]

    X = torch.fft.rfft(x.reshape(R, 2 * b, 2 * b), dim=-1)[..., :L]  # [R, beta, m]
    X = X * _quadrature("s2", b, device, dtype)[:, None]
    G = torch.view_as_real(X.permute(2, 0, 1)).transpose(2, 3).reshape(L, R * 2, 2 * b)  # [m, (R, re/im), j]
    out = torch.bmm(G, table).view(L, R, 2, L)  # [m, R, re/im, l]
    out = out.permute(1, 3, 0, 2).reshape(R, L * L, 2)[:, flat_lm] * norms[:, None]  # [R, P, 2]
    c = torch.view_as_complex(out.contiguous())
    return c.reshape(*lead, c.shape[-1])


def s2_ifft(coeffs: torch.Tensor, b: int) -> torch.Tensor:
    """Synthesis of real S2 signals from packed coefficients.

    Args:
        coeffs: complex `[..., s2_num_coeffs(L)]`, packed S2 layout.
        b: bandwidth of the output grid, b >= L.

    Returns:
        real `[..., 2b, 2b]` (beta, alpha).
    """
    L = _check_coeffs(coeffs, "s2_ifft", s2_lmax)
    b = _check_grid(b, L, "s2_ifft")
    lead, device = coeffs.shape[:-1], coeffs.device
    dtype = coeffs.real.dtype
    R = math.prod(lead)
    if R == 0:
        return _empty_like_batch(coeffs, (*lead, 2 * b, 2 * b))
    flat_lm, norms = _s2_device_plan(L, device, dtype)
    table = s2_table(b, dtype, device)[:L, :, :L]  # [m, beta, l]

    c = torch.view_as_real(coeffs.reshape(R, -1)) * norms[:, None]  # [R, P, 2]
    square = torch.zeros(R, L * L, 2, dtype=dtype, device=device).index_copy(1, flat_lm, c)
    g = square.view(R, L, L, 2).permute(2, 0, 3, 1).reshape(L, R * 2, L)  # [m, (R, re/im), l]
    Y = torch.bmm(g, table.transpose(1, 2)).view(L, R, 2, 2 * b)  # [m, R, re/im, beta]
    Y = torch.view_as_complex(Y.permute(1, 3, 0, 2).contiguous())  # [R, beta, m]
    x = torch.fft.irfft(F.pad(Y, (0, b + 1 - L)), n=2 * b, dim=-1, norm="forward")
    return x.reshape(*lead, 2 * b, 2 * b)
