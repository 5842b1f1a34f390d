"""Every spectral layer and model in real arithmetic (the export path) equals its complex evaluation."""

from __future__ import annotations

import math

import pytest
import torch

from sphnet.harmonics import so3_num_coeffs
from sphnet.models import create_model
from sphnet.nn import (
    PointQueries,
    S2Conv,
    S2ZonalConv,
    SO3Conv,
    SO3Resample,
    integrate_gamma_coefficients,
    real_arithmetic,
    real_arithmetic_enabled,
    s2_near_identity_grid,
    so3_near_identity_grid,
)
from sphnet.nn import so3conv as so3conv_module

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _both(module: torch.nn.Module, *inputs: object) -> tuple[object, object]:
    with torch.no_grad():
        fast = module(*inputs)
        with real_arithmetic():
            real = module(*inputs)
    return fast, real


def _close(fast: torch.Tensor, real: torch.Tensor, rel: float) -> None:
    assert fast.shape == real.shape and not real.is_complex()
    assert float((fast - real).abs().max()) <= rel * float(fast.abs().max())


def test_switch_is_scoped_and_restored_after_an_error() -> None:
    assert not real_arithmetic_enabled()
    with pytest.raises(RuntimeError), real_arithmetic():
        assert real_arithmetic_enabled()
        raise RuntimeError
    assert not real_arithmetic_enabled()
    with real_arithmetic(), real_arithmetic(False):
        assert not real_arithmetic_enabled()


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_s2conv_and_so3conv_layers(dtype: torch.dtype) -> None:
    torch.manual_seed(0)
    rel = 1e-12 if dtype == torch.float64 else 1e-5
    s2 = S2Conv(3, 4, 8, 5, s2_near_identity_grid(math.pi / 8, 4, 2), b_grid_out=6).to(dtype)
    so3 = SO3Conv(4, 3, 6, 4, so3_near_identity_grid(math.pi / 4, 4, 1, 3), b_grid_out=5).to(dtype)
    with torch.no_grad():
        s2.bias.normal_()
        so3.bias.normal_()
    fast, real = _both(s2, torch.randn(2, 3, 16, 16, dtype=dtype))
    _close(fast, real, rel)
    fast, real = _both(so3, fast)
    _close(fast, real, rel)
    # the spectral products alone, on pairs
    c = torch.randn(
        2, 4, so3.num_coeffs, dtype=torch.complex128 if dtype == torch.float64 else torch.complex64
    )
    with torch.no_grad():
        _close(torch.view_as_real(so3.spectral_forward(c)), so3.spectral_forward(torch.view_as_real(c)), rel)


def test_so3conv_with_several_degree_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(so3conv_module, "_CHUNK_ELEMENTS", 1 << 10)  # one chunk per few degrees
    torch.manual_seed(1)
    layer = SO3Conv(2, 3, 6, 6, so3_near_identity_grid(math.pi / 4, 4, 1, 4)).double()
    assert len(layer._chunks) > 2
    fast, real = _both(layer, torch.randn(1, 2, 12, 12, 12, dtype=torch.float64))
    _close(fast, real, 1e-12)


def test_zonal_resample_and_gamma_integration() -> None:
    torch.manual_seed(2)
    zonal = S2ZonalConv(2, 3, 8, rings=3).double()
    _close(*_both(zonal, torch.randn(2, 2, 16, 16, dtype=torch.float64)), 1e-12)
    for b_in, b_out in ((6, 4), (4, 6)):
        x = torch.randn(2, 3, 2 * b_in, 2 * b_in, 2 * b_in, dtype=torch.float64)
        _close(*_both(SO3Resample(b_in, b_out), x), 1e-12)
    c = torch.randn(2, 3, so3_num_coeffs(4), dtype=torch.complex128)
    _close(integrate_gamma_coefficients(c, 6), integrate_gamma_coefficients(torch.view_as_real(c), 6), 1e-12)


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("sphnet_tiny", {}),
        ("sphnet_tiny", {"fuse_resampling": False}),
        ("sphnet_tiny", {"output_reduction": "max"}),
        ("sphnet_hr_tiny", {}),
        ("sphnet_hr_tiny", {"s2_layer": "zonal"}),
    ],
)
def test_models_in_real_arithmetic_equal_the_complex_evaluation(name: str, overrides: dict) -> None:
    torch.manual_seed(3)
    model = create_model(name, **overrides).eval()
    side = 2 * model.input_spec.bandwidth
    x = torch.rand(1, model.input_spec.in_channels, side, side)
    if model.input_spec.point_head:
        uv = torch.rand(40, 2) * (side - 1)
        queries = PointQueries(uv, torch.rand(40, 2), torch.zeros(40, dtype=torch.int64))
        (cells, points), (cells_r, points_r) = _both(model, x, queries)
        _close(points, points_r, 1e-5)
    else:
        cells, cells_r = _both(model, x)
    _close(cells, cells_r, 1e-5)


def test_sphnet_small_in_real_arithmetic() -> None:
    torch.manual_seed(4)
    model = create_model("sphnet_small").eval()
    _close(*_both(model, torch.rand(1, 2, 64, 64)), 1e-5)
