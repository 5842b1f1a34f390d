"""Audit of the documented export, simulate and Python API paths: each test pins a property a user relies on.

- a ``pt2`` export runs as docs/export.md says (``torch.export.load(OUT).module()``), without ``no_grad``;
- ``sphnet export`` refuses to write over the checkpoint it exports, and refuses a checkpoint whose model
  cannot be rebuilt in every format (the inference checkpoint included), writing nothing;
- ``sphnet simulate`` refuses randomisation ranges that no draw of the run would use, instead of ignoring
  them.
"""

from __future__ import annotations

import io
from pathlib import Path

import pytest
import torch

from sphnet.checkpoint import load_checkpoint
from sphnet.cli import main
from sphnet.errors import CheckpointError, OutputError
from sphnet.export import _CellsAndPoints, _example_inputs, export_model, export_network, metadata_path
from sphnet.models import create_model
from sphnet.projection import SphericalProjection

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _one_line_error(capsys: pytest.CaptureFixture[str], match: str) -> None:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err


def test_a_pt2_export_runs_as_documented_outside_no_grad_and_equals_pytorch() -> None:
    torch.manual_seed(0)
    model = create_model("sphnet_hr_tiny").eval()
    projection = SphericalProjection(8)
    data, check = export_network(model, projection, "pt2")
    assert check is not None and all(v == 0.0 for v in check.max_abs_error.values())
    # the exported model's own parameters keep requiring grad: the export leaves them as they were
    assert all(p.requires_grad for p in model.parameters())
    program = torch.export.load(io.BytesIO(data)).module()  # docs/export.md, with grad mode on
    args = _example_inputs(projection, True, 777)  # another number of points than the traced one
    assert torch.is_grad_enabled()
    logits, point_logits = program(*args)
    with torch.no_grad():
        expected = _CellsAndPoints(model)(*args)
    torch.testing.assert_close(logits, expected[0], rtol=0, atol=0)
    torch.testing.assert_close(point_logits, expected[1], rtol=0, atol=0)


@pytest.mark.parametrize("format", ["checkpoint", "torchscript"])
def test_export_onto_its_own_checkpoint_is_refused_and_the_checkpoint_kept(
    tiny_checkpoint, tmp_path: Path, capsys: pytest.CaptureFixture[str], format: str
) -> None:
    source = tiny_checkpoint(tmp_path / "best.pt")
    before = source.read_bytes()
    with pytest.raises(OutputError, match="is the checkpoint being read"):
        export_model(source, source, format)
    assert main(["export", str(source), str(source), "--format", format]) == 2
    _one_line_error(capsys, "is the checkpoint being read")
    assert source.read_bytes() == before and not metadata_path(source).exists()
    assert load_checkpoint(source)["state_dict"]  # still the training checkpoint it was


@pytest.mark.parametrize("format", ["checkpoint", "torchscript"])
def test_export_of_a_checkpoint_whose_model_cannot_be_rebuilt_is_refused_in_every_format(
    tiny_checkpoint, tmp_path: Path, capsys: pytest.CaptureFixture[str], format: str
) -> None:
    wrong = tiny_checkpoint(tmp_path / "wrong.pt", state_dict=create_model("sphnet_hr_tiny").state_dict())
    out = tmp_path / "out" / f"model.{format}"
    with pytest.raises(CheckpointError, match="do not fit the model"):
        export_model(wrong, out, format)
    assert main(["export", str(wrong), str(out), "--format", format]) == 2
    _one_line_error(capsys, "the weights do not fit the model")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--sensor", "vlp16", "--beams", "32", "64"], "--beams"),
        (["--sensor", "vlp16", "--randomize", "mount", "--columns", "512", "1024"], "--columns"),
        (["--sensor", "vlp16", "--max-pitch-deg", "5"], "--max-pitch-deg"),
        (["--sensor", "random", "--mount-xy-m", "1"], "--mount-xy-m"),
        (["--sensor", "vlp16", "--height-range-m", "1", "2"], "--height-range-m"),
    ],
)
def test_simulate_refuses_randomisation_ranges_that_no_draw_uses(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], match: str
) -> None:
    out = tmp_path / "sim"
    assert main(["simulate", *extra, "--scans", "1", "--out", str(out), "--quiet"]) == 2
    _one_line_error(capsys, match)
    assert not out.exists()


def test_simulate_takes_the_ranges_its_draws_use(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from sphnet.data.sensors import read_scan_sensors

    # a random sensor uses the sensor ranges and the height range, without drawing its mount
    args = ["simulate", "--sensor", "random", "--beams", "8", "12", "--columns", "100", "200"]
    args += ["--height-range-m", "1", "2", "--scans", "1", "--seed", "5", "--out", str(tmp_path), "--quiet"]
    assert main(args) == 0
    (seq,) = (Path(p) for p in capsys.readouterr().out.split())
    (entry,) = read_scan_sensors(seq / "sensors" / "000000.yaml")
    assert 8 <= entry.profile.beams <= 12 and 100 <= entry.profile.columns <= 200
    assert 1.0 <= entry.mount.z <= 2.0 and entry.mount.pitch == 0.0
