"""The bundled model's logits and labels on the demo's scans are pinned: refactors must not change what
users get.

The fixture ``tests/fixtures/sphnet_small_sim_demo_pinned.npz`` holds, for one simulated scan of each demo
case (seen HDL-64E, unseen OS1-64, HDL-64E pitched 12 deg; urban scene, seed 7, as ``sphnet demo``), the cell
logits `[C, H, W]` (float16) of the bundled ``sphnet_small_sim`` model, its labels `[N]` with kNN refinement,
and a SHA-256 of the simulated points (so a change of the simulator is told apart from a change of the
inference path).

Why tolerances and not equality: the simulated points, the binning and the kNN vote are the same on every
CPU, but the network's float32 convolutions and FFTs are not. The fixture written on a 2-core Intel Xeon
failed on a 2-core AMD EPYC (AVX2) with the same points and code (at the commit that wrote it as at later
ones): 14 of the OS1-64 scan's 1,090 occupied cells changed class, which needs logit changes of up to 0.10,
and through the kNN vote of the points that lost their cell 1.1 % of its labels (one point of each HDL-64E
scan). On one machine, float64 and two threads move the logits by less than 4e-6. A refactor that changes
the network or the decoding moves logits by far more than these bounds and flips cells whose decision is not
close.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import torch

from sphnet.data.datasets import open_dataset
from sphnet.data.sensors import Mount, load_sensor
from sphnet.data.simulate import write_dataset

FIXTURE = Path(__file__).parents[1] / "fixtures" / "sphnet_small_sim_demo_pinned.npz"
CASES = (("seen", "hdl64e", 0.0), ("unseen", "os1_64", 0.0), ("tilted", "hdl64e", 12.0))
LOGIT_MAX_CHANGE = 0.25  # largest change of any logit: CPU differences seen so far reach 0.10
LOGIT_MEDIAN_CHANGE = 0.01  # typical change, over all and over occupied cells (float16 storage: about 1e-3)
CLOSE_CALL = 0.25  # a cell may change class where its pinned logits of the two lay this close (seen: 0.10)
CELLS_CHANGED = 0.03  # at most this share of the occupied cells may change class (seen: 14 of 1,090)
LABEL_AGREEMENT = 0.97  # share of points whose label must equal the pinned one (across CPUs seen: 0.989)


def demo_scans(folder: str | Path) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(case, points [N, 3] float32, labels [N]) of one demo scan per case, simulated into ``folder``."""
    profiles = [load_sensor(sensor) for _, sensor, _ in CASES]
    mounts = [Mount.for_sensor(p, pitch=pitch) for p, (_, _, pitch) in zip(profiles, CASES, strict=True)]
    write_dataset(folder, profiles, scene="urban", scans=1, seed=7, mounts=mounts, progress=False)
    dataset = open_dataset("simulated", folder)
    return [(CASES[i][0], dataset[i].points, dataset[i].labels) for i in range(len(CASES))]


def predict(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell logits `[C, H, W]` float32, labels `[N]` uint8 and occupancy `[H, W]` bool of the bundled
    ``sphnet_small_sim`` model with kNN refinement, on the CPU."""
    from sphnet.inference import Segmenter
    from sphnet.weights import bundled_weights_path

    segmenter = Segmenter.from_checkpoint(bundled_weights_path("sphnet_small_sim"), decoder="knn")
    with torch.inference_mode():
        logits = segmenter.model(segmenter.projection.encode(torch.from_numpy(points)).input[None])[0]
    prediction = segmenter.predict(points)
    return logits.float().numpy(), prediction.labels, prediction.occupancy


@pytest.fixture(scope="module")
def scans(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[str, np.ndarray, np.ndarray]]:
    return demo_scans(tmp_path_factory.mktemp("demo-scans"))


@pytest.fixture(scope="module")
def predictions(scans, one_torch_thread_for_module) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    return {name: predict(points) for name, points, _ in scans}


def test_simulated_demo_scans_are_the_pinned_ones(scans):
    pinned = np.load(FIXTURE)
    for name, points, _ in scans:
        digest = np.frombuffer(hashlib.sha256(points.tobytes()).digest(), np.uint8)
        assert np.array_equal(digest, pinned[f"{name}_points_sha"]), f"{name}: the simulator changed"


def test_bundled_model_logits_equal_the_pinned_ones_within_cpu_rounding(predictions):
    pinned = np.load(FIXTURE)
    for name, (logits, _, occupied) in predictions.items():
        expected = pinned[f"{name}_logits"].astype(np.float32)
        assert logits.shape == expected.shape
        change = np.abs(logits - expected)
        assert change.max() <= LOGIT_MAX_CHANGE, f"{name}: a logit moved by {change.max():.3f}"
        for where, values in (("cells", change), ("occupied cells", change[:, occupied])):
            median = float(np.median(values))
            assert median <= LOGIT_MEDIAN_CHANGE, f"{name}: median logit change over {where} {median:.4f}"


def test_bundled_model_changes_only_few_and_close_cell_decisions(predictions):
    """A cell may take another class than the pinned one only where the pinned logits of the two classes
    lay within ``CLOSE_CALL`` of each other, and few occupied cells may."""
    pinned = np.load(FIXTURE)
    for name, (logits, _, occupied) in predictions.items():
        expected = pinned[f"{name}_logits"].astype(np.float32)[1:]  # class 0 (ignore) never wins
        now = logits[1:].argmax(axis=0)
        before = expected.argmax(axis=0)
        gap = np.take_along_axis(expected, before[None], 0)[0] - np.take_along_axis(expected, now[None], 0)[0]
        far = gap > CLOSE_CALL
        assert not far.any(), f"{name}: {int(far.sum())} cells changed a decision that was not close"
        changed = int((now != before)[occupied].sum())
        assert changed <= CELLS_CHANGED * occupied.sum(), f"{name}: {changed} occupied cells changed class"


def test_bundled_model_labels_equal_the_pinned_labels_but_for_close_calls(predictions):
    pinned = np.load(FIXTURE)
    for name, (_, labels, _) in predictions.items():
        expected = pinned[name]
        assert labels.shape == expected.shape
        agree = float((labels == expected).mean())
        assert agree >= LABEL_AGREEMENT, f"{name}: only {agree:.2%} of the labels equal the pinned ones"


if __name__ == "__main__":
    # Rewrite the fixture (only after a deliberate change of the simulator or the bundled model, never to
    # make a refactor pass):
    #   OMP_NUM_THREADS=1 .venv/bin/python tests/inference/test_bundled_model_pinned.py
    import tempfile

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        pinned: dict[str, np.ndarray] = {}
        for name, points, _ in demo_scans(tmp):
            logits, labels, _ = predict(points)
            pinned[name] = labels
            pinned[f"{name}_logits"] = logits.astype(np.float16)
            pinned[f"{name}_points_sha"] = np.frombuffer(hashlib.sha256(points.tobytes()).digest(), np.uint8)
    np.savez_compressed(FIXTURE, **pinned)
    print(f"wrote {FIXTURE}")
