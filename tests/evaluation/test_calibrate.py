"""Logit offsets (:mod:`sphnet.evaluation.calibrate`): the fit against a direct argmax oracle, the
checkpoint entry, the Segmenter and the exports that add them, and ``sphnet calibrate``.

The oracle of the fit is :class:`sphnet.evaluation.ConfusionMatrix` over ``argmax(scores + offsets)``
computed directly for every grid value of every class, not the fit's binned counts.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from sphnet.checkpoint import export_weights, load_checkpoint, logit_offsets
from sphnet.cli import main
from sphnet.data.datasets import open_dataset
from sphnet.errors import CheckpointError, ConfigError, InputArrayError
from sphnet.evaluation import ConfusionMatrix
from sphnet.evaluation.calibrate import calibrate, fit_logit_offsets
from sphnet.export import export_model
from sphnet.inference import Segmenter
from sphnet.models import create_model

pytestmark = pytest.mark.usefixtures("one_torch_thread")

GRID = (-2.0, 2.0, 0.1)


def _direct_miou(
    scores: torch.Tensor, targets: torch.Tensor, offsets: torch.Tensor, ignore_index: int = 0
) -> float:
    shifted = scores.double() + offsets.double()
    shifted[:, ignore_index] = -math.inf
    cm = ConfusionMatrix(scores.shape[1], ignore_index=ignore_index)
    cm.update(shifted.argmax(dim=1), targets)
    return cm.miou()


def _biased_problem(seed: int, points: int = 600, classes: int = 5) -> tuple[torch.Tensor, torch.Tensor]:
    """Noisy scores of known targets, class 2 rare and over-scored by 1.2 (what class weights do)."""
    g = torch.Generator().manual_seed(seed)
    weights = torch.tensor([0.05, 0.3, 0.05, 0.35, 0.25])[:classes]
    targets = torch.multinomial(weights, points, replacement=True, generator=g)
    scores = 1.5 * torch.nn.functional.one_hot(targets, classes).float()
    scores += torch.randn(points, classes, generator=g)
    scores[:, 2] += 1.2
    return scores, targets


@pytest.mark.parametrize(
    "seed, ties, ignore_index", [(0, False, 0), (1, False, 3), (2, True, 0), (3, True, 2)]
)
def test_fit_is_a_coordinatewise_optimum_of_the_direct_argmax_miou(
    seed: int, ties: bool, ignore_index: int
) -> None:
    scores, targets = _biased_problem(seed)
    step = 0.1
    if ties:  # scores and grid in quarters, exact in floating point: many exact ties at some offset
        scores, step = torch.round(scores * 4) / 4, 0.25
    grid_spec = (-2.0, 2.0, step)
    fit = fit_logit_offsets(scores, targets, grid=grid_spec, ignore_index=ignore_index)
    offsets = torch.tensor(fit.offsets, dtype=torch.float64)
    direct = _direct_miou(scores, targets, offsets, ignore_index)
    assert fit.miou_after == pytest.approx(direct, abs=1e-12)
    assert fit.miou_before == pytest.approx(
        _direct_miou(scores, targets, 0 * offsets, ignore_index), abs=1e-12
    )
    grid = np.round(np.arange(-2.0, 2.0 + 1e-9, step), 10)
    for c in [c for c in range(5) if c != ignore_index]:
        for v in grid:
            moved = offsets.clone()
            moved[c] = float(v)
            assert _direct_miou(scores, targets, moved, ignore_index) <= fit.miou_after + 1e-12, (c, v)
    assert fit.offsets[ignore_index] == 0.0
    assert all(any(abs(o - v) < 1e-9 for v in grid) for o in fit.offsets)


def test_fit_undoes_a_known_over_scoring_that_hides_a_perfect_classifier() -> None:
    # scores 3 on the true class, +-0.2 noise, and class 2 raised by 3.5: every point is called 2 until
    # its offset is below -0.9 (then all right, down to -6); the grid reaches -2
    g = torch.Generator().manual_seed(3)
    targets = torch.randint(1, 5, (2000,), generator=g)
    scores = 3.0 * torch.nn.functional.one_hot(targets, 5).float() + 0.1 * torch.randn(2000, 5, generator=g)
    scores[:, 2] += 3.5
    fit = fit_logit_offsets(scores, targets, grid=GRID)
    assert fit.miou_before < 0.3 and fit.miou_after == 1.0
    assert fit.offsets[2] - max(fit.offsets[c] for c in (1, 3, 4)) <= -0.9
    assert fit.iou_after == (1.0, 1.0, 1.0, 1.0)


def test_fit_leaves_a_well_calibrated_model_alone_and_skips_ignored_entries() -> None:
    targets = torch.tensor([1, 2, 3, 0, 0] * 40)
    scores = 4.0 * torch.nn.functional.one_hot(targets, 4).float()
    scores[targets == 0] = torch.tensor([0.0, 0.0, 9.0, 0.0])  # ignored entries would pull towards 2
    fit = fit_logit_offsets(scores, targets, grid=GRID)
    assert fit.offsets == (0.0, 0.0, 0.0, 0.0) and fit.miou_before == fit.miou_after == 1.0
    assert fit.samples == 120 and fit.sweeps == 1


def test_fit_refuses_what_it_cannot_fit() -> None:
    scores, targets = _biased_problem(0, points=20)
    with pytest.raises(InputArrayError, match=r"scores: expected \[M, K\]"):
        fit_logit_offsets(scores[:, :1], targets)
    with pytest.raises(InputArrayError, match="integer class ids"):
        fit_logit_offsets(scores, targets.float())
    with pytest.raises(InputArrayError, match="nothing labelled"):
        fit_logit_offsets(scores, torch.zeros(20, dtype=torch.int64))
    with pytest.raises(InputArrayError, match=r"class ids in 0\.\.4"):
        fit_logit_offsets(scores, torch.full((20,), 7))
    bad = scores.clone()
    bad[3, 1] = math.nan
    with pytest.raises(InputArrayError, match="finite"):
        fit_logit_offsets(bad, targets)
    with pytest.raises(ConfigError, match="lowest <= 0 <= highest"):
        fit_logit_offsets(scores, targets, grid=(0.5, 2.0, 0.1))
    with pytest.raises(ConfigError, match="max_class_loss"):
        fit_logit_offsets(scores, targets, max_class_loss=-0.1)
    with pytest.raises(ConfigError, match="max_sweeps"):
        fit_logit_offsets(scores, targets, max_sweeps=0)


def test_fit_trades_no_class_away_beyond_max_class_loss() -> None:
    # 30 points of class 1, scored as right as wrong; 300 of class 2, of which 100 look like class 1: the
    # mIoU alone gains by never calling 1 (its IoU 0.2 -> 0, class 2's 0.5 -> 1)
    targets = torch.tensor([1] * 30 + [2] * 300)
    scores = torch.zeros(330, 3)
    scores[:15, 1], scores[15:30, 2] = 1.0, 1.0
    scores[30:130, 1], scores[130:, 2] = 1.0, 1.0
    free = fit_logit_offsets(scores, targets, grid=GRID, max_class_loss=1.0)
    assert free.iou_after[0] == 0.0 and free.miou_after > free.miou_before
    guarded = fit_logit_offsets(scores, targets, grid=GRID)
    assert guarded.iou_before[0] > 0.1 and guarded.iou_after[0] >= guarded.iou_before[0] - 0.02
    assert guarded.miou_after >= guarded.miou_before
    looser = fit_logit_offsets(scores, targets, grid=GRID, max_class_loss=0.2)
    assert looser.iou_after[0] == 0.0  # 0.2 of IoU is more than class 1 has: the trade is allowed


# ---------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sim_root(simulated_dataset) -> Path:
    return simulated_dataset(["vlp16"], scans=2, seed=11)


@pytest.fixture(scope="module")
def calibrated(tiny_checkpoint, tmp_path_factory: pytest.TempPathFactory) -> Path:
    offsets = [0.0, -1.0, 0.5, 2.0, 0.0, -0.25]
    return tiny_checkpoint(tmp_path_factory.mktemp("cal") / "cal.pt", calibration={"offsets": offsets})


def test_checkpoint_offsets_load_and_survive_export_and_old_checkpoints_have_none(
    tiny_checkpoint, calibrated: Path, tmp_path: Path
) -> None:
    assert logit_offsets(load_checkpoint(tiny_checkpoint())) is None
    expected = torch.tensor([0.0, -1.0, 0.5, 2.0, 0.0, -0.25])
    torch.testing.assert_close(logit_offsets(load_checkpoint(calibrated)), expected)
    export_weights(calibrated, tmp_path / "copy.pt")
    torch.testing.assert_close(logit_offsets(load_checkpoint(tmp_path / "copy.pt")), expected)
    described = Segmenter.from_checkpoint(calibrated).describe()
    assert "; logit offsets -1.00 +0.50 +2.00 +0.00 -0.25)" in described
    assert "logit offsets" not in Segmenter.from_checkpoint(calibrated, calibrated=False).describe()


@pytest.mark.parametrize("offsets", [[0.0, 1.0], [0.0, 1.0, 2.0, 3.0, 4.0, math.inf], "none", [True] * 6])
def test_checkpoint_offsets_of_the_wrong_form_are_refused_naming_the_field(
    tiny_checkpoint, tmp_path: Path, offsets: object
) -> None:
    path = tiny_checkpoint(tmp_path / "bad.pt", calibration={"offsets": offsets})
    with pytest.raises(CheckpointError, match=r"bad\.pt: field 'calibration\.offsets': expected 6 finite"):
        Segmenter.from_checkpoint(path)


@pytest.mark.parametrize("decoder", ["head", "knn"])
def test_segmenter_adds_the_offsets_to_what_its_decoder_reads(
    tiny_checkpoint, tmp_path: Path, sim_root: Path, decoder: str
) -> None:
    name = "sphnet_hr_tiny" if decoder == "head" else "sphnet_tiny"
    torch.manual_seed(0)
    base = tiny_checkpoint(
        tmp_path / "base.pt", model={"name": name, "kwargs": {}}, state_dict=create_model(name).state_dict()
    )
    offsets = [0.0, 0.3, -0.2, 0.1, 0.0, 0.05]
    ckpt = load_checkpoint(base)
    ckpt["calibration"] = {"offsets": offsets}
    export_weights(ckpt, tmp_path / "cal.pt")
    sample = open_dataset("simulated", sim_root)[0]
    raw = Segmenter.from_checkpoint(tmp_path / "cal.pt", decoder=decoder, calibrated=False)
    cal = Segmenter.from_checkpoint(tmp_path / "cal.pt", decoder=decoder)
    assert raw.logit_offsets is None
    _, raw_scores, raw_targets = raw.predict_scores(sample.points, sample.labels)
    prediction, scores, targets = cal.predict_scores(sample.points, sample.labels)
    torch.testing.assert_close(scores, raw_scores + torch.tensor(offsets), rtol=0, atol=1e-6)
    assert not scores.is_inference() and not targets.is_inference()  # the caller may change them in place
    assert torch.equal(targets, raw_targets)
    if decoder == "head":  # one score per point, the points' labels
        assert scores.shape == (len(sample.points), 6)
        assert torch.equal(targets, torch.as_tensor(sample.labels, dtype=torch.int64))
        expected = scores[:, 1:].argmax(dim=1) + 1
        assert np.array_equal(prediction.labels, expected.numpy())
    else:  # one score per cell, the cells' targets
        assert scores.shape == (prediction.cell_labels.size, 6)
        assert np.array_equal(targets.numpy(), prediction.cell_target.reshape(-1))
    assert np.array_equal(prediction.cell_labels, cal.predict(sample.points).cell_labels)
    with pytest.raises(ConfigError, match="needs the points' labels"):
        cal.predict_scores(sample.points, None)


def test_segmenter_refuses_offsets_that_do_not_fit_its_taxonomy(tiny_checkpoint) -> None:
    seg = Segmenter.from_checkpoint(tiny_checkpoint())
    with pytest.raises(ConfigError, match="logit_offsets: expected 6 finite numbers"):
        Segmenter(seg.model, seg.projection, logit_offsets=[0.0, 1.0])


@pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated")
def test_torchscript_export_of_a_calibrated_checkpoint_adds_the_offsets(
    tiny_checkpoint, calibrated: Path, tmp_path: Path
) -> None:
    plain = export_model(tiny_checkpoint(), tmp_path / "plain.ts", "torchscript")
    shifted = export_model(calibrated, tmp_path / "cal.ts", "torchscript")
    x = torch.rand(1, 2, 16, 16)
    with torch.no_grad():
        a = torch.jit.load(io.BytesIO(plain.path.read_bytes()))(x)
        b = torch.jit.load(io.BytesIO(shifted.path.read_bytes()))(x)
    offsets = torch.tensor([0.0, -1.0, 0.5, 2.0, 0.0, -0.25])
    torch.testing.assert_close(b, a + offsets[:, None, None], rtol=0, atol=1e-5)
    assert json.loads(shifted.metadata.read_text())["logit_offsets"] == offsets.tolist()
    assert json.loads(plain.metadata.read_text())["logit_offsets"] is None


def test_calibrate_fits_the_scores_the_segmenter_gives(tiny_checkpoint, sim_root: Path) -> None:
    seg = Segmenter.from_checkpoint(tiny_checkpoint(), decoder="cell")
    result = calibrate(seg, [sim_root], dataset="simulated", per_scan=40)  # of 50-80 labelled cells
    assert result.scans == 2 and result.decoder == "cell" and result.fit.samples == 80
    assert result.fit.miou_after >= result.fit.miou_before
    entry = result.entry()
    assert entry["offsets"] == list(result.fit.offsets) and entry["data"] == [str(sim_root)]
    table = result.to_markdown()
    assert "| person |" in table and "**mIoU**" in table and "decoder cell" in table
    with_offsets = Segmenter(seg.model, seg.projection, decoder="cell", logit_offsets=result.fit.offsets)
    with pytest.raises(ConfigError, match="calibrated=False"):
        calibrate(with_offsets, [sim_root], dataset="simulated")


def test_calibrate_passes_max_class_loss_to_the_fit_and_checks_its_options_first(
    tiny_checkpoint, sim_root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from sphnet.evaluation import calibrate as module

    seen = {}
    fit = module.fit_logit_offsets

    def spy(*args: object, **kwargs: object) -> object:
        seen.update(kwargs)
        return fit(*args, **kwargs)

    monkeypatch.setattr(module, "fit_logit_offsets", spy)
    seg = Segmenter.from_checkpoint(tiny_checkpoint(), decoder="cell")
    result = calibrate(seg, [sim_root], dataset="simulated", max_class_loss=0.5)
    assert seen["max_class_loss"] == 0.5 and result.entry()["max_class_loss"] == 0.5
    seen.clear()
    for bad in ({"max_class_loss": 5.0}, {"max_scans": 0}, {"per_scan": 0}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            calibrate(seg, [sim_root], dataset="simulated", **bad)
    assert not seen  # refused before any scan was scored


def test_cli_calibrate_writes_a_checkpoint_that_evaluate_scores_better(
    tiny_checkpoint, sim_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source, out = tiny_checkpoint(), tmp_path / "cal.pt"
    args = ["--dataset", "simulated", "--quiet", "--no-knn"]
    assert main(["calibrate", str(sim_root), "--model", str(source), "--out", str(out), *args]) == 0
    printed = capsys.readouterr().out
    assert "Logit offsets fitted on" in printed and f"wrote {out}" in printed
    entry = load_checkpoint(out)["calibration"]
    assert len(entry["offsets"]) == 6 and entry["decoder"] == "cell" and entry["scans"] == 2
    scores = {}
    for name, model in (("before", source), ("after", out)):
        folder = tmp_path / name
        assert main(["evaluate", str(sim_root), "--model", str(model), "--out", str(folder), *args]) == 0
        report = json.loads((folder / "metrics.json").read_text())
        scores[name] = report["combined"]["overall"]["cell"]["miou"]
    assert scores["after"] == pytest.approx(entry["miou_after"], abs=1e-9)  # fitted on every labelled cell
    assert scores["after"] >= scores["before"]
    capsys.readouterr()
    assert main(["calibrate", str(sim_root), "--model", str(out), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is the checkpoint being read" in err[0]
    loose = tmp_path / "loose.pt"
    command = ["calibrate", str(sim_root), "--model", str(source), "--out", str(loose), "--max-class-loss"]
    assert main([*command, "100", *args]) == 0
    assert load_checkpoint(loose)["calibration"]["max_class_loss"] == 1.0
    with pytest.raises(SystemExit):  # argparse: one usage line, exit 2
        main([*command, "150", *args])
