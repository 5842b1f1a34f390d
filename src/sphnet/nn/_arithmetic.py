"""The switch between the complex (training) and the real-arithmetic (export) evaluation of spectral layers.

Layers compute a spectrum with :func:`s2_analysis` / :func:`so3_analysis`: complex coefficients
`[..., P]` from the fast transforms (``torch.fft``) by default, real pairs `[..., P, 2]` from the dense
real-arithmetic transforms of :mod:`sphnet.harmonics._real` inside :func:`real_arithmetic`. Everything
that consumes a spectrum (:func:`s2_synthesis`, :func:`so3_synthesis`, the layers' ``spectral_forward``,
:func:`~sphnet.nn.so3conv.add_bias_to_coefficients`, :func:`~sphnet.nn.integrate_gamma_coefficients`)
follows the form it is given, so one forward pass is either all complex or all real. The two agree to
rounding; the real one exists for exporters that have no complex dtype or FFT (ONNX, TorchScript tracing).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch

from sphnet.harmonics import s2_fft, s2_ifft, so3_fft, so3_ifft
from sphnet.harmonics._real import s2_fft_real, s2_ifft_real, so3_fft_real, so3_ifft_real

__all__ = [
    "real_arithmetic",
    "real_arithmetic_enabled",
    "s2_analysis",
    "s2_synthesis",
    "so3_analysis",
    "so3_synthesis",
]

# One flag for the process: export traces a model once, on one thread, inside the context manager.
_REAL = [False]


@contextlib.contextmanager
def real_arithmetic(enabled: bool = True) -> Iterator[None]:
    """Evaluate spectral layers in real arithmetic (no complex tensors, no FFT) inside the block."""
    before = _REAL[0]
    _REAL[0] = enabled
    try:
        yield
    finally:
        _REAL[0] = before


def real_arithmetic_enabled() -> bool:
    """Whether spectral layers run in real arithmetic now (inside :func:`real_arithmetic`)."""
    return _REAL[0]


def s2_analysis(x: torch.Tensor, l_max: int | None = None) -> torch.Tensor:
    """S2 spectrum of real `[..., 2b, 2b]`: complex `[..., P]`, or pairs `[..., P, 2]` in real arithmetic."""
    return s2_fft_real(x, l_max) if _REAL[0] else s2_fft(x, l_max)


def so3_analysis(x: torch.Tensor, l_max: int | None = None) -> torch.Tensor:
    """SO(3) spectrum of real `[..., 2b, 2b, 2b]`: complex `[..., P]`, or pairs `[..., P, 2]`."""
    return so3_fft_real(x, l_max) if _REAL[0] else so3_fft(x, l_max)


def s2_synthesis(coeffs: torch.Tensor, b: int) -> torch.Tensor:
    """Real `[..., 2b, 2b]` from complex coefficients `[..., P]` or pairs `[..., P, 2]`."""
    return s2_ifft(coeffs, b) if coeffs.is_complex() else s2_ifft_real(coeffs, b)


def so3_synthesis(coeffs: torch.Tensor, b: int) -> torch.Tensor:
    """Real `[..., 2b, 2b, 2b]` from complex coefficients `[..., P]` or pairs `[..., P, 2]`."""
    return so3_ifft(coeffs, b) if coeffs.is_complex() else so3_ifft_real(coeffs, b)
