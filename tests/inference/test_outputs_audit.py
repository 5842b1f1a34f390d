"""What ``sphnet segment`` and ``sphnet robustness`` leave in an output folder after a second run, and how
robustness treats the simulated tilt sweep beside scans that are not simulated (real scans)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sphnet.cli import main
from sphnet.errors import ConfigError
from sphnet.experiments import SWEEPS, run_robustness
from sphnet.inference import API_CONFIG, Segmenter, segment_files

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def segmenter(tiny_checkpoint) -> Segmenter:
    """An untrained sphnet_tiny at bandwidth 8 (the five classes of sphnet5)."""
    return Segmenter.from_checkpoint(tiny_checkpoint())


@pytest.fixture(scope="module")
def simulated(simulated_dataset) -> Path:
    """A 2-scan simulated vlp16 dataset in the SemanticKITTI layout (seed 3)."""
    return simulated_dataset(["vlp16"], scans=2, seed=3)


@pytest.fixture
def unsimulated(simulated: Path, tmp_path: Path) -> Path:
    """The simulated scans and labels without the simulator's ``sensor.yaml``: what real SemanticKITTI
    scans look like to sphnet (nothing says which scenes they show)."""
    root = tmp_path / "real-like"
    for sub in ("velodyne", "labels"):
        shutil.copytree(simulated / "sequences" / "00" / sub, root / "sequences" / "00" / sub)
    return root


def test_a_class_id_run_into_the_api_layout_removes_the_raw_id_config_of_an_earlier_run(
    segmenter: Segmenter, simulated: Path, tmp_path: Path
) -> None:
    out = tmp_path / "pred"
    raw = segment_files(segmenter, [simulated], out, ply=False, png=False)
    assert {r.label_ids for r in raw} == {"semantickitti"} and (out / API_CONFIG).is_file()
    again = segment_files(segmenter, [simulated], out, label_ids="class", ply=False, png=False)
    words = np.fromfile(again[0].label_path, dtype=np.uint32)
    assert words.max() <= 5  # class ids now: the api config (a map of raw ids) must not describe them
    assert not (out / API_CONFIG).exists()
    segment_files(segmenter, [simulated], out, ply=False, png=False)  # raw ids again: the config again
    assert (out / API_CONFIG).is_file()


def test_robustness_refuses_a_named_tilt_sweep_beside_scans_that_are_not_simulated(
    segmenter: Segmenter,
    tiny_checkpoint,
    unsimulated: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(ConfigError, match="tilt sweep simulates"):
        run_robustness(segmenter, [unsimulated], sweeps=["tilt", "noise"], max_scans=1)
    out = tmp_path / "rob"
    argv = ["robustness", "--model", str(tiny_checkpoint()), str(unsimulated), "--out", str(out)]
    assert main([*argv, "--sweeps", "tilt,noise", "--max-scans", "1", "--quiet", "--threads", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tilt" in err and "without DATA" in err
    assert not out.exists()


def test_robustness_of_all_sweeps_skips_tilt_beside_unsimulated_scans_so_every_clean_level_agrees(
    segmenter: Segmenter, unsimulated: Path
) -> None:
    report = run_robustness(segmenter, [unsimulated], max_scans=1)
    names = [s.sweep.name for s in report.sweeps]
    assert names == [n for n in SWEEPS if n != "tilt"] and list(report.skipped_sweeps) == ["tilt"]
    assert "Skipped (tilt)" in report.to_markdown()
    data = report.to_dict()
    assert "tilt" in data["skipped_sweeps"] and "tilt" not in data["sweeps"]
    clean = [
        rows[SWEEPS[name].levels.index(SWEEPS[name].clean)]
        for name, sweep in data["sweeps"].items()
        for rows in sweep["lines"].values()
    ]
    assert len({(r["point_miou"], r["points"]) for r in clean}) == 1


def test_robustness_written_again_with_fewer_sweeps_leaves_no_plot_of_the_earlier_run(
    segmenter: Segmenter, simulated: Path, tmp_path: Path
) -> None:
    out = tmp_path / "rob"
    run_robustness(segmenter, [simulated], max_scans=1, sweeps=["noise", "dropout"]).write(out)
    assert (out / "dropout.png").is_file()
    paths = run_robustness(segmenter, [simulated], max_scans=1, sweeps=["noise"]).write(out)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths)
    assert list(json.loads((out / "metrics.json").read_text())["sweeps"]) == ["noise"]


def test_segment_png_title_is_not_cut_off_at_the_picture_edges(
    segmenter: Segmenter, simulated: Path, tmp_path: Path
) -> None:
    from PIL import Image

    scan = tmp_path / "scan-000000-front-left.bin"
    shutil.copy(simulated / "sequences/00/velodyne/000000.bin", scan)
    (written,) = segment_files(segmenter, [scan], tmp_path / "out", ply=False)
    grey = np.asarray(Image.open(written.png_path).convert("L"))
    title_band = grey[:60]  # the figure title, above the first panel's own title
    assert title_band.min() < 128  # the title is drawn
    assert title_band[:, :3].min() == 255 and title_band[:, -3:].min() == 255  # and whole
