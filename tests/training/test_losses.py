"""Tests of sphnet.training.losses: class weights, weighted CE, Lovász-softmax against brute-force oracles."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from sphnet.errors import ConfigError, InputArrayError
from sphnet.training.losses import (
    SegmentationLoss,
    class_weights,
    count_labels,
    lovasz_grad,
    lovasz_softmax,
    weighted_cross_entropy,
)

# --------------------------------------------------------------------------------------------------
# independent oracles, written with explicit Python sets (no sorting trick shared with the implementation)


def jaccard_set_loss(mistakes: frozenset[int], foreground: frozenset[int]) -> float:
    """Jaccard loss of a set of mispredicted cells: |M| / |F u M| (Berman et al. eq. 3), 0 for M empty."""
    if not mistakes:
        return 0.0
    return len(mistakes) / len(foreground | mistakes)


def lovasz_extension_by_thresholds(errors: list[float], foreground: frozenset[int]) -> float:
    """Lovász extension as a Choquet integral: int_0^inf Delta({i : m_i >= t}) dt (m >= 0), evaluated exactly
    on the level sets of the piecewise-constant integrand."""
    levels = [*sorted(set(errors), reverse=True), 0.0]
    total = 0.0
    for upper, lower in itertools.pairwise(levels):
        level_set = frozenset(i for i, m in enumerate(errors) if m >= upper)
        total += (upper - lower) * jaccard_set_loss(level_set, foreground)
    return total


def lovasz_extension_by_permutations(errors: list[float], foreground: frozenset[int]) -> float:
    """Lovász extension of a submodular set function with Delta(empty) = 0 as the maximum of <m, s> over the
    vertices s of its base polytope, one vertex per permutation (Edmonds' greedy)."""
    best = -math.inf
    for perm in itertools.permutations(range(len(errors))):
        value, previous, chosen = 0.0, 0.0, set()
        for i in perm:
            chosen.add(i)
            current = jaccard_set_loss(frozenset(chosen), foreground)
            value += errors[i] * (current - previous)
            previous = current
        best = max(best, value)
    return best


def lovasz_softmax_brute_force(
    probs: np.ndarray, target: np.ndarray, classes: str, ignore: int, oracle
) -> float:
    """Berman et al.'s Lovász-softmax from its definition: probs [batch, C, H, W], target [batch, H, W]."""
    num_classes = probs.shape[1]
    p = np.moveaxis(probs, 1, -1).reshape(-1, num_classes)
    t = target.reshape(-1)
    keep = t != ignore
    p, t = p[keep], t[keep]
    if classes == "present":
        considered = sorted({int(c) for c in t} - {ignore})
    else:
        considered = [c for c in range(num_classes) if c != ignore]
    losses = []
    for c in considered:
        foreground = frozenset(int(i) for i in np.flatnonzero(t == c))
        errors = [abs(float(i in foreground) - float(p[i, c])) for i in range(len(t))]
        losses.append(oracle(errors, foreground))
    return float(np.mean(losses)) if losses else 0.0


def _random_case(seed: int, batch: int, num_classes: int, h: int, w: int, ignore_fraction: float = 0.3):
    gen = torch.Generator().manual_seed(seed)
    probs = torch.softmax(
        torch.randn(batch, num_classes, h, w, generator=gen, dtype=torch.float64) * 2, dim=1
    )
    target = torch.randint(1, num_classes, (batch, h, w), generator=gen)
    ignored = torch.rand(batch, h, w, generator=gen) < ignore_fraction
    target[ignored] = 0
    return probs, target


# --------------------------------------------------------------------------------------------------
# oracles agree with each other and with the set function (sanity of the test's own code)


def test_oracles_agree_and_extend_the_set_function_on_indicator_vectors():
    foreground = frozenset({0, 2})
    for bits in itertools.product([0.0, 1.0], repeat=4):
        subset = frozenset(i for i, b in enumerate(bits) if b)
        expected = jaccard_set_loss(subset, foreground)
        assert lovasz_extension_by_thresholds(list(bits), foreground) == pytest.approx(expected, abs=1e-12)
        assert lovasz_extension_by_permutations(list(bits), foreground) == pytest.approx(expected, abs=1e-12)
    errors = [0.3, 0.9, 0.1, 0.5, 0.5]
    a = lovasz_extension_by_thresholds(errors, frozenset({1, 4}))
    b = lovasz_extension_by_permutations(errors, frozenset({1, 4}))
    assert a == pytest.approx(b, abs=1e-12)


# --------------------------------------------------------------------------------------------------
# Lovász-softmax


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("classes", ["present", "all"])
def test_lovasz_softmax_matches_threshold_definition(seed: int, classes: str):
    probs, target = _random_case(seed, batch=2, num_classes=4, h=3, w=3)
    got = float(lovasz_softmax(probs, target, classes=classes, ignore_index=0))
    expected = lovasz_softmax_brute_force(
        probs.numpy(), target.numpy(), classes, 0, lovasz_extension_by_thresholds
    )
    assert got == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("seed", [10, 11])
def test_lovasz_softmax_matches_permutation_definition(seed: int):
    # 6 labelled cells at most: 720 permutations per class
    probs, target = _random_case(seed, batch=1, num_classes=3, h=2, w=3, ignore_fraction=0.0)
    got = float(lovasz_softmax(probs, target, classes="all"))
    expected = lovasz_softmax_brute_force(
        probs.numpy(), target.numpy(), "all", 0, lovasz_extension_by_permutations
    )
    assert got == pytest.approx(expected, abs=1e-12)


def test_lovasz_softmax_pools_the_batch_instead_of_averaging_images():
    probs, target = _random_case(5, batch=2, num_classes=3, h=2, w=2, ignore_fraction=0.0)
    pooled = float(lovasz_softmax(probs, target))
    per_image = np.mean([float(lovasz_softmax(probs[i : i + 1], target[i : i + 1])) for i in range(2)])
    expected = lovasz_softmax_brute_force(
        probs.numpy(), target.numpy(), "present", 0, lovasz_extension_by_thresholds
    )
    assert pooled == pytest.approx(expected, abs=1e-12)
    assert abs(pooled - per_image) > 1e-6


def test_lovasz_softmax_with_ties_matches_definition():
    # equal errors: the value must not depend on how the sort breaks ties
    probs = torch.tensor([[0.5, 0.5, 0.5, 0.5], [0.5, 0.5, 0.5, 0.5]], dtype=torch.float64)
    probs = probs.reshape(1, 2, 2, 2)
    target = torch.tensor([[[0, 1], [1, 1]]])
    got = float(lovasz_softmax(probs, target, classes="all"))
    expected = lovasz_softmax_brute_force(
        probs.numpy(), target.numpy(), "all", 0, lovasz_extension_by_permutations
    )
    assert got == pytest.approx(expected, abs=1e-12)


def test_lovasz_softmax_perfect_prediction_is_zero_and_fully_wrong_is_one():
    target = torch.tensor([[[1, 2], [2, 1]]])
    perfect = F.one_hot(target, 3).permute(0, 3, 1, 2).to(torch.float64)
    assert float(lovasz_softmax(perfect, target)) == pytest.approx(0.0, abs=1e-12)
    wrong = F.one_hot(3 - target, 3).permute(0, 3, 1, 2).to(torch.float64)  # 1 <-> 2 swapped
    assert float(lovasz_softmax(wrong, target)) == pytest.approx(1.0, abs=1e-12)


def test_lovasz_grad_matches_jaccard_differences():
    gt = torch.tensor([1.0, 0.0, 1.0, 0.0, 0.0], dtype=torch.float64)
    foreground = frozenset({0, 2})
    jaccard = [jaccard_set_loss(frozenset(range(k)), foreground) for k in range(6)]
    expected = torch.tensor([jaccard[k] - jaccard[k - 1] for k in range(1, 6)], dtype=torch.float64)
    torch.testing.assert_close(lovasz_grad(gt), expected, rtol=0, atol=1e-12)
    # columns are independent classes
    both = lovasz_grad(torch.stack([gt, 1 - gt], dim=1))
    torch.testing.assert_close(both[:, 0], expected, rtol=0, atol=1e-12)


def test_lovasz_softmax_gradient_matches_finite_differences():
    probs, target = _random_case(7, batch=1, num_classes=3, h=3, w=3)
    probs = probs.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: lovasz_softmax(p, target), (probs,), eps=1e-7, atol=1e-6)


def test_lovasz_softmax_ignored_cells_get_no_gradient_and_do_not_change_the_loss():
    probs, target = _random_case(8, batch=2, num_classes=4, h=3, w=3, ignore_fraction=0.4)
    assert bool((target == 0).any())
    probs = probs.clone().requires_grad_(True)
    loss = lovasz_softmax(probs, target)
    loss.backward()
    ignored = (target == 0).unsqueeze(1).expand_as(probs)
    assert float(probs.grad[ignored].abs().max()) == 0.0
    assert float(probs.grad[~ignored].abs().max()) > 0.0
    changed = probs.detach().clone()
    changed[ignored] = 0.123
    assert float(lovasz_softmax(changed, target)) == pytest.approx(float(loss.detach()), abs=1e-12)


def test_lovasz_softmax_everything_ignored_returns_zero_with_gradient_path():
    probs = torch.rand(2, 3, 2, 2, requires_grad=True)
    target = torch.zeros(2, 2, 2, dtype=torch.int64)
    loss = lovasz_softmax(probs, target)
    assert float(loss.detach()) == 0.0
    assert loss.requires_grad
    loss.backward()
    assert probs.grad is not None and float(probs.grad.abs().max()) == 0.0


def test_lovasz_softmax_rejects_bad_shapes_and_ids():
    probs = torch.rand(1, 3, 2, 2)
    with pytest.raises(InputArrayError):
        lovasz_softmax(probs, torch.zeros(1, 2, 3, dtype=torch.int64))
    with pytest.raises(InputArrayError):
        lovasz_softmax(probs, torch.full((1, 2, 2), 5))
    with pytest.raises(InputArrayError):
        lovasz_softmax(probs, torch.zeros(1, 2, 2))  # float target
    with pytest.raises(ConfigError):
        lovasz_softmax(probs, torch.ones(1, 2, 2, dtype=torch.int64), classes="some")


def test_lovasz_softmax_explicit_class_list_skips_the_ignore_class():
    probs, target = _random_case(9, batch=1, num_classes=4, h=3, w=3)
    explicit = float(lovasz_softmax(probs, target, classes=[0, 1, 2, 3]))
    assert explicit == pytest.approx(float(lovasz_softmax(probs, target, classes="all")), abs=1e-12)


# --------------------------------------------------------------------------------------------------
# weighted cross-entropy


def test_weighted_cross_entropy_matches_hand_computed_value():
    # two labelled cells and one ignored; C = 3
    logits = torch.tensor([[[[0.0, 1.0, 5.0]], [[1.0, 0.0, 5.0]], [[2.0, 0.0, 5.0]]]], dtype=torch.float64)
    target = torch.tensor([[[1, 2, 0]]])  # cell 0 -> class 1, cell 1 -> class 2, cell 2 ignored
    weights = torch.tensor([0.0, 2.0, 0.5], dtype=torch.float64)
    # cell 0 logits (0, 1, 2): -log softmax_1 = log(e^0 + e^1 + e^2) - 1
    nll0 = math.log(1 + math.e + math.e**2) - 1.0
    # cell 1 logits (1, 0, 0): -log softmax_2 = log(e + 2) - 0
    nll1 = math.log(math.e + 2.0)
    expected = (2.0 * nll0 + 0.5 * nll1) / (2.0 + 0.5)
    got = weighted_cross_entropy(logits, target, weights)
    assert float(got) == pytest.approx(expected, abs=1e-12)
    reference = F.cross_entropy(logits, target, weight=weights, ignore_index=0)
    assert float(got) == pytest.approx(float(reference), abs=1e-12)


def test_weighted_cross_entropy_without_weights_is_plain_mean_over_labelled_cells():
    gen = torch.Generator().manual_seed(3)
    logits = torch.randn(2, 4, 3, 5, generator=gen)
    target = torch.randint(0, 4, (2, 3, 5), generator=gen)
    got = weighted_cross_entropy(logits, target)
    expected = F.cross_entropy(logits, target, ignore_index=0)
    assert float(got) == pytest.approx(float(expected), abs=1e-6)


def test_weighted_cross_entropy_everything_ignored_returns_zero_with_gradient_path():
    logits = torch.randn(1, 3, 2, 2, requires_grad=True)
    loss = weighted_cross_entropy(logits, torch.zeros(1, 2, 2, dtype=torch.int64), torch.ones(3))
    assert float(loss.detach()) == 0.0
    loss.backward()
    assert float(logits.grad.abs().max()) == 0.0


def test_weighted_cross_entropy_zero_weight_classes_only_returns_zero_not_nan():
    logits = torch.randn(1, 3, 2, 2, requires_grad=True)
    target = torch.full((1, 2, 2), 2, dtype=torch.int64)
    loss = weighted_cross_entropy(logits, target, torch.tensor([0.0, 1.0, 0.0]))
    assert float(loss.detach()) == 0.0
    loss.backward()
    assert torch.isfinite(logits.grad).all()


def test_weighted_cross_entropy_ignored_cells_get_no_gradient():
    gen = torch.Generator().manual_seed(4)
    logits = torch.randn(1, 3, 4, 4, generator=gen, requires_grad=True)
    target = torch.randint(0, 3, (1, 4, 4), generator=gen)
    weighted_cross_entropy(logits, target, torch.tensor([0.0, 1.0, 3.0])).backward()
    ignored = (target == 0).unsqueeze(1).expand_as(logits)
    assert float(logits.grad[ignored].abs().max()) == 0.0


def test_weighted_cross_entropy_half_precision_input_gives_float32_loss():
    logits = torch.randn(1, 3, 2, 2).to(torch.bfloat16)
    loss = weighted_cross_entropy(logits, torch.ones(1, 2, 2, dtype=torch.int64))
    assert loss.dtype == torch.float32


def test_weighted_cross_entropy_rejects_wrong_weight_length():
    with pytest.raises(InputArrayError):
        weighted_cross_entropy(torch.randn(1, 3, 2, 2), torch.ones(1, 2, 2, dtype=torch.int64), torch.ones(4))


# --------------------------------------------------------------------------------------------------
# SegmentationLoss


def test_segmentation_loss_is_ce_plus_weighted_lovasz_and_backpropagates():
    gen = torch.Generator().manual_seed(5)
    logits = torch.randn(2, 6, 4, 4, generator=gen, requires_grad=True)
    target = torch.randint(0, 6, (2, 4, 4), generator=gen)
    weights = torch.tensor([0.0, 1.0, 2.0, 0.5, 1.0, 1.5])
    loss_fn = SegmentationLoss(weights, lovasz_weight=0.5)
    total, parts = loss_fn(logits, target)
    with torch.no_grad():
        ce = weighted_cross_entropy(logits, target, weights)
        lov = lovasz_softmax(torch.softmax(logits, dim=1), target)
    assert float(parts["cross_entropy"]) == pytest.approx(float(ce), abs=1e-6)
    assert float(parts["lovasz"]) == pytest.approx(float(lov), abs=1e-6)
    assert float(total.detach()) == pytest.approx(float(ce) + 0.5 * float(lov), abs=1e-6)
    assert not parts["cross_entropy"].requires_grad
    total.backward()
    assert logits.grad is not None and float(logits.grad.abs().sum()) > 0


def test_segmentation_loss_weights_are_a_buffer_in_the_state_dict():
    loss_fn = SegmentationLoss([0.0, 1.0, 2.0])
    assert "weights" in loss_fn.state_dict()
    assert SegmentationLoss(None).weights is None
    with pytest.raises(ConfigError):
        SegmentationLoss(None, lovasz_weight=-1.0)


# --------------------------------------------------------------------------------------------------
# class weights and counts


def test_class_weights_inverse_on_simple_counts():
    w = class_weights([900, 10, 30], mode="inverse")
    # f = [0.25, 0.75] over labelled cells -> raw [4, 4/3] -> mean-normalised [1.5, 0.5]
    torch.testing.assert_close(w, torch.tensor([0.0, 1.5, 0.5]), rtol=0, atol=1e-6)
    assert w.dtype == torch.float32


def test_class_weights_inverse_sqrt_and_log_on_simple_counts():
    raw_sqrt = [1 / math.sqrt(0.25), 1 / math.sqrt(0.75)]
    mean = sum(raw_sqrt) / 2
    w = class_weights(np.array([5, 10, 30]), mode="inverse_sqrt")
    torch.testing.assert_close(
        w, torch.tensor([0.0, raw_sqrt[0] / mean, raw_sqrt[1] / mean]), atol=1e-6, rtol=0
    )
    raw_log = [1 / math.log(1.27), 1 / math.log(1.77)]
    mean = sum(raw_log) / 2
    w = class_weights(torch.tensor([5, 10, 30]), mode="log")
    torch.testing.assert_close(
        w, torch.tensor([0.0, raw_log[0] / mean, raw_log[1] / mean]), atol=1e-6, rtol=0
    )


def test_class_weights_eps_caps_the_inverse():
    w = class_weights([0, 1, 999], mode="inverse", eps=0.001)
    raw = [1 / (0.001 + 0.001), 1 / (0.999 + 0.001)]
    mean = sum(raw) / 2
    torch.testing.assert_close(w, torch.tensor([0.0, raw[0] / mean, raw[1] / mean]), atol=1e-5, rtol=0)


def test_class_weights_ignore_count_does_not_matter():
    a = class_weights([0, 10, 30, 60])
    b = class_weights([10**9, 10, 30, 60])
    torch.testing.assert_close(a, b)


def test_class_weights_absent_class_gets_zero_and_is_reported():
    with pytest.warns(UserWarning, match=r"\[2\]"):
        w = class_weights([100, 10, 0, 30], mode="inverse")
    assert float(w[2]) == 0.0 and float(w[0]) == 0.0
    assert float(w[[1, 3]].mean()) == pytest.approx(1.0, abs=1e-6)


def test_class_weights_rejects_bad_input():
    with pytest.raises(InputArrayError):
        class_weights([100, 0, 0])
    with pytest.raises(InputArrayError):
        class_weights([1, -1, 3])
    with pytest.raises(ConfigError):
        class_weights([1, 2, 3], mode="median")
    with pytest.raises(ConfigError):
        class_weights([1, 2, 3], eps=-1.0)


def test_count_labels_accumulates_torch_and_numpy_grids():
    grids = [
        torch.tensor([[0, 1], [1, 2]]),
        np.array([[2, 2], [0, 0]], dtype=np.uint8),
        torch.zeros(0, dtype=torch.int64),
    ]
    counts = count_labels(grids, num_classes=4)
    assert counts.tolist() == [3, 2, 3, 0]
    assert counts.dtype == torch.int64


def test_count_labels_rejects_ids_out_of_range():
    with pytest.raises(InputArrayError, match="labels\\[1\\]"):
        count_labels([torch.tensor([1]), torch.tensor([6])], num_classes=6)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_segmentation_loss_on_cuda_matches_cpu():
    gen = torch.Generator().manual_seed(6)
    logits = torch.randn(2, 6, 8, 8, generator=gen)
    target = torch.randint(0, 6, (2, 8, 8), generator=gen)
    loss_fn = SegmentationLoss(torch.tensor([0.0, 1.0, 2.0, 0.5, 1.0, 1.5]))
    cpu_total, _ = loss_fn(logits, target)
    cuda_total, _ = loss_fn.to("cuda")(logits.cuda(), target.cuda())
    assert cuda_total.device.type == "cuda"
    assert float(cuda_total) == pytest.approx(float(cpu_total), abs=1e-5)


# --------------------------------------------------------------------------------------------------
# focal cross-entropy


def test_focal_cross_entropy_matches_hand_computed_value_and_gamma_zero_is_plain():
    logits = torch.tensor([[[[0.0, 1.0, 5.0]], [[1.0, 0.0, 5.0]], [[2.0, 0.0, 5.0]]]], dtype=torch.float64)
    target = torch.tensor([[[1, 2, 0]]])
    weights = torch.tensor([0.0, 2.0, 0.5], dtype=torch.float64)
    p0 = math.e / (1 + math.e + math.e**2)  # cell 0, logits (0, 1, 2), class 1
    p1 = 1.0 / (math.e + 2.0)  # cell 1, logits (1, 0, 0), class 2
    gamma = 2.0
    expected = (2.0 * (1 - p0) ** gamma * -math.log(p0) + 0.5 * (1 - p1) ** gamma * -math.log(p1)) / 2.5
    got = weighted_cross_entropy(logits, target, weights, focal_gamma=gamma)
    assert float(got) == pytest.approx(expected, abs=1e-12)
    plain = weighted_cross_entropy(logits, target, weights)
    assert float(weighted_cross_entropy(logits, target, weights, focal_gamma=0.0)) == float(plain)


def test_focal_cross_entropy_gradient_matches_finite_differences():
    gen = torch.Generator().manual_seed(8)
    logits = torch.randn(1, 4, 3, 3, generator=gen, dtype=torch.float64, requires_grad=True)
    target = torch.randint(0, 4, (1, 3, 3), generator=gen)
    weights = torch.tensor([0.0, 1.0, 2.0, 0.5], dtype=torch.float64)
    assert torch.autograd.gradcheck(
        lambda z: weighted_cross_entropy(z, target, weights, focal_gamma=1.5), (logits,), atol=1e-8
    )


def test_focal_cross_entropy_leaves_confident_cells_out():
    # class 1 at p = 0.99 counts (0.01)^2 = 1e-4 of its cross-entropy, at p = 0.5 a quarter
    logits = torch.tensor(
        [[[[-60.0, -60.0]], [[math.log(99.0), 0.0]], [[0.0, 0.0]]]], dtype=torch.float64
    )  # [batch, class (ignore, 1, 2), 1, 2]
    target = torch.tensor([[[1, 1]]])
    per_cell = torch.tensor([-math.log(0.99) * 1e-4, -math.log(0.5) * 0.25], dtype=torch.float64)
    got = weighted_cross_entropy(logits, target, focal_gamma=2)
    assert float(got) == pytest.approx(float(per_cell.mean()), rel=1e-9)


def test_focal_gamma_must_be_a_finite_number_at_least_zero():
    logits, target = torch.randn(1, 3, 2, 2), torch.ones(1, 2, 2, dtype=torch.int64)
    for bad in (-1.0, math.nan, math.inf, True, "2"):
        with pytest.raises(ConfigError, match="focal_gamma"):
            weighted_cross_entropy(logits, target, focal_gamma=bad)
        with pytest.raises(ConfigError, match="focal_gamma"):
            SegmentationLoss(focal_gamma=bad)
    assert SegmentationLoss(focal_gamma=2).focal_gamma == 2.0


# --------------------------------------------------------------------------------------------------
# weight classes: raw classes that score as their class but weigh by their own frequency


def test_cross_entropy_with_weight_targets_matches_hand_computed_value():
    # the hand-computed cells of test_weighted_cross_entropy_matches_hand_computed_value; cell 0 (class 1)
    # now weighs as weight class 3 (weight 6), cell 1 as its own class 2 (weight 0.5)
    logits = torch.tensor([[[[0.0, 1.0, 5.0]], [[1.0, 0.0, 5.0]], [[2.0, 0.0, 5.0]]]], dtype=torch.float64)
    target = torch.tensor([[[1, 2, 0]]])
    weight_target = torch.tensor([[[3, 2, 0]]])
    weights = torch.tensor([0.0, 2.0, 0.5, 6.0], dtype=torch.float64)
    nll0 = math.log(1 + math.e + math.e**2) - 1.0
    nll1 = math.log(math.e + 2.0)
    expected = (6.0 * nll0 + 0.5 * nll1) / (6.0 + 0.5)
    got = weighted_cross_entropy(logits, target, weights, weight_target=weight_target)
    assert float(got) == pytest.approx(expected, abs=1e-12)
    # weight targets equal to the targets give the plain class-weighted loss
    same = weighted_cross_entropy(logits, target, weights, weight_target=target)
    assert float(same) == pytest.approx(float(weighted_cross_entropy(logits, target, weights[:3])), abs=1e-12)


def test_segmentation_loss_scores_weight_classes_as_their_class_in_both_terms():
    gen = torch.Generator().manual_seed(9)
    logits = torch.randn(2, 4, 3, 5, generator=gen, dtype=torch.float64, requires_grad=True)
    extended = torch.randint(0, 6, (2, 3, 5), generator=gen)  # 4 and 5: weight classes of classes 3 and 1
    weights = torch.tensor([0.0, 1.0, 2.0, 0.5, 4.0, 3.0], dtype=torch.float64)
    loss_fn = SegmentationLoss(weights, lovasz_weight=0.7, weight_classes=[3, 1])
    total, parts = loss_fn(logits, extended)
    folded = torch.tensor([0, 1, 2, 3, 3, 1])[extended]
    per_cell_w = weights[extended]  # oracle: explicit per-cell weights
    nll = -F.log_softmax(logits, dim=1).gather(1, folded[:, None])[:, 0]
    labelled = folded > 0
    ce = (per_cell_w * nll)[labelled].sum() / per_cell_w[labelled].sum()
    lov = lovasz_softmax(torch.softmax(logits, dim=1), folded)
    assert float(parts["cross_entropy"]) == pytest.approx(float(ce), abs=1e-12)
    assert float(parts["lovasz"]) == pytest.approx(float(lov), abs=1e-12)
    assert float(total) == pytest.approx(float(ce + 0.7 * lov), abs=1e-12)
    assert torch.autograd.gradcheck(lambda z: loss_fn(z, extended)[0], (logits,), atol=1e-8)


def test_weight_classes_need_matching_weights_targets_and_logits():
    with pytest.raises(ConfigError, match="weight_classes"):
        SegmentationLoss(None, weight_classes=[1])
    with pytest.raises(ConfigError, match="weight_classes"):
        SegmentationLoss([0.0, 1.0, 1.0, 2.0], weight_classes=[3])  # C = 3: class 3 does not exist
    for bad in ([-1], [True], [1.5]):
        with pytest.raises(ConfigError, match="weight_classes"):
            SegmentationLoss([0.0, 1.0, 1.0, 2.0], weight_classes=bad)
    loss_fn = SegmentationLoss([0.0, 1.0, 1.0, 2.0], weight_classes=[2])
    with pytest.raises(InputArrayError, match="target"):
        loss_fn(torch.randn(1, 3, 2, 2), torch.full((1, 2, 2), 4))
    with pytest.raises(InputArrayError, match="class channels"):
        loss_fn(torch.randn(1, 4, 2, 2), torch.ones(1, 2, 2, dtype=torch.int64))
    with pytest.raises(InputArrayError, match="weights"):
        weighted_cross_entropy(
            torch.randn(1, 3, 2, 2),
            torch.ones(1, 2, 2, dtype=torch.int64),
            torch.ones(2),
            weight_target=torch.ones(1, 2, 2, dtype=torch.int64),
        )
    assert "weight_classes=[2]" in repr(loss_fn)


def test_weight_classes_keep_an_ignore_id_outside_the_classes_and_stay_out_of_the_state_dict():
    gen = torch.Generator().manual_seed(10)
    logits = torch.randn(1, 3, 2, 3, generator=gen, dtype=torch.float64)
    extended = torch.tensor([[[1, 3, 255], [2, 255, 3]]])  # 3: a weight class of class 2; 255 ignored
    loss_fn = SegmentationLoss([1.0, 1.0, 0.5, 2.0], ignore_index=255, weight_classes=[2])
    _, parts = loss_fn(logits, extended)
    folded = torch.tensor([[[1, 2, 255], [2, 255, 2]]])
    per_cell = torch.tensor([[[1.0, 2.0, 0.0], [0.5, 0.0, 2.0]]], dtype=torch.float64)
    nll = -F.log_softmax(logits, dim=1).gather(1, folded.clamp_max(2)[:, None])[:, 0]
    expected = (per_cell * nll).sum() / per_cell.sum()
    assert float(parts["cross_entropy"]) == pytest.approx(float(expected), abs=1e-12)
    lov = lovasz_softmax(torch.softmax(logits, dim=1), folded, ignore_index=255)
    assert float(parts["lovasz"]) == pytest.approx(float(lov), abs=1e-12)
    assert "fold" not in loss_fn.state_dict() and "weights" in loss_fn.state_dict()
