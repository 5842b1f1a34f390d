r"""SO(3) group correlation with a localised kernel, evaluated in the spectral domain.

What it computes (``SO3Conv``): for an input f of ``in_channels`` SO(3) signals on the SOFT grid of
bandwidth ``b_in`` and weights k on the kernel grid {H_s} (:class:`~sphnet.nn.kernel_grids.SO3KernelGrid`),

.. math::

    y_o(R) = \mathrm{bias}_o + \sum_i \sum_s \kappa\, k_{i o s}\, (P_{<L} f_i)(R H_s),
    \qquad \kappa = \mathrm{gain} / \sqrt{\mathrm{in\_channels} \cdot |\{H_s\}|},

with L = min(b_in, b_out) and P_{<L} the projection onto degrees l < L, sampled on the SOFT grid of
bandwidth ``b_grid_out`` (default ``b_out``; a larger value is spectral zero-padding). The layer is
equivariant: rotating the input by Q (f -> f(Q^{-1} .)) rotates the output the same way, exactly for
band-limited inputs, and exactly for any input when Q is a rotation about z by a multiple of the grid
step common to both grids (a roll along alpha).

Spectral form (conventions of :mod:`sphnet.harmonics`: f(g) = sum_l N_l sum_{m,n} c^l_{mn} D^l_{mn}(g),
D^l_{mn}(alpha, beta, gamma) = e^{i m alpha} d^l_{mn}(beta) e^{i n gamma}, D(g h) = D(g) D(h)): since
f(R H) = sum_l N_l sum_{m,p} [sum_n c^l_{mn} D^l_{pn}(H)] D^l_{mp}(R),

    y^l_{mp,o} = sum_{i,n} c^l_{mn,i} K^l_{pn,io},    K^l_{pn,io} = kappa sum_s k_{ios} D^l_{pn}(H_s),

and only p >= 0 is computed (the half layout of real signals). For the ring grid
H_{j,a,c} = Rz(alpha_a) Ry(beta_j) Rz(gamma_c - alpha_a),
D^l_{pn}(H) = d^l_{pn}(beta_j) e^{i (p - n) alpha_a} e^{i n gamma_c}, so the kernel spectrum factorises into a
Wigner-d table and a 2-D DFT of the weights, W_j[u, v] = sum_{a,c} k_{jac} e^{2 pi i (u a / n_alpha +
v c / n_gamma)}: K^l_{pn} = sum_j d^l_{pn}(beta_j) W_j[(p - n) mod n_alpha, n mod n_gamma]. With
M = lcm(n_alpha, n_gamma) and the input split by the residue r = n mod M, the layer evaluates

    G^l_{mp, ijr} = sum_{n = r mod M} d^l_{pn}(beta_j) c^l_{mn,i}                  (step A, per degree)
    y^l_{mp,o}    = sum_{ijr} G^l_{mp,ijr} W'_{ijro}[p mod n_alpha]                (step B, one matmul)
    W'_{ijro}[q]  = W_{j,io}[(q - r) mod n_alpha, r mod n_gamma]

Step B does not depend on l, so the rows (l, m, p) of all degrees of a chunk are stacked into one complex
matmul per residue q = p mod n_alpha, of inner size in_channels * n_beta * M. The full kernel spectrum
K^l [in, out, 2l+1, l+1] is never formed: its memory (12.8 GB for the paper model in s2cnn) is replaced by
G, in_channels * n_beta * M times the input spectrum, built chunk by chunk of degrees; with
``checkpoint=True`` G is recomputed in the backward pass instead of being stored.

Cost per sample (complex multiply-adds): step A sum_l (2l+1)^2 (l+1) * in * n_beta, step B
P(L) * in * n_beta * M * out, against sum_l (2l+1)^2 (l+1) * in * out for the dense product with a
materialised kernel; the ratio M P(L) / sum_l (2l+1)^2 (l+1) is about 5.3 / L for M = 8.

Tensor layouts: input `[batch, in_channels, beta, alpha, gamma]` (each 2 b_in); output
`[batch, out_channels, beta, alpha, gamma]` (each 2 b_grid_out); weight
`[in_channels, out_channels, n_beta, n_alpha, n_gamma]`; bias `[out_channels]`.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.utils.checkpoint import checkpoint as _checkpoint

from sphnet._cache import tensor_cache
from sphnet._checks import check_ints_at_least, check_positive_ints
from sphnet.errors import ConfigError, InputArrayError
from sphnet.harmonics import so3_num_coeffs, so3_offset, wigner_d_matrices
from sphnet.nn._arithmetic import so3_analysis, so3_synthesis
from sphnet.nn.kernel_grids import SO3KernelGrid

__all__ = ["SO3Conv"]

# Elements of G (per sample) handled by one chunk of degrees; bounds the transient memory of step B.
_CHUNK_ELEMENTS = 1 << 22


def add_bias_to_coefficients(coeffs: torch.Tensor, bias: torch.Tensor | None) -> torch.Tensor:
    """Add a constant per channel through the l = 0 coefficient: c^0_00 += bias / N_0, N_0 = 1/sqrt(8 pi^2).

    coeffs `[batch, channel, P]` complex (or real pairs `[batch, channel, P, 2]`), bias `[channel]`; the same
    as adding it on the synthesised grid, without another pass over the (much larger) grid.
    """
    if bias is None:
        return coeffs
    dc = bias * math.sqrt(8 * math.pi**2)
    if not coeffs.is_complex():  # pairs: the real part of c^0_00
        dc = coeffs[..., :1, :] + torch.stack([dc, torch.zeros_like(dc)], dim=-1).to(coeffs.dtype)[:, None]
        return torch.cat([dc, coeffs[..., 1:, :]], dim=-2)
    dc = coeffs[..., :1] + dc.to(coeffs.dtype)[:, None]
    return torch.cat([dc, coeffs[..., 1:]], dim=-1)


def check_input_dtype(owner: str, x: torch.Tensor, weight: torch.Tensor) -> None:
    """InputArrayError unless ``x`` has the layer's dtype (that of ``weight``), float32 or float64.

    The spectral layers compute in complex64 / complex128 with the layer's tables, so a float16 input, an
    integer one, or a float64 input to a float32 layer (and the reverse) cannot be evaluated.
    """
    if x.dtype != weight.dtype or x.dtype not in (torch.float32, torch.float64):
        raise InputArrayError(
            f"{owner}: expected a float32 or float64 input of the layer's dtype {weight.dtype} (move the "
            f"layer with .to(dtype) or cast the input), got {x.dtype}"
        )


def complex_dtype_of(dtype: torch.dtype) -> torch.dtype:
    """complex64 for float32, complex128 for float64."""
    if dtype == torch.float32:
        return torch.complex64
    if dtype == torch.float64:
        return torch.complex128
    raise TypeError(f"spherical convolutions need float32 or float64 inputs, got {dtype}")


@tensor_cache(maxsize=64)
def kernel_dft_table(
    n_alpha: int, n_gamma: int | None, dtype: torch.dtype, device: torch.device
) -> torch.Tensor:
    """cos and sin tables of the kernels' DFT, for :meth:`SO3Conv.kernel_dft_real` and S2Conv's.

    ``n_gamma`` None (S2 rings): `[2, n_alpha (a), n_alpha (q)]` of 2 pi q a / n_alpha. Otherwise
    `[2, n_alpha (a), n_gamma (c), n_alpha (q), M (r)]` of 2 pi (u a / n_alpha + v c / n_gamma) with the
    frequencies (u, v) = ((q - r) mod n_alpha, r mod n_gamma) of W', M = lcm(n_alpha, n_gamma).
    """
    a = torch.arange(n_alpha, dtype=torch.float64)
    if n_gamma is None:
        phase = 2 * math.pi * a[:, None] * a[None, :] / n_alpha
    else:
        period = math.lcm(n_alpha, n_gamma)
        q, r = torch.arange(n_alpha)[:, None], torch.arange(period)[None, :]
        u, v = ((q - r) % n_alpha).double(), (r % n_gamma).double()
        c = torch.arange(n_gamma, dtype=torch.float64)
        phase = 2 * math.pi * (a[:, None, None, None] * u / n_alpha + c[None, :, None, None] * v / n_gamma)
    return torch.stack([torch.cos(phase), torch.sin(phase)]).to(device=device, dtype=dtype)


@tensor_cache(maxsize=64)
def _degree_tables(
    L: int, betas: tuple[float, ...], n_alpha: int, period: int
) -> tuple[torch.Tensor, list[tuple[torch.Tensor, ...]]]:
    """Index and Wigner-d tables of the spectral product, per degree l < L (cached; CPU).

    Returns:
        sign: `[P(L)]` float64, (-1)^(m+n) in the flat half layout.
        per degree l: ``gather`` `[2l+1 (m), M (r), T (t)]` int64 into src = [c | sign conj(c) | 0] (length
        2P+1), column n = k - l with k = (r + l) mod M + t M; ``dtab`` `[n_beta, M, T, U, n_alpha]` float64
        = d^l_{p n}(beta_j) with p = u n_alpha + q (0 where p > l or k > 2l); ``perm_q``, ``perm_row``
        `[(2l+1)(l+1)]` int64: residue q = p mod n_alpha and row (m+l) U + p // n_alpha of each (m, p).
    """
    P = so3_num_coeffs(L)
    d_all = _wigner_d_all(L, torch.tensor(betas, dtype=torch.float64))
    signs, tables = [], []
    for l in range(L):
        off = so3_offset(l)
        m = torch.arange(-l, l + 1)
        t_len = -(-(2 * l + 1) // period)
        u_len = -(-(l + 1) // n_alpha)
        r = torch.arange(period)[:, None]
        t = torch.arange(t_len)[None, :]
        k = (r + l) % period + t * period  # [r, t]: column k = n + l
        valid = k <= 2 * l
        n = k - l
        mm = m[:, None, None]
        pos = off + (mm + l) * (l + 1) + n  # n >= 0: c^l_{mn}
        neg = P + off + (-mm + l) * (l + 1) - n  # n < 0: (-1)^(m+n) conj(c^l_{-m,-n})
        idx = torch.where(n >= 0, pos, neg)
        idx = torch.where(valid, idx, torch.full_like(idx, 2 * P))
        d = d_all[l]  # [j, p + l, k]
        p_pad = u_len * n_alpha
        tab = torch.zeros(len(betas), period, t_len, p_pad, dtype=torch.float64)
        vals = d[:, l:, :][:, :, k.clamp_max(2 * l)]  # [j, p, r, t]
        tab[..., : l + 1] = torch.where(valid, vals, 0.0).permute(0, 2, 3, 1)
        tab = tab.view(len(betas), period, t_len, u_len, n_alpha)
        mg, pg = torch.meshgrid(m, torch.arange(l + 1), indexing="ij")
        perm_q = (pg % n_alpha).reshape(-1)
        perm_row = ((mg + l) * u_len + pg // n_alpha).reshape(-1)
        signs.append((1.0 - 2.0 * ((mg + pg) % 2)).reshape(-1).to(torch.float64))
        tables.append((idx, tab, perm_q, perm_row))
    return (torch.cat(signs) if signs else torch.zeros(0, dtype=torch.float64), tables)


def _wigner_d_all(L: int, betas: torch.Tensor) -> list[torch.Tensor]:
    """d^l(beta_j) for l < L: list of float64 `[n_beta, 2l+1, 2l+1]` indexed [j, m+l, n+l]."""
    if L == 0:
        return []
    return [d.reshape(len(betas), 2 * l + 1, 2 * l + 1) for l, d in enumerate(wigner_d_matrices(L, betas))]


class SO3Conv(nn.Module):
    """SO(3) -> SO(3) group correlation with weights on a ring grid near the identity (see module doc).

    Args:
        in_channels, out_channels: channel counts.
        b_in: bandwidth of the input grid (2 b_in samples per axis).
        b_out: spectral bandwidth of the output (degrees l < min(b_in, b_out) are kept).
        kernel_grid: where the weights live.
        b_grid_out: bandwidth of the output grid (>= b_out; default b_out).
        bias: add a learnable bias per output channel.
        gain: kappa = gain / sqrt(in_channels * kernel_grid.size); weights start as N(0, 1), so in
            expectation over the weights the output's second moment is the input's (band-limited input),
            at any depth and bandwidth.
        checkpoint: recompute the per-chunk spectral product in the backward pass instead of storing it.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        b_in: int,
        b_out: int,
        kernel_grid: SO3KernelGrid,
        b_grid_out: int | None = None,
        *,
        bias: bool = True,
        gain: float = 1.0,
        checkpoint: bool = False,
    ) -> None:
        super().__init__()
        b_grid_out = b_out if b_grid_out is None else b_grid_out
        check_positive_ints(
            "SO3Conv",
            in_channels=in_channels,
            out_channels=out_channels,
            b_in=b_in,
            b_out=b_out,
        )
        check_ints_at_least("SO3Conv", b_out, b_grid_out=b_grid_out)
        if not isinstance(kernel_grid, SO3KernelGrid):
            raise ConfigError(
                f"SO3Conv: kernel_grid must be an SO3KernelGrid, got {type(kernel_grid).__name__}"
            )
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.b_in = b_in
        self.b_out = b_out
        self.b_grid_out = b_grid_out
        self.kernel_grid = kernel_grid
        self.checkpoint = checkpoint
        self.degrees = min(b_in, b_out)  # L: degrees l < L are kept
        self.scaling = gain / math.sqrt(in_channels * kernel_grid.size)
        self.weight = nn.Parameter(torch.randn(in_channels, out_channels, *kernel_grid.weight_shape))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        self._build_tables()

    # ------------------------------------------------------------------ tables
    def _build_tables(self) -> None:
        grid = self.kernel_grid
        n_alpha, n_gamma, n_beta = grid.n_alpha, grid.n_gamma, grid.n_beta
        self.period = period = math.lcm(n_alpha, n_gamma)  # M
        L = self.degrees
        self.num_coeffs = so3_num_coeffs(L)
        sign, degree_tables = _degree_tables(L, grid.betas, n_alpha, period)
        self.register_buffer("_sign", sign, persistent=False)
        inner = self.in_channels * n_beta * period  # K of step B

        # degree chunks: the rows (l, m, u) of step B stacked until the chunk holds _CHUNK_ELEMENTS of G
        chunks: list[tuple[int, int]] = []
        start, rows = 0, 0
        for l in range(L):
            r_len = (2 * l + 1) * (-(-(l + 1) // n_alpha))
            if rows > 0 and n_alpha * (rows + r_len) * inner > _CHUNK_ELEMENTS:
                chunks.append((start, l))
                start, rows = l, 0
            rows += r_len
        chunks.append((start, L))

        gather, dtab = [], []
        g_off = d_off = 0
        self._degree_meta: list[tuple[int, int, int, int, int]] = []
        self._chunks: list[tuple[int, int, int]] = []
        for k, (lo, hi) in enumerate(chunks):
            perms, rows = [], 0
            for l in range(lo, hi):
                idx, tab, perm_q, perm_row = degree_tables[l]
                t_len, u_len = idx.shape[-1], tab.shape[3]
                r_len = (2 * l + 1) * u_len
                gather.append(idx.reshape(-1))
                dtab.append(tab.reshape(-1))
                self._degree_meta.append((g_off, d_off, t_len, u_len, r_len))
                g_off += idx.numel()
                d_off += tab.numel()
                perms.append((perm_q, perm_row + rows))
                rows += r_len
            # output position of (l, m, p) in the [q, rows] result of step B, flattened
            flat = torch.cat([q * rows + row for q, row in perms])
            self.register_buffer(f"_perm{k}", flat, persistent=False)
            self._chunks.append((lo, hi, rows))
        self.register_buffer("_gather", torch.cat(gather), persistent=False)
        self.register_buffer("_dtab", torch.cat(dtab), persistent=False)
        # W'[q, r] = W[(q - r) mod n_alpha, r mod n_gamma]
        q = torch.arange(n_alpha)[:, None]
        r = torch.arange(period)[None, :]
        self.register_buffer("_w_u", (q - r) % n_alpha, persistent=False)
        self.register_buffer("_w_v", (r % n_gamma).expand(n_alpha, period).clone(), persistent=False)

    # ------------------------------------------------------------------ kernel
    def kernel_dft(self) -> torch.Tensor:
        """W'_{q, (i, j, r), o}, the weights' DFT arranged for step B: `[n_alpha, in n_beta M, out]`."""
        grid = self.kernel_grid
        k = self.weight * self.scaling  # [i, o, j, a, c]
        w = torch.fft.ifft2(k.to(complex_dtype_of(k.dtype)), dim=(-2, -1)) * (grid.n_alpha * grid.n_gamma)
        w = w[:, :, :, self._w_u, self._w_v]  # [i, o, j, q, r]
        return w.permute(3, 0, 2, 4, 1).reshape(grid.n_alpha, -1, self.out_channels)

    def kernel_dft_real(self) -> torch.Tensor:
        """:meth:`kernel_dft` as real pairs (by cos/sin tables): `[2, n_alpha, in n_beta M, out]`."""
        grid = self.kernel_grid
        table = kernel_dft_table(grid.n_alpha, grid.n_gamma, self.weight.dtype, self.weight.device)
        w = torch.einsum("iojac,zacqr->zqijro", self.weight * self.scaling, table)
        return w.reshape(2, grid.n_alpha, -1, self.out_channels)

    def _perm_size(self, chunk: int) -> int:
        """Number of coefficients (l, m, p) of degree chunk ``chunk``: sum over its l of (2l+1)(l+1)."""
        return int(getattr(self, f"_perm{chunk}").numel())

    def _chunk_product(self, src: torch.Tensor, w: torch.Tensor, chunk: int) -> torch.Tensor:
        """Spectral product of one chunk of degrees: src `[batch, in, 2P+1]` -> `[batch, out, P_chunk]`."""
        start, end, rows = self._chunks[chunk]
        batch = src.shape[0]
        n_alpha = self.kernel_grid.n_alpha
        if batch == 0:  # views with -1 are ambiguous on empty tensors
            return src.new_zeros(0, self.out_channels, self._perm_size(chunk)) + 0 * (w.sum() + src.sum())
        dtab = self._dtab.to(src.real.dtype)
        n_beta, period = self.kernel_grid.n_beta, self.period
        # Without autograd each degree writes its rows of G straight into one buffer (one copy); with
        # autograd a cat is cheaper, since every in-place slice write would clone G's gradient in backward.
        in_place = not (torch.is_grad_enabled() and (src.requires_grad or w.requires_grad))
        inner = self.in_channels * n_beta * period
        g = src.new_empty(n_alpha, batch, rows, inner) if in_place else None
        pieces, row = [], 0
        # one gather for the chunk (one index_add in backward), split per degree (a cat in backward)
        g_lo = self._degree_meta[start][0]
        g_hi = self._degree_meta[end - 1][0] + (2 * end - 1) * period * self._degree_meta[end - 1][2]
        sizes = [(2 * l + 1) * period * self._degree_meta[l][2] for l in range(start, end)]
        gathered = src.index_select(-1, self._gather[g_lo:g_hi]).split(sizes, dim=-1)
        for l in range(start, end):
            _, d_off, t_len, u_len, r_len = self._degree_meta[l]
            c = gathered[l - start].unflatten(-1, (2 * l + 1, period, t_len))  # [b, i, m, r, t]
            tab = dtab[d_off : d_off + n_beta * period * t_len * u_len * n_alpha]
            tab = tab.view(n_beta, period, t_len, u_len, n_alpha).to(src.dtype)
            part = torch.einsum("bimrt,jrtuq->qbmuijr", c, tab)  # step A: [q, b, m, u, i, j, r]
            if g is not None:
                rows_l = g[:, :, row : row + r_len]
                rows_l.view(n_alpha, batch, 2 * l + 1, u_len, -1, n_beta, period).copy_(part)
            else:
                pieces.append(part.reshape(n_alpha, batch, r_len, inner))
            row += r_len
        if g is None:
            g = pieces[0] if len(pieces) == 1 else torch.cat(pieces, dim=2)  # [q, b, rows, K]
        y = torch.bmm(g.view(n_alpha, batch * rows, -1), w)  # step B: [q, b * rows, out]
        y = y.view(n_alpha, batch, rows, -1).permute(1, 3, 0, 2).reshape(batch, -1, n_alpha * rows)
        return y.index_select(-1, getattr(self, f"_perm{chunk}"))  # [b, out, (l, m, p)]

    def _chunk_product_real(self, src: torch.Tensor, w: torch.Tensor, chunk: int) -> torch.Tensor:
        """:meth:`_chunk_product` on pairs: src `[2, batch, in, 2P+1]`, w `[2, n_alpha, K, out]` ->
        `[batch, out, P_chunk, 2]`; the complex product of step B is one real matmul
        [g_re | g_im] [[w_re, w_im], [-w_im, w_re]]."""
        start, end, rows = self._chunks[chunk]
        batch = src.shape[1]
        n_alpha, n_beta, period = self.kernel_grid.n_alpha, self.kernel_grid.n_beta, self.period
        if batch == 0:  # views with -1 are ambiguous on empty tensors
            return src.new_zeros(0, self.out_channels, self._perm_size(chunk), 2) + 0 * (w.sum() + src.sum())
        dtab = self._dtab.to(src.dtype)
        g_lo = self._degree_meta[start][0]
        g_hi = self._degree_meta[end - 1][0] + (2 * end - 1) * period * self._degree_meta[end - 1][2]
        sizes = [(2 * l + 1) * period * self._degree_meta[l][2] for l in range(start, end)]
        gathered = src.index_select(-1, self._gather[g_lo:g_hi]).split(sizes, dim=-1)
        pieces = []
        for l in range(start, end):
            _, d_off, t_len, u_len, r_len = self._degree_meta[l]
            c = gathered[l - start].unflatten(-1, (2 * l + 1, period, t_len))  # [z, b, i, m, r, t]
            tab = dtab[d_off : d_off + n_beta * period * t_len * u_len * n_alpha]
            part = torch.einsum("zbimrt,jrtuq->zqbmuijr", c, tab.view(n_beta, period, t_len, u_len, n_alpha))
            pieces.append(part.reshape(2, n_alpha, batch, r_len, -1))
        g = torch.cat(pieces, dim=3).reshape(2, n_alpha, batch * rows, -1)  # [z, q, b * rows, K]
        rhs = torch.cat([torch.cat([w[0], w[1]], dim=-1), torch.cat([-w[1], w[0]], dim=-1)], dim=1)
        y = torch.bmm(torch.cat([g[0], g[1]], dim=-1), rhs)  # [q, b * rows, (re/im, out)]
        y = y.view(n_alpha, batch, rows, 2, -1).permute(3, 1, 4, 0, 2).reshape(2, batch, -1, n_alpha * rows)
        return y.index_select(-1, getattr(self, f"_perm{chunk}")).permute(1, 2, 3, 0)

    def spectral_forward(self, coeffs: torch.Tensor) -> torch.Tensor:
        """The correlation on coefficients: `[batch, in, P(L)]` complex -> `[batch, out, P(L)]` (no bias).

        Real pairs `[batch, in, P(L), 2]` give pairs `[batch, out, P(L), 2]`: the same products in real
        arithmetic (:mod:`sphnet.nn._arithmetic`).
        """
        shape = [self.in_channels, self.num_coeffs] + ([] if coeffs.is_complex() else [2])
        if list(coeffs.shape[1:]) != shape:
            raise InputArrayError(
                f"SO3Conv.spectral_forward: expected coefficients [batch, {', '.join(map(str, shape))}], "
                f"got {list(coeffs.shape)}"
            )
        if not coeffs.is_complex():
            re, im = coeffs.unbind(-1)
            sign, zero = self._sign.to(re.dtype), re.new_zeros(*re.shape[:-1], 1)
            src = torch.stack([torch.cat([re, re * sign, zero], -1), torch.cat([im, -im * sign, zero], -1)])
            w = self.kernel_dft_real()
            outs = [self._chunk_product_real(src, w, k) for k in range(len(self._chunks))]
            return outs[0] if len(outs) == 1 else torch.cat(outs, dim=-2)
        sign = self._sign.to(coeffs.real.dtype)
        zero = coeffs.new_zeros(*coeffs.shape[:-1], 1)
        src = torch.cat([coeffs, coeffs.conj() * sign, zero], dim=-1)  # [b, i, 2P + 1]
        w = self.kernel_dft()
        use_ckpt = self.checkpoint and torch.is_grad_enabled() and (src.requires_grad or w.requires_grad)
        outs = []
        for k in range(len(self._chunks)):
            if use_ckpt:
                outs.append(_checkpoint(self._chunk_product, src, w, k, use_reentrant=False))
            else:
                outs.append(self._chunk_product(src, w, k))
        return outs[0] if len(outs) == 1 else torch.cat(outs, dim=-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x `[batch, in, 2b_in, 2b_in, 2b_in]` -> `[batch, out, 2b_grid_out, 2b_grid_out, 2b_grid_out]`."""
        side = 2 * self.b_in
        if x.ndim != 5 or x.shape[1] != self.in_channels or tuple(x.shape[2:]) != (side, side, side):
            raise InputArrayError(
                f"SO3Conv: expected input [batch, {self.in_channels}, {side}, {side}, {side}], "
                f"got {list(x.shape)}"
            )
        check_input_dtype("SO3Conv", x, self.weight)
        return self.forward_coefficients(so3_analysis(x, l_max=self.degrees))

    def forward_coefficients(self, coeffs: torch.Tensor) -> torch.Tensor:
        """The layer from input coefficients `[batch, in, P(L)]` (complex, or real pairs `[..., P(L), 2]`)
        to the output grid, bias included.

        Lets a caller that already holds the spectrum (a concatenation of a skip connection with an unpooled
        signal, whose spectrum is a zero-padded one) skip the grid round trip.
        """
        coeffs = add_bias_to_coefficients(self.spectral_forward(coeffs), self.bias)
        return so3_synthesis(coeffs, self.b_grid_out)

    # ------------------------------------------------------------------ bookkeeping
    def operation_counts(self, batch: int = 1) -> dict[str, int]:
        """Complex multiply-adds of the spectral product as executed (including padding), per formula.

        ``step_a``: sum_l (2l+1) * M * T_l * U_l * n_alpha * in * n_beta (complex x real-valued d);
        ``step_b``: n_alpha * rows * in * n_beta * M * out, rows = sum_l (2l+1) U_l,
        U_l = ceil((l+1)/n_alpha).
        """
        grid = self.kernel_grid
        step_a = step_b = 0
        inner = self.in_channels * grid.n_beta * self.period
        for l in range(self.degrees):
            _, _, t_len, u_len, r_len = self._degree_meta[l]
            step_a += (
                (2 * l + 1) * self.period * t_len * u_len * grid.n_alpha * self.in_channels * grid.n_beta
            )
            step_b += grid.n_alpha * r_len * inner * self.out_channels
        return {"step_a": batch * step_a, "step_b": batch * step_b}

    def extra_repr(self) -> str:
        g = self.kernel_grid
        return (
            f"{self.in_channels}, {self.out_channels}, b_in={self.b_in}, b_out={self.b_out}, "
            f"b_grid_out={self.b_grid_out}, rings={tuple(round(b, 4) for b in g.betas)}, "
            f"n_alpha={g.n_alpha}, n_gamma={g.n_gamma}, bias={self.bias is not None}"
        )
