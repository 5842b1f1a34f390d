"""Misuse and edge cases of the public API of sphnet.harmonics and sphnet.nn, as a researcher calls them.

Every misuse raises a SphnetError subclass naming the argument and the expected form; every supported edge
case (empty batch, numpy-int bandwidth, .double()) agrees with an independent oracle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sphnet.errors import ConfigError, InputArrayError
from sphnet.harmonics import (
    dh_grid,
    dh_weights,
    s2_degree_block,
    s2_fft,
    s2_ifft,
    s2_resize,
    s2_rotate_coeffs,
    so3_degree_block,
    so3_fft,
    so3_ifft,
    so3_rotate_coeffs,
    so3_weights,
    wigner_d_matrices,
    wigner_D_matrix,
    wigner_d_matrix,
)
from sphnet.nn import (
    S2Conv,
    S2GridConv,
    S2ZonalConv,
    SO3Conv,
    SO3Resample,
    integrate_gamma,
    pad_sphere,
    real_arithmetic,
    s2_near_identity_grid,
    so3_near_identity_grid,
    so3_resample,
)
from sphnet.nn.s2local import zonal_degree_response

TRANSFORMS = {
    "s2_fft": (s2_fft, 2),
    "so3_fft": (so3_fft, 3),
}


def _grid(ndim: int, b: int, *lead: int, dtype=torch.float64) -> torch.Tensor:
    return torch.randn(*lead, *([2 * b] * ndim), generator=torch.Generator().manual_seed(0), dtype=dtype)


# ----------------------------------------------------------------------------------------- transforms


@pytest.mark.parametrize("name", sorted(TRANSFORMS))
@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_precision_signals_raise_input_array_error_naming_float32_or_float64(name, dtype) -> None:
    fn, ndim = TRANSFORMS[name]
    with pytest.raises(InputArrayError, match=rf"{name}: .*float32 or float64.*{dtype}"):
        fn(_grid(ndim, 2).to(dtype))


@pytest.mark.parametrize("name", sorted(TRANSFORMS))
def test_zero_sized_grid_raises_input_array_error(name) -> None:
    fn, ndim = TRANSFORMS[name]
    with pytest.raises(InputArrayError, match=rf"{name}: .*\(b >= 1\).*got shape \(0,"):
        fn(torch.zeros([0] * ndim))


def test_empty_batches_give_empty_results_of_the_documented_shapes_and_gradients() -> None:
    x = torch.zeros(0, 3, 4, 4, dtype=torch.float64, requires_grad=True)
    c = s2_fft(x)
    assert c.shape == (0, 3, 3) and c.dtype == torch.complex128
    c.abs().sum().backward()
    assert x.grad is not None and x.grad.shape == x.shape
    assert s2_ifft(torch.zeros(0, 3, dtype=torch.complex64), 3).shape == (0, 6, 6)
    y = so3_fft(torch.zeros(2, 0, 4, 4, 4))
    assert y.shape == (2, 0, 7) and y.dtype == torch.complex64
    assert so3_ifft(torch.zeros(0, 7, dtype=torch.complex128), 3).shape == (0, 6, 6, 6)


@pytest.mark.parametrize("l_max", [1.5, 2.0, True])
def test_non_integer_l_max_raises_config_error(l_max) -> None:
    with pytest.raises(ConfigError, match="l_max must be an int"):
        s2_fft(_grid(2, 2), l_max)
    with pytest.raises(ConfigError, match="l_max must be an int"):
        so3_fft(_grid(3, 2), l_max)


def test_numpy_integer_bandwidths_equal_python_ints_exactly() -> None:
    x = _grid(2, 3, 2)
    c = s2_fft(x, np.int64(2))
    assert torch.equal(c, s2_fft(x, 2))
    assert torch.equal(s2_ifft(c, np.int64(3)), s2_ifft(c, 3))
    cs = so3_fft(_grid(3, 2), np.int32(2))
    assert torch.equal(so3_ifft(cs, np.int64(3)), so3_ifft(cs, 3))
    assert torch.equal(dh_grid(np.int64(3))[0], dh_grid(3)[0])
    assert torch.equal(dh_weights(np.int64(3)), dh_weights(3))
    assert torch.equal(so3_weights(np.int16(3)), so3_weights(3))


@pytest.mark.parametrize("b", [2.0, 0, True])
def test_so3_weights_reject_a_bad_bandwidth_like_dh_weights(b) -> None:
    with pytest.raises(ConfigError, match="bandwidth must be a positive int"):
        so3_weights(b)


def test_coefficients_without_any_degree_raise_input_array_error() -> None:
    with pytest.raises(InputArrayError, match=r"s2_ifft: coeffs must be \[\.\.\., P\] with P >= 1"):
        s2_ifft(torch.zeros(3, 0, dtype=torch.complex64), 2)
    with pytest.raises(InputArrayError, match=r"so3_ifft: coeffs must be \[\.\.\., P\] with P >= 1"):
        so3_ifft(torch.zeros(3, 0, dtype=torch.complex64), 2)


def test_complex32_coefficients_raise_input_array_error() -> None:
    with pytest.raises(InputArrayError, match=r"s2_ifft: expected complex coefficients \(complex64"):
        s2_ifft(torch.zeros(3, dtype=torch.complex32), 2)


def test_rotating_real_coefficients_raises_instead_of_dropping_imaginary_parts() -> None:
    with pytest.raises(InputArrayError, match="s2_rotate_coeffs: expected complex coefficients"):
        s2_rotate_coeffs(torch.ones(3, dtype=torch.float64), 0.1, 0.2, 0.3)
    with pytest.raises(InputArrayError, match="so3_rotate_coeffs: expected complex coefficients"):
        so3_rotate_coeffs(torch.ones(7, dtype=torch.float64), 0.1, 0.2, 0.3)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: wigner_d_matrices(-1, 0.3), "wigner_d_matrices: l_max must be an int >= 0"),
        (lambda: wigner_d_matrices(2.0, 0.3), "wigner_d_matrices: l_max must be an int >= 0"),
        (lambda: wigner_d_matrix(-1, 0.3), "wigner_d_matrix: l must be an int >= 0"),
        (lambda: wigner_D_matrix(1.0, 0.1, 0.2, 0.3), "wigner_D_matrix: l must be an int >= 0"),
    ],
)
def test_bad_wigner_degrees_raise_config_error(call, match) -> None:
    with pytest.raises(ConfigError, match=match):
        call()


def test_wigner_degree_one_from_a_numpy_int_is_the_closed_form() -> None:
    beta = 0.7
    d = wigner_d_matrix(np.int64(1), beta)
    assert d[0, 1].item() == pytest.approx(math.sin(beta) / math.sqrt(2), abs=1e-14)  # d^1_{-1,0}


def test_degree_blocks_and_resize_reject_degrees_outside_the_spectrum() -> None:
    c = torch.zeros(2, 3, dtype=torch.complex64)  # L = 2
    with pytest.raises(ConfigError, match=r"s2_degree_block: l must be an int with 0 <= l < 2"):
        s2_degree_block(c, 2)
    with pytest.raises(ConfigError, match=r"so3_degree_block: l must be an int with 0 <= l < 2"):
        so3_degree_block(torch.zeros(7, dtype=torch.complex64), 5)
    with pytest.raises(ConfigError, match=r"s2_resize: l_max must be an int with l_max >= 0"):
        s2_resize(c, -1)
    with pytest.raises(ConfigError, match=r"s2_resize: l_max must be an int with l_max >= 0"):
        s2_resize(c, 1.5)


# ------------------------------------------------------------------------------------------------ nn


def _s2conv(b_in: int = 2, b_out: int = 2) -> S2Conv:
    torch.manual_seed(0)
    return S2Conv(2, 3, b_in, b_out, s2_near_identity_grid(n_alpha=4))


def _so3conv(b_in: int = 2, b_out: int = 2) -> SO3Conv:
    torch.manual_seed(0)
    return SO3Conv(2, 3, b_in, b_out, so3_near_identity_grid(n_alpha=4, n_gamma=4))


@pytest.mark.parametrize("real", [False, True])
def test_spectral_layers_map_an_empty_batch_to_an_empty_batch(real) -> None:
    with real_arithmetic(real):
        assert _s2conv()(torch.zeros(0, 2, 4, 4)).shape == (0, 3, 4, 4, 4)
        x = torch.zeros(0, 2, 4, 4, 4, requires_grad=True)
        layer = _so3conv(2, 3)
        y = layer(x)
        assert y.shape == (0, 3, 6, 6, 6)
        y.sum().backward()
        assert x.grad.shape == x.shape and layer.weight.grad.abs().max() == 0
        assert SO3Resample(2, 1)(torch.zeros(0, 2, 4, 4, 4)).shape == (0, 2, 2, 2, 2)
        assert S2ZonalConv(2, 3, 2)(torch.zeros(0, 2, 4, 4)).shape == (0, 3, 4, 4)


@pytest.mark.parametrize(
    "layer, x",
    [
        (_s2conv(), torch.zeros(1, 2, 4, 4, dtype=torch.float64)),
        (_s2conv(), torch.zeros(1, 2, 4, 4, dtype=torch.float16)),
        (_s2conv().double(), torch.zeros(1, 2, 4, 4)),
        (_so3conv(), torch.zeros(1, 2, 4, 4, 4, dtype=torch.float64)),
        (_so3conv().double(), torch.zeros(1, 2, 4, 4, 4)),
        (_so3conv(), torch.zeros(1, 2, 4, 4, 4, dtype=torch.bfloat16)),
    ],
)
def test_spectral_convolutions_reject_inputs_of_another_dtype_than_the_layer(layer, x) -> None:
    with pytest.raises(InputArrayError, match=rf"{type(layer).__name__}: .*layer's dtype.*got {x.dtype}"):
        layer(x)


@pytest.mark.parametrize(
    "x",
    [torch.zeros(1, 2, 6, 6), torch.zeros(1, 5, 4, 4), torch.zeros(2, 4, 4), torch.zeros(1, 1, 2, 4, 4)],
)
def test_zonal_conv_rejects_wrong_shapes_with_input_array_error(x) -> None:
    with pytest.raises(InputArrayError, match=r"S2ZonalConv: expected input \[batch, 2, 4, 4\]"):
        S2ZonalConv(2, 3, 2)(x)


@pytest.mark.parametrize("spacing", [0.0, -0.1, float("nan"), 4.0])
def test_zonal_conv_rejects_a_spacing_that_is_not_an_angle_in_0_pi(spacing) -> None:
    with pytest.raises(ConfigError, match=r"S2ZonalConv: spacing must be an angle in \(0, pi\]"):
        S2ZonalConv(2, 3, 2, spacing=spacing)


def test_zonal_conv_moved_to_float64_uses_the_float64_degree_response() -> None:
    torch.manual_seed(0)
    layer = S2ZonalConv(1, 1, 4, rings=3).double()
    exact = zonal_degree_response(4, 3, layer.spacing)
    expected = torch.einsum("iok,kl->loi", layer.weight.detach(), exact)
    assert torch.allclose(layer.degree_mixing().detach(), expected, rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    "x", [torch.zeros(1, 2, 5, 5), torch.zeros(1, 2, 4, 6), torch.zeros(1, 3, 4, 4), torch.zeros(2, 4, 4)]
)
def test_grid_conv_rejects_inputs_that_are_not_batches_of_2b_by_2b_grids(x) -> None:
    with pytest.raises(InputArrayError, match=r"S2GridConv: expected input \[batch, 2, 2b, 2b\]"):
        S2GridConv(2, 3, 3)(x)


@pytest.mark.parametrize("pad", [-1, 1.0])
def test_pad_sphere_rejects_a_pad_that_is_not_a_non_negative_int(pad) -> None:
    with pytest.raises(ConfigError, match="pad_sphere: pad must be an int >= 0"):
        pad_sphere(torch.zeros(1, 4, 4), pad)


def test_pad_sphere_rejects_a_signal_without_two_grid_axes() -> None:
    with pytest.raises(InputArrayError, match=r"pad_sphere: expected a signal \[\.\.\., 2b, 2b\]"):
        pad_sphere(torch.zeros(4), 1)


def test_gamma_integration_rejects_odd_grids() -> None:
    with pytest.raises(InputArrayError, match=r"integrate_gamma: expected \[\.\.\., 2b, 2b, 2b\]"):
        integrate_gamma(torch.zeros(1, 3, 3, 3))


@pytest.mark.parametrize("b_in, b_out", [(2.0, 2), (2, 0)])
def test_so3_resample_function_checks_its_bandwidths_like_the_module(b_in, b_out) -> None:
    with pytest.raises(ConfigError, match="so3_resample: b_"):
        so3_resample(torch.zeros(1, 4, 4, 4), b_in, b_out)
