"""High-resolution SphNet: shapes, gradients, the point head, exact z-roll equivariance, the measured
arbitrary-rotation equivariance of the zonal variant, and the registry entries."""

from __future__ import annotations

import pytest
import torch

from sphnet.errors import ConfigError
from sphnet.models import create_model, list_models, model_entry
from sphnet.nn import PointQueries
from sphnet.nn.testing import alpha_roll_cells, equivariance_error, s2_band_limit, s2_roll_alpha, s2_rotate


def _queries(m: int, side: int, seed: int = 0) -> PointQueries:
    g = torch.Generator().manual_seed(seed)
    uv = torch.rand(m, 2, generator=g) * torch.tensor([side - 1.0, float(side)])
    return PointQueries(uv, torch.randn(m, 2, generator=g), torch.zeros(m, dtype=torch.int64))


def test_presets_are_registered_for_the_sphere_with_a_point_head() -> None:
    for name in ("sphnet_hr128", "sphnet_hr64", "sphnet_hr_tiny"):
        assert name in list_models() and model_entry(name).input_kind == "sphere"
    spec = create_model("sphnet_hr_tiny").input_spec
    assert spec.bandwidth == 8 and spec.in_channels == 2 and spec.point_head
    assert not create_model("sphnet_hr_tiny", point_head=0).input_spec.point_head
    with pytest.raises(ConfigError, match="unknown keys"):
        create_model("sphnet_hr_tiny", bandwith=8)


# the grid variant also with residual dilated context layers (a dilation of 8 pads a 16-row grid by 8) and
# with a grid U-Net of two levels (bandwidths 4 and 2)
VARIANTS = [
    {"s2_layer": "grid"},
    {"s2_layer": "zonal"},
    {"s2_layer": "grid", "context": (2, 8)},
    {"s2_layer": "grid", "levels": (4, 6)},
]


def _model(variant: dict) -> torch.nn.Module:
    """The tiny preset, a levels branch's last gamma set to 1 (it starts at 0, which hides the branch)."""
    model = create_model("sphnet_hr_tiny", **variant)
    if model.levels_out is not None:
        torch.nn.init.ones_(model.levels_out[1].weight)
    return model


@pytest.mark.parametrize("variant", VARIANTS)
def test_forward_shapes_and_every_parameter_gets_a_gradient(variant: dict) -> None:
    torch.manual_seed(0)
    model = _model(variant)
    x = torch.randn(2, 2, 16, 16)
    assert model(x).shape == (2, 6, 16, 16)
    q = _queries(40, 16)
    q = PointQueries(q.uv, q.features, torch.arange(40) % 2)
    logits, point_logits = model(x, q)
    assert logits.shape == (2, 6, 16, 16) and point_logits.shape == (40, 6)
    (logits.square().mean() + point_logits.square().mean()).backward()
    missing = [
        n for n, p in model.named_parameters() if p.grad is None or not bool(torch.isfinite(p.grad).all())
    ]
    assert not missing


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_whole_model_is_exactly_equivariant_to_column_rolls(variant: dict) -> None:
    torch.manual_seed(1)
    model = _model(variant).double().eval()
    x = torch.randn(1, 2, 16, 16, dtype=torch.float64)
    cells = alpha_roll_cells(8, *model.config.grid_bandwidths)  # a roll every grid of the model can make
    error = equivariance_error(model, x, lambda t: s2_roll_alpha(t, cells))
    assert error.max_rel <= 1e-9
    q = _queries(30, 16)
    q = PointQueries(q.uv.double(), q.features.double(), q.batch)
    rolled = PointQueries(q.uv + torch.tensor([0.0, float(cells)]).double(), q.features, q.batch)
    with torch.no_grad():
        before = model(x, q)[1]
        after = model(s2_roll_alpha(x, cells), rolled)[1]
    assert torch.allclose(before, after, atol=1e-9)


def test_levels_add_parameters_only_when_asked_and_halve_the_grid_per_level() -> None:
    plain = create_model("sphnet_hr_tiny").state_dict()
    assert not [k for k in plain if k.startswith(("down", "up"))]  # checkpoints without levels still load
    model = create_model("sphnet_hr_tiny", levels=[4, 6])
    assert model.config.levels == (4, 6) and model.config.grid_bandwidths[:3] == (8, 4, 2)
    seen: list[tuple[int, ...]] = []
    hooks = [level.register_forward_hook(lambda m, i, o: seen.append(tuple(o.shape))) for level in model.down]
    model(torch.randn(1, 2, 16, 16))
    for hook in hooks:
        hook.remove()
    assert seen == [(1, 4, 8, 8), (1, 6, 4, 4)]
    x = torch.randn(1, 2, 16, 16)
    without = create_model("sphnet_hr_tiny")
    without.load_state_dict(model.state_dict(), strict=False)
    with torch.no_grad():  # the branch's last gamma starts at 0: a fresh branch leaves the model unchanged
        assert torch.equal(model.eval()(x), without.eval()(x))
    with pytest.raises(ConfigError, match="levels layers are grid layers"):
        create_model("sphnet_hr_tiny", s2_layer="zonal", levels=(4,))
    with pytest.raises(ConfigError, match="divisible by 16"):
        create_model("sphnet_hr_tiny", levels=(4, 4, 4, 4))
    with pytest.raises(ConfigError, match=r"levels\[1\]"):
        create_model("sphnet_hr_tiny", levels=(4, 0))


def test_zonal_variant_is_close_to_equivariant_under_an_arbitrary_rotation() -> None:
    # grid-sampled nonlinearities break exact equivariance; the zonal layers and the core are equivariant,
    # so the error stays small (benchmarks/highres.py publishes it for the presets)
    torch.manual_seed(2)
    model = create_model("sphnet_hr_tiny", s2_layer="zonal").double().eval()
    x = s2_band_limit(torch.randn(1, 2, 16, 16, dtype=torch.float64))
    zonal = equivariance_error(model, x, lambda t: s2_rotate(t, 0.6, 1.0, -0.3), class_dim=1)
    grid_model = create_model("sphnet_hr_tiny", s2_layer="grid").double().eval()
    grid = equivariance_error(grid_model, x, lambda t: s2_rotate(t, 0.6, 1.0, -0.3), class_dim=1)
    assert zonal.rms_rel < 0.5 and zonal.rms_rel < grid.rms_rel


def test_with_the_head_bypassed_winners_take_the_argmax_of_their_cell() -> None:
    import numpy as np

    from sphnet.inference import Segmenter
    from sphnet.projection import SphericalProjection

    torch.manual_seed(3)
    model = create_model("sphnet_hr_tiny").eval()
    projection = SphericalProjection(8)
    rng = np.random.default_rng(3)
    points = (rng.normal(size=(800, 3)) * [10, 10, 2]).astype(np.float32)
    encoded = projection.encode(points)
    with torch.no_grad():
        logits = model(encoded.input[None])[0]
    bypassed = Segmenter(model, projection, decoder="cell").predict(points).labels
    won = encoded.won_cell.numpy()
    argmax = (logits[1:].argmax(dim=0) + 1).reshape(-1)[encoded.point_cell].numpy()
    np.testing.assert_array_equal(bypassed[won], argmax[won])
    head = Segmenter(model, projection).predict(points).labels  # the default decoder of a model with a head
    assert head.shape == bypassed.shape and (head != bypassed).any()


def test_context_layers_add_parameters_only_when_asked_and_need_grid_layers() -> None:
    plain = create_model("sphnet_hr128").state_dict()
    assert not [k for k in plain if k.startswith("context")]  # checkpoints without context still load
    with_context = create_model("sphnet_hr_tiny", context=[2, 4])
    assert with_context.config.context == (2, 4)
    assert [m[0].dilation for m in with_context.context] == [2, 4]
    with pytest.raises(ConfigError, match="s2_layer 'grid'"):
        create_model("sphnet_hr_tiny", s2_layer="zonal", context=(2,))
    with pytest.raises(ConfigError, match=r"context\[0\]"):
        create_model("sphnet_hr_tiny", context=(0,))
