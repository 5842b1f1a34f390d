"""The real-arithmetic transforms (the export path) against the fast complex ones, which are tested against
independent oracles in test_s2_transform.py and test_so3_transform.py."""

from __future__ import annotations

import pytest
import torch

from sphnet.errors import ConfigError, InputArrayError
from sphnet.harmonics import (
    s2_fft,
    s2_fft_real,
    s2_ifft,
    s2_ifft_real,
    so3_fft,
    so3_fft_real,
    so3_ifft,
    so3_ifft_real,
)

CASES = [(1, 1), (2, 2), (4, 3), (6, 6), (8, 5), (12, 12)]


@pytest.mark.parametrize(("b", "l_max"), CASES)
def test_s2_real_pair_transforms_equal_the_complex_ones_in_float64(b: int, l_max: int) -> None:
    g = torch.Generator().manual_seed(b * 31 + l_max)
    x = torch.randn(3, 2, 2 * b, 2 * b, generator=g, dtype=torch.float64)
    c = s2_fft(x, l_max)
    pairs = s2_fft_real(x, l_max)
    assert pairs.shape == (*c.shape, 2) and pairs.dtype == torch.float64
    torch.testing.assert_close(pairs, torch.view_as_real(c), rtol=0, atol=1e-12)
    # synthesis of any coefficients, also those of no real signal (an imaginary m = 0 part is dropped, as
    # irfft drops it), onto the grid of a larger bandwidth too
    rough = torch.randn(c.shape, generator=g, dtype=torch.complex128)
    for grid in (b, b + 3):
        torch.testing.assert_close(
            s2_ifft_real(torch.view_as_real(rough), grid), s2_ifft(rough, grid), rtol=0, atol=1e-12
        )


@pytest.mark.parametrize(("b", "l_max"), CASES)
def test_so3_real_pair_transforms_equal_the_complex_ones_in_float64(b: int, l_max: int) -> None:
    g = torch.Generator().manual_seed(b * 17 + l_max)
    x = torch.randn(2, 2 * b, 2 * b, 2 * b, generator=g, dtype=torch.float64)
    c = so3_fft(x, l_max)
    pairs = so3_fft_real(x, l_max)
    assert pairs.shape == (*c.shape, 2)
    torch.testing.assert_close(pairs, torch.view_as_real(c), rtol=0, atol=1e-12)
    rough = torch.randn(c.shape, generator=g, dtype=torch.complex128)
    for grid in (b, b + 2):
        torch.testing.assert_close(
            so3_ifft_real(torch.view_as_real(rough), grid), so3_ifft(rough, grid), rtol=0, atol=1e-11
        )


def test_float32_real_transforms_agree_to_float32_rounding() -> None:
    g = torch.Generator().manual_seed(0)
    b = 16
    x2 = torch.randn(4, 2 * b, 2 * b, generator=g)
    x3 = torch.randn(2, 2 * b, 2 * b, 2 * b, generator=g)
    for real, fast, x in ((s2_fft_real, s2_fft, x2), (so3_fft_real, so3_fft, x3)):
        pairs, c = real(x, 12), fast(x, 12)
        assert pairs.dtype == torch.float32
        scale = float(c.abs().max())
        assert float((pairs - torch.view_as_real(c)).abs().max()) < 1e-5 * scale
    for real, fast, c in (
        (s2_ifft_real, s2_ifft, s2_fft(x2, 12)),
        (so3_ifft_real, so3_ifft, so3_fft(x3, 12)),
    ):
        y = fast(c, b)
        assert float((real(torch.view_as_real(c), b) - y).abs().max()) < 1e-5 * float(y.abs().max())


def test_real_transforms_refuse_what_the_complex_ones_refuse() -> None:
    with pytest.raises(InputArrayError, match="equal even size"):
        so3_fft_real(torch.zeros(4, 4, 6))
    with pytest.raises(ConfigError, match="l_max"):
        s2_fft_real(torch.zeros(4, 4), l_max=3)
    with pytest.raises(InputArrayError, match=r"pairs \[\.\.\., P, 2\]"):
        s2_ifft_real(torch.zeros(3, 3), 2)
    with pytest.raises(InputArrayError, match="whole number of degrees"):
        so3_ifft_real(torch.zeros(5, 2), 4)  # 1 (l = 0) + 6 (l = 1) coefficients make whole degrees, 5 not
    with pytest.raises(InputArrayError, match="real coefficient pairs"):
        so3_ifft_real(torch.zeros(5, dtype=torch.complex64), 4)
    with pytest.raises(ConfigError, match="bandwidth"):
        s2_ifft_real(
            torch.zeros(6, 2), 2
        )  # 6 coefficients are degrees l < 3: a grid of bandwidth 2 is too small
