r"""SphNet: an S2 -> SO(3) U-Net of spherical correlations for per-cell segmentation of spherical scans.

Layout of a network with N levels (``features`` has 2N + 1 entries, ``bandwidths`` 2N + 2):

    features   = [C_in, e_1, ..., e_N, d_1, ..., d_{N-1}, num_classes]
    bandwidths = [b_input, be_1, ..., be_N, bd_1, ..., bd_N, b_output]

- encoder level 1: S2Conv(C_in -> e_1, b_input -> be_1), BN, PReLU, SO3Conv(e_1 -> e_1), BN, PReLU;
  level k >= 2: resample be_{k-1} -> be_k (SO3Resample: exact degree truncation), SO3Conv(e_{k-1} -> e_k), BN,
  PReLU, SO3Conv(e_k -> e_k), BN, PReLU; Dropout3d in the last ``dropout_levels`` levels.

With ``fuse_resampling`` (default) the same function is computed with fewer transforms: pooling followed by
a conv is the conv reading degrees l < be_k straight from the finer grid (SO3Conv(b_in=be_{k-1},
b_out=be_k)); unpooling + skip concatenation is a concatenation of spectra (the unpooled one zero-padded,
``sphnet.harmonics.so3_resize``); the last synthesis + gamma-mean is an S2 synthesis of the n = 0
coefficients. ``fuse_resampling=False`` builds explicit SO3Resample modules (same parameters and state dict).
- decoder block k: its input is e_N (k = 1) or cat([encoder output at bandwidth bd_k, SO3Resample(d_{k-1})])
  (skip first, as in S2AE; the skip exists at every bandwidth that encoder and decoder share, and is
  absent where no encoder level has bd_k); SO3Conv(-> e_{N+1-k}), BN, PReLU, SO3Conv(-> d_k), BN, PReLU. The
  last convolution (-> num_classes) has no BN/PReLU and synthesises its spectrum (l < bd_N) on the grid of
  b_output (spectral zero-padding), then :func:`~sphnet.nn.integrate_gamma` gives logits on S2.

Blocks are Conv -> BatchNorm3d -> PReLU (one shared slope, as in S2AE). BatchNorm statistics are uniform over
the grid cells (the SOFT grid oversamples the poles). Nonlinearities act on grid samples, so the network is
exactly equivariant only for rotations about z by a multiple of the grid step common to all bandwidths
(an alpha roll); for other rotations the error is measured (benchmarks/model.py), not zero.

Input `[batch, C_in, 2 b_input, 2 b_input]`: by default 2 channels from ``sphnet.projection``, the normalised
range (0 in empty cells; the normalisation constants travel with the checkpoint's projection) and the
occupancy (1/0). Output logits `[batch, num_classes, 2 b_output, 2 b_output]`.

Presets (``sphnet.models.create_model(name, **overrides)``): ``sphnet_paper`` (S2AE's live model, 2 input
channels, 8 x 8 distinct kernel rotations), ``sphnet_small`` (a CPU-trainable version, under 1/20 of the
paper's operations) and ``sphnet_tiny`` (for tests). Their former names ``paper``, ``small`` and ``tiny`` are
deprecated aliases (:mod:`sphnet.models._registry`).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import warnings
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from sphnet._checks import check_positive_ints, check_probability
from sphnet.errors import ConfigError, InputArrayError
from sphnet.harmonics import so3_resize
from sphnet.models._registry import register_model
from sphnet.nn import (
    GammaReduction,
    S2Conv,
    SO3Conv,
    SO3KernelGrid,
    SO3Resample,
    integrate_gamma,
    integrate_gamma_coefficients,
    s2_near_identity_grid,
    so3_near_identity_grid,
)
from sphnet.nn._arithmetic import so3_analysis
from sphnet.projection import InputSpec

__all__ = ["SphNet", "SphNetConfig", "sphnet_paper", "sphnet_small", "sphnet_tiny"]


@dataclass(frozen=True)
class SphNetConfig:
    """Hyper-parameters of :class:`SphNet` (defaults = the ``sphnet_paper`` preset with 6 classes)."""

    # [C_in, e_1..e_N, d_1..d_{N-1}, num_classes]: channel widths (S2AE live model, 2 input channels)
    features: tuple[int, ...] = (2, 40, 50, 120, 200, 120, 50, 40, 6)
    # [b_input, be_1..be_N, bd_1..bd_N, b_output]; S2AE's dead bottleneck entry (8) is dropped
    bandwidths: tuple[int, ...] = (50, 40, 30, 20, 10, 10, 20, 30, 40, 50)
    # ring angle of the S2 kernel of the first layer (radians)
    s2_kernel_beta: float = math.pi / 16
    # ring angle of the SO(3) kernels of encoder levels 1..N (kernel support grows as the bandwidth falls)
    encoder_kernel_betas: tuple[float, ...] = (math.pi / 16, math.pi / 8, math.pi / 4, math.pi / 2)
    # ring angle of the SO(3) kernels of decoder blocks 1..N
    decoder_kernel_betas: tuple[float, ...] = (math.pi / 2, math.pi / 4, math.pi / 8, math.pi / 16)
    # rings per kernel (at beta * k / n_beta, k = 1..n_beta), tilt directions per ring, twists per direction
    n_beta: int = 1
    n_alpha: int = 8
    n_gamma: int = 8
    # Dropout3d probability, applied after the last `dropout_levels` encoder levels (S2AE: 0.05 on 3)
    dropout: float = 0.05
    dropout_levels: int = 3
    # reduction over gamma of the last SO(3) signal: "mean" (exact integral / 2 pi) or "max"
    output_reduction: GammaReduction = "mean"
    # recompute spectral products in the backward pass (saves memory when training large presets)
    checkpoint: bool = False
    # fuse pooling into the next conv, unpooling + skip concatenation into a spectral concatenation, and the
    # last synthesis + gamma-mean into an S2 synthesis: the same function with fewer transforms
    fuse_resampling: bool = True

    def __post_init__(self) -> None:
        for name in ("features", "bandwidths", "encoder_kernel_betas", "decoder_kernel_betas"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        f, b = self.features, self.bandwidths
        if len(f) < 3 or len(f) % 2 == 0:
            raise ConfigError(f"SphNetConfig.features: expected 2N + 1 >= 3 entries, got {len(f)}: {list(f)}")
        levels = (len(f) - 1) // 2
        if len(b) != 2 * levels + 2:
            raise ConfigError(
                f"SphNetConfig.bandwidths: expected 2N + 2 = {2 * levels + 2} entries for {levels} levels "
                f"(features has {len(f)}), got {len(b)}: {list(b)}"
            )
        for name, values in (("features", f), ("bandwidths", b)):
            check_positive_ints("SphNetConfig", **{f"{name}[{i}]": v for i, v in enumerate(values)})
        for name in ("encoder_kernel_betas", "decoder_kernel_betas"):
            betas = getattr(self, name)
            if len(betas) != levels:
                raise ConfigError(
                    f"SphNetConfig.{name}: expected one ring angle per level ({levels}), got {list(betas)}"
                )
        if b[-1] < b[-2]:
            raise ConfigError(
                f"SphNetConfig.bandwidths: the output grid bandwidth {b[-1]} must be >= the last decoder "
                f"bandwidth {b[-2]}"
            )
        check_probability("SphNetConfig", "dropout", self.dropout)
        if not 0 <= self.dropout_levels <= levels:
            raise ConfigError(f"SphNetConfig.dropout_levels: expected 0..{levels}, got {self.dropout_levels}")
        if self.output_reduction not in ("mean", "max"):
            raise ConfigError(
                f"SphNetConfig.output_reduction: expected 'mean' or 'max', got {self.output_reduction!r}"
            )

    @property
    def levels(self) -> int:
        return (len(self.features) - 1) // 2

    @property
    def in_channels(self) -> int:
        return self.features[0]

    @property
    def num_classes(self) -> int:
        return self.features[-1]

    @property
    def input_bandwidth(self) -> int:
        return self.bandwidths[0]

    @property
    def output_bandwidth(self) -> int:
        return self.bandwidths[-1]

    @property
    def grid_bandwidths(self) -> tuple[int, ...]:
        """Every bandwidth the network samples a grid at (a z-roll common to all of them is exact)."""
        return tuple(dict.fromkeys(self.bandwidths))

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python form (lists) for checkpoints and YAML."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SphNetConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ConfigError naming the closest valid key."""
        return cls(**_checked_fields(values, stacklevel=3))


# Fields of older versions that nothing read (the input normalisation lives in the checkpoint's projection,
# the class names in its taxonomy): dropped with a DeprecationWarning so that old configs still build.
_REMOVED_FIELDS = ("range_mean", "range_std", "class_names")


def _checked_fields(values: dict[str, Any], stacklevel: int) -> dict[str, Any]:
    """``values`` without the removed fields (warned about); ConfigError on an unknown key."""
    known = [f.name for f in dataclasses.fields(SphNetConfig)]
    checked = {}
    for key, value in values.items():
        if key in _REMOVED_FIELDS:
            warnings.warn(
                f"SphNetConfig: '{key}' is no longer a model setting and is ignored",
                DeprecationWarning,
                stacklevel=stacklevel,
            )
        elif key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"SphNetConfig: unknown key '{key}'{hint} (valid: {', '.join(known)})")
        else:
            checked[key] = value
    return checked


class _Block(nn.Sequential):
    """Conv -> BatchNorm3d -> PReLU."""

    def __init__(self, conv: nn.Module, channels: int) -> None:
        super().__init__(conv, nn.BatchNorm3d(channels), nn.PReLU())


def _resampler(b_in: int, b_out: int) -> nn.Module:
    return nn.Identity() if b_in == b_out else SO3Resample(b_in, b_out)


def _spectrum(x: torch.Tensor, degrees: int) -> torch.Tensor:
    """x `[..., 2b, 2b, 2b]` -> complex `[..., P(degrees)]`, the spectrum of SO3Resample(b, degrees)(x).

    In real arithmetic (:func:`sphnet.nn.real_arithmetic`) real pairs `[..., P(degrees), 2]`.
    """
    c = so3_analysis(x, l_max=min(x.shape[-1] // 2, degrees))
    if c.is_complex():
        return so3_resize(c, degrees)
    return so3_resize(c.transpose(-1, -2), degrees).transpose(-1, -2)


class SphNet(nn.Module):
    """The SphNet encoder-decoder (see the module docstring for the layout).

    Args:
        config: hyper-parameters; :class:`SphNetConfig` defaults are the sphnet_paper preset.
    """

    def __init__(self, config: SphNetConfig | None = None) -> None:
        super().__init__()
        cfg = SphNetConfig() if config is None else config
        self.config = cfg
        n, f, b = cfg.levels, cfg.features, cfg.bandwidths
        enc_b = b[1 : n + 1]
        dec_b = b[n + 1 : 2 * n + 1]
        ckpt = cfg.checkpoint

        def so3_grid(beta: float) -> SO3KernelGrid:
            return so3_near_identity_grid(beta, cfg.n_alpha, cfg.n_beta, cfg.n_gamma)

        fuse = cfg.fuse_resampling
        self.downsample = nn.ModuleList()
        self.encoder = nn.ModuleList()
        for k in range(1, n + 1):
            width, grid = f[k], so3_grid(cfg.encoder_kernel_betas[k - 1])
            if k == 1:
                s2_grid = s2_near_identity_grid(cfg.s2_kernel_beta, cfg.n_alpha, cfg.n_beta)
                self.downsample.append(nn.Identity())
                layers: list[nn.Module] = [_Block(S2Conv(f[0], width, b[0], enc_b[0], s2_grid), width)]
            else:
                # fused: SO3Conv(b_prev -> b) keeps degrees l < b, i.e. pooling and the conv in one step
                b_first = enc_b[k - 2] if fuse else enc_b[k - 1]
                self.downsample.append(nn.Identity() if fuse else _resampler(enc_b[k - 2], enc_b[k - 1]))
                conv = SO3Conv(f[k - 1], width, b_first, enc_b[k - 1], grid, checkpoint=ckpt)
                layers = [_Block(conv, width)]
            layers.append(
                _Block(SO3Conv(width, width, enc_b[k - 1], enc_b[k - 1], grid, checkpoint=ckpt), width)
            )
            if k > n - cfg.dropout_levels and cfg.dropout > 0:
                layers.append(nn.Dropout3d(cfg.dropout))
            self.encoder.append(nn.Sequential(*layers))

        # skip source per decoder block: the last encoder level with the same bandwidth (None: no skip)
        self.skip_levels: list[int | None] = [None]
        for k in range(2, n + 1):
            matches = [i for i in range(n) if enc_b[i] == dec_b[k - 1]]
            self.skip_levels.append(matches[-1] if matches else None)

        self.upsample = nn.ModuleList()
        self.decoder = nn.ModuleList()
        for k in range(1, n + 1):
            bk, grid = dec_b[k - 1], so3_grid(cfg.decoder_kernel_betas[k - 1])
            b_prev = enc_b[-1] if k == 1 else dec_b[k - 2]
            if k == 1:
                c_in = f[n]
            else:
                skip = self.skip_levels[k - 1]
                c_in = f[n + k - 1] + (f[skip + 1] if skip is not None else 0)
            # fused: block 1 resamples inside its conv; blocks k >= 2 get their input as a spectrum
            self.upsample.append(nn.Identity() if fuse else _resampler(b_prev, bk))
            b_first = b_prev if (fuse and k == 1) else bk
            mid, c_out = f[n + 1 - k], f[n + k]
            first = _Block(SO3Conv(c_in, mid, b_first, bk, grid, checkpoint=ckpt), mid)
            if k < n:
                second: nn.Module = _Block(SO3Conv(mid, c_out, bk, bk, grid, checkpoint=ckpt), c_out)
            else:
                second = SO3Conv(mid, c_out, bk, bk, grid, b_grid_out=b[-1], checkpoint=ckpt)
            self.decoder.append(nn.Sequential(first, second))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x `[batch, C_in, 2 b_in, 2 b_in]` -> logits `[batch, num_classes, 2 b_out, 2 b_out]`.

        (b_in = bandwidths[0], b_out = bandwidths[-1].)
        """
        cfg = self.config
        side = 2 * cfg.input_bandwidth
        if x.ndim != 4 or x.shape[1] != cfg.in_channels or tuple(x.shape[2:]) != (side, side):
            raise InputArrayError(
                f"SphNet: expected input [batch, {cfg.in_channels}, {side}, {side}], got {list(x.shape)}"
            )
        fuse = cfg.fuse_resampling
        skips = []
        h = x
        for down, level in zip(self.downsample, self.encoder, strict=True):
            h = level(down(h))
            skips.append(h)
        last = len(self.decoder) - 1
        for k, (up, block) in enumerate(zip(self.upsample, self.decoder, strict=True)):
            first, second = block[0], block[1]
            skip = self.skip_levels[k]
            if fuse and k > 0:
                # cat([skip, unpool(h)]) in the spectral domain: unpooling is zero-padding of h's spectrum
                conv = first[0]
                parts = [_spectrum(h, conv.degrees)]
                if skip is not None:
                    parts.insert(0, _spectrum(skips[skip], conv.degrees))
                h = first[2](first[1](conv.forward_coefficients(torch.cat(parts, dim=1))))
            else:
                h = up(h)
                if skip is not None:
                    h = torch.cat([skips[skip], h], dim=1)
                h = first(h)
            if k == last and fuse and cfg.output_reduction == "mean":
                # the gamma-mean keeps the n = 0 coefficients: synthesise them on S2 directly
                coeffs = second.spectral_forward(_spectrum(h, second.degrees))
                logits = integrate_gamma_coefficients(coeffs, cfg.output_bandwidth)
                return logits if second.bias is None else logits + second.bias.view(1, -1, 1, 1)
            h = second(h)
        return integrate_gamma(h, cfg.output_reduction)

    @property
    def input_spec(self) -> InputSpec:
        """The sphere at the input bandwidth with ``features[0]`` channels."""
        return InputSpec("sphere", self.config.in_channels, bandwidth=self.config.input_bandwidth)

    def extra_repr(self) -> str:
        cfg = self.config
        return f"features={list(cfg.features)}, bandwidths={list(cfg.bandwidths)}"


def _build(
    base: SphNetConfig, overrides: dict[str, Any], num_classes: int | None, in_channels: int | None
) -> SphNet:
    device = overrides.pop("device", None)
    dtype = overrides.pop("dtype", None)
    values = _checked_fields(overrides, stacklevel=5)  # the warning points at the create_model call
    features = tuple(values.get("features", base.features))
    if num_classes is not None:
        features = (*features[:-1], num_classes)
    if in_channels is not None:
        features = (in_channels, *features[1:])
    values["features"] = features
    model = SphNet(dataclasses.replace(base, **values))
    if device is not None or dtype is not None:
        model = model.to(device=device, dtype=dtype)
    return model


@register_model(input_kind="sphere", deprecated_aliases=("paper",))
def sphnet_paper(num_classes: int = 6, in_channels: int = 2, **overrides: Any) -> SphNet:
    """S2AE's live model at bandwidth 50 with 2 input channels and 8 x 8 distinct kernel rotations.

    features [2, 40, 50, 120, 200, 120, 50, 40, C], bandwidths [50, 40, 30, 20, 10, 10, 20, 30, 40, 50],
    kernel rings at pi/16, pi/8, pi/4, pi/2 by bandwidth 40, 30, 20, 10; Dropout3d(0.05) on the last three
    encoder levels. Keyword overrides replace :class:`SphNetConfig` fields (``device``/``dtype`` move it).
    """
    return _build(SphNetConfig(), overrides, num_classes, in_channels)


_SMALL = SphNetConfig(
    features=(2, 16, 24, 32, 48, 32, 24, 16, 6),
    bandwidths=(32, 24, 16, 12, 8, 8, 12, 16, 24, 32),
)


@register_model(input_kind="sphere", deprecated_aliases=("small",))
def sphnet_small(num_classes: int = 6, in_channels: int = 2, **overrides: Any) -> SphNet:
    """The paper's layout shrunk for CPU training: bandwidth 32 input (64 x 64 cells), 4 levels.

    features [2, 16, 24, 32, 48, 32, 24, 16, C], bandwidths [32, 24, 16, 12, 8, 8, 12, 16, 24, 32], the
    paper's kernel grids (rings pi/16, pi/8, pi/4, pi/2; 8 x 8 rotations); about 1/26 of the paper's
    operations per scan (docs/benchmarks/model.md).
    """
    return _build(_SMALL, overrides, num_classes, in_channels)


_TINY = SphNetConfig(
    features=(2, 4, 6, 4, 6),
    bandwidths=(8, 6, 4, 4, 6, 8),
    encoder_kernel_betas=(math.pi / 8, math.pi / 4),
    decoder_kernel_betas=(math.pi / 4, math.pi / 8),
    s2_kernel_beta=math.pi / 8,
    n_alpha=4,
    n_gamma=4,
    dropout_levels=1,
)


@register_model(input_kind="sphere", deprecated_aliases=("tiny",))
def sphnet_tiny(num_classes: int = 6, in_channels: int = 2, **overrides: Any) -> SphNet:
    """Two levels at bandwidths 6 and 4, input/output bandwidth 8 (16 x 16 cells), 4 x 4 kernels (tests)."""
    return _build(_TINY, overrides, num_classes, in_channels)
