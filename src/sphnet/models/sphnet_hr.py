r"""High-resolution SphNet: S2 stages at the scan's own bandwidth around a small SO(3) core, and a point head.

The grid caps what a per-cell network can reach per point: at bandwidth 32 only 0.5-2.8 % of a 64-beam
scan's points win a cell, and giving every cell its true label still scores about 60 % mIoU per point. This
model keeps the input at a high bandwidth B (100-128 for 64-beam sensors, (2B)^2 cells), where only cheap
S2 -> S2 layers run, and does the rotation-equivariant SO(3) work at a low bandwidth:

    input [C_in, 2B, 2B]
      -> stem: S2 layers at B (S2GridConv or S2ZonalConv, each -> BatchNorm -> PReLU)       -> s [C_s, 2B, 2B]
      -> context (optional): residual dilated grid layers at B, s + PReLU(BN(conv_d(s)))   -> s [C_s, 2B, 2B]
      -> levels (optional): a residual grid U-Net below B, s + up(U(s)): 2 x 2 mean -> two grid layers at
         B/2 -> ... at B/2^L, back up by 2 x 2 repetition, joined with each finer level by one grid layer,
         one more to C_s at B/2                                                            -> s [C_s, 2B, 2B]
      -> core: a SphNet (S2Conv B -> b_1, SO(3) U-Net at b_1 > ... > b_N, spectral zero-padding of its
         last layer back to B: exact spectral pooling and unpooling)                       -> c [C_c, 2B, 2B]
      -> decoder: concat(c, s) -> S2 layers at B                                           -> d [C_d, 2B, 2B]
      -> cell logits: 1 x 1 -> [K, 2B, 2B];  point logits: :class:`sphnet.nn.PointHead` (d, input, points)

``forward(x)`` returns cell logits; ``forward(x, points)`` with :class:`sphnet.nn.PointQueries` returns
(cell logits, point logits `[M, K]`). The core is exactly SO(3)-equivariant up to its pointwise
nonlinearities, as SphNet; zonal stem/decoder layers commute with every rotation, grid layers with z-rotations
by whole grid steps only (their equivariance error is measured in benchmarks/highres.py). Every layer, the
head included, is exactly equivariant to rolls of the columns (with levels, to rolls by multiples of 2^L
columns, whole steps of the coarsest level).

The context layers widen what a cell at B sees without leaving B (Yu & Koltun, ICLR 2016): the stem and the
decoder alone span 9 x 9 cells (13 deg at B = 128), less than a standing person at 8 m, while the core
works at b_1 = 16, where a person is smaller than a cell. Dilations (2, 4, 8) add 28 cells.

The levels fill the same gap with features rather than sparse taps (Ronneberger et al., "U-Net", MICCAI
2015): each level halves both grid axes, so it sees twice as far at a quarter of the cost per layer. The
2 x 2 mean is exact on the SOFT grid: rows 2j and 2j + 1 at B are centred, on average, on row j of the
grid at B/2 (beta_j = pi (2j + 1) / (4B)), and columns 2k, 2k + 1 make column k.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import nn

from sphnet._checks import check_positive_ints
from sphnet.errors import ConfigError, InputArrayError
from sphnet.models._registry import register_model
from sphnet.models.sphnet import SphNet, SphNetConfig
from sphnet.nn import PointHead, PointQueries, S2GridConv, S2ZonalConv
from sphnet.projection import InputSpec

__all__ = ["HighResConfig", "HighResSphNet", "sphnet_hr64", "sphnet_hr128", "sphnet_hr_tiny"]

S2Layer = Literal["grid", "zonal"]


@dataclass(frozen=True)
class HighResConfig:
    """Hyper-parameters of :class:`HighResSphNet` (defaults: the ``sphnet_hr128`` preset)."""

    input_bandwidth: int = 128  # B: the input and output grid is 2B x 2B
    in_channels: int = 2
    num_classes: int = 6
    s2_layer: S2Layer = "grid"  # stem and decoder layers: local grid filters or zonal convolutions
    kernel_size: int = 3  # grid layers: k x k cells
    rings: int = 3  # zonal layers: hat rings one grid row apart
    stem: tuple[int, ...] = (16, 16)  # widths of the stem's S2 layers at B
    context: tuple[int, ...] = ()  # dilations of residual grid layers of width stem[-1] after the stem
    levels: tuple[int, ...] = ()  # widths of a grid U-Net's levels at B/2, B/4, ... (two layers each)
    # the SO(3) core (a SphNet): [e_1..e_N, d_1..d_{N-1}, out] widths, [be_1..be_N, bd_1..bd_N] bandwidths
    core_features: tuple[int, ...] = (24, 32, 48, 32, 24, 24)
    core_bandwidths: tuple[int, ...] = (16, 12, 8, 8, 12, 16)
    core_s2_kernel_beta: float = math.pi / 16
    core_encoder_betas: tuple[float, ...] = (math.pi / 8, math.pi / 4, math.pi / 2)
    core_decoder_betas: tuple[float, ...] = (math.pi / 2, math.pi / 4, math.pi / 8)
    core_n_alpha: int = 8
    core_n_gamma: int = 8
    core_dropout: float = 0.05
    decoder: tuple[int, ...] = (24, 16)  # widths of the decoder's S2 layers at B
    point_head: int = 32  # hidden width of the point head; 0: no point head

    def __post_init__(self) -> None:
        for name in (
            "stem",
            "context",
            "levels",
            "core_features",
            "core_bandwidths",
            "core_encoder_betas",
            "core_decoder_betas",
            "decoder",
        ):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        check_positive_ints(
            "HighResConfig",
            input_bandwidth=self.input_bandwidth,
            in_channels=self.in_channels,
            kernel_size=self.kernel_size,
            rings=self.rings,
        )
        if self.num_classes < 2:
            raise ConfigError(f"HighResConfig: num_classes must be >= 2, got {self.num_classes}")
        if self.s2_layer not in ("grid", "zonal"):
            raise ConfigError(f"HighResConfig: s2_layer must be 'grid' or 'zonal', got {self.s2_layer!r}")
        for name in ("stem", "decoder"):
            if not getattr(self, name):
                raise ConfigError(f"HighResConfig: {name} needs at least one layer width")
            check_positive_ints(
                "HighResConfig", **{f"{name}[{i}]": w for i, w in enumerate(getattr(self, name))}
            )
        check_positive_ints("HighResConfig", **{f"context[{i}]": d for i, d in enumerate(self.context)})
        check_positive_ints("HighResConfig", **{f"levels[{i}]": w for i, w in enumerate(self.levels)})
        for name in ("context", "levels"):
            if getattr(self, name) and self.s2_layer != "grid":
                raise ConfigError(
                    f"HighResConfig: {name} layers are grid layers; they need s2_layer 'grid', "
                    f"got {self.s2_layer!r}"
                )
        if self.input_bandwidth % 2 ** len(self.levels):
            raise ConfigError(
                f"HighResConfig: {len(self.levels)} levels halve the input bandwidth {self.input_bandwidth} "
                f"{len(self.levels)} times; it must be divisible by {2 ** len(self.levels)}"
            )
        if max(self.core_bandwidths) > self.input_bandwidth:
            raise ConfigError(
                f"HighResConfig: the core bandwidths {list(self.core_bandwidths)} must not exceed the input "
                f"bandwidth {self.input_bandwidth}"
            )
        if self.point_head < 0:
            raise ConfigError(f"HighResConfig: point_head must be >= 0 (0: none), got {self.point_head}")

    @property
    def grid_bandwidths(self) -> tuple[int, ...]:
        """Every bandwidth the network samples a grid at (a z-roll common to all of them is exact)."""
        levels = (self.input_bandwidth >> i for i in range(1, len(self.levels) + 1))
        return tuple(dict.fromkeys((self.input_bandwidth, *levels, *self.core_bandwidths)))

    def core_config(self) -> SphNetConfig:
        """The SphNet of the core: from the stem's width at B to ``core_features[-1]`` at B."""
        return SphNetConfig(
            features=(self.stem[-1], *self.core_features),
            bandwidths=(self.input_bandwidth, *self.core_bandwidths, self.input_bandwidth),
            s2_kernel_beta=self.core_s2_kernel_beta,
            encoder_kernel_betas=self.core_encoder_betas,
            decoder_kernel_betas=self.core_decoder_betas,
            n_alpha=self.core_n_alpha,
            n_gamma=self.core_n_gamma,
            dropout=self.core_dropout,
            dropout_levels=min(len(self.core_encoder_betas), 2),
        )


class HighResSphNet(nn.Module):
    """S2 stem and decoder at the input bandwidth around an SO(3) core, with an optional point head.

    Args:
        config: hyper-parameters; :class:`HighResConfig` defaults are the ``sphnet_hr128`` preset.
    """

    def __init__(self, config: HighResConfig | None = None) -> None:
        super().__init__()
        cfg = HighResConfig() if config is None else config
        self.config = cfg
        widths = (cfg.in_channels, *cfg.stem)
        self.stem = nn.Sequential(*(self._block(a, b) for a, b in itertools.pairwise(widths)))
        width = cfg.stem[-1]
        self.context = nn.ModuleList(self._block(width, width, dilation=d) for d in cfg.context)
        coarser = (width, *cfg.levels)
        self.down = nn.ModuleList(
            nn.Sequential(nn.AvgPool2d(2), self._block(a, b), self._block(b, b))
            for a, b in itertools.pairwise(coarser)
        )
        # up[i]: level i + 1 (0 = B/2) upsampled, concatenated with level i -> width levels[i]
        self.up = nn.ModuleList(self._block(a + b, a) for a, b in itertools.pairwise(cfg.levels))
        self.levels_out = self._block(cfg.levels[0], width) if cfg.levels else None
        if self.levels_out is not None:  # zero gamma: the branch starts at 0, the model as without levels
            nn.init.zeros_(self.levels_out[1].weight)
        self.core = SphNet(cfg.core_config())
        self.core_norm = nn.Sequential(nn.BatchNorm2d(cfg.core_features[-1]), nn.PReLU())
        widths = (cfg.core_features[-1] + cfg.stem[-1], *cfg.decoder)
        self.decoder = nn.Sequential(*(self._block(a, b) for a, b in itertools.pairwise(widths)))
        self.classifier = nn.Conv2d(cfg.decoder[-1], cfg.num_classes, 1)
        self.point_head = (
            PointHead(cfg.decoder[-1], cfg.in_channels, cfg.num_classes, cfg.point_head)
            if cfg.point_head
            else None
        )

    def _block(self, c_in: int, c_out: int, dilation: int = 1) -> nn.Sequential:
        cfg = self.config
        if cfg.s2_layer == "grid":
            conv: nn.Module = S2GridConv(c_in, c_out, cfg.kernel_size, bias=False, dilation=dilation)
        else:
            conv = S2ZonalConv(c_in, c_out, cfg.input_bandwidth, cfg.rings, bias=False)
        return nn.Sequential(conv, nn.BatchNorm2d(c_out), nn.PReLU())

    @property
    def input_spec(self) -> InputSpec:
        """The sphere at the input bandwidth; point queries when the model has a point head."""
        cfg = self.config
        return InputSpec(
            "sphere", cfg.in_channels, bandwidth=cfg.input_bandwidth, point_head=self.point_head is not None
        )

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """x `[batch, C_in, 2B, 2B]` -> decoder features `[batch, C_d, 2B, 2B]`."""
        cfg = self.config
        side = 2 * cfg.input_bandwidth
        if x.ndim != 4 or x.shape[1] != cfg.in_channels or tuple(x.shape[2:]) != (side, side):
            raise InputArrayError(
                f"HighResSphNet: expected input [batch, {cfg.in_channels}, {side}, {side}], "
                f"got {list(x.shape)}"
            )
        s = self.stem(x)
        for layer in self.context:
            s = s + layer(s)
        if self.levels_out is not None:
            s = s + _upsample(self.levels_out(self._levels(s)))
        c = self.core_norm(self.core(s))
        return self.decoder(torch.cat([c, s], dim=1))

    def _levels(self, s: torch.Tensor) -> torch.Tensor:
        """The grid U-Net below B: s `[batch, C_s, 2B, 2B]` -> `[batch, levels[0], B, B]` (at B/2)."""
        skips = []
        for level in self.down:
            s = level(s)
            skips.append(s)
        u = skips.pop()
        for block in reversed(self.up):
            u = block(torch.cat([_upsample(u), skips.pop()], dim=1))
        return u

    def forward(
        self, x: torch.Tensor, points: PointQueries | None = None
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Cell logits `[batch, K, 2B, 2B]`; with ``points`` also their logits `[M, K]` (needs a head)."""
        d = self.features(x)
        logits = self.classifier(d)
        if points is None:
            return logits
        if self.point_head is None:
            raise ConfigError("HighResSphNet: this model has no point head (point_head = 0)")
        return logits, self.point_head(d, x, points)

    def extra_repr(self) -> str:
        cfg = self.config
        return (
            f"B={cfg.input_bandwidth}, s2_layer={cfg.s2_layer}, stem={list(cfg.stem)}, "
            f"context={list(cfg.context)}, levels={list(cfg.levels)}, decoder={list(cfg.decoder)}"
        )


def _upsample(x: torch.Tensor) -> torch.Tensor:
    """`[..., 2b, 2b]` -> `[..., 4b, 4b]`: every cell repeated over the 2 x 2 cells it covers at 2b."""
    return x.repeat_interleave(2, dim=-2).repeat_interleave(2, dim=-1)


def _build(
    base: HighResConfig, num_classes: int, in_channels: int, overrides: dict[str, Any]
) -> HighResSphNet:
    known = {f.name for f in dataclasses.fields(HighResConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ConfigError(f"HighResConfig: unknown keys {unknown} (valid: {', '.join(sorted(known))})")
    return HighResSphNet(
        dataclasses.replace(base, num_classes=num_classes, in_channels=in_channels, **overrides)
    )


@register_model(input_kind="sphere")
def sphnet_hr128(num_classes: int = 6, in_channels: int = 2, **overrides: Any) -> HighResSphNet:
    """Input bandwidth 128 (256 x 256 cells) for 64-beam sensors: grid stem 2 -> 16 -> 16, SO(3) core at
    bandwidths 16 / 12 / 8 (widths 24 / 32 / 48), grid decoder 40 -> 24 -> 16, point head of width 32."""
    return _build(HighResConfig(), num_classes, in_channels, overrides)


@register_model(input_kind="sphere")
def sphnet_hr64(num_classes: int = 6, in_channels: int = 2, **overrides: Any) -> HighResSphNet:
    """Input bandwidth 64 (128 x 128 cells), otherwise as ``sphnet_hr128``: for 16-32-beam sensors."""
    return _build(HighResConfig(input_bandwidth=64), num_classes, in_channels, overrides)


_TINY = HighResConfig(
    input_bandwidth=8,
    stem=(4,),
    core_features=(4, 6, 4, 4),
    core_bandwidths=(6, 4, 4, 6),
    core_encoder_betas=(math.pi / 4, math.pi / 2),
    core_decoder_betas=(math.pi / 2, math.pi / 4),
    core_s2_kernel_beta=math.pi / 8,
    core_n_alpha=4,
    core_n_gamma=4,
    decoder=(4,),
    point_head=8,
)


@register_model(input_kind="sphere")
def sphnet_hr_tiny(num_classes: int = 6, in_channels: int = 2, **overrides: Any) -> HighResSphNet:
    """Input bandwidth 8, one stem and one decoder layer of width 4, a 2-level core (tests)."""
    return _build(_TINY, num_classes, in_channels, overrides)
