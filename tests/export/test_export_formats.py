"""sphnet export: ONNX, TorchScript and torch.export programs whose outputs equal PyTorch's.

Tolerance: max |exported - PyTorch| <= 1e-5 max |PyTorch| per output (float32; the real-arithmetic graph sums
in another order than the FFTs of the PyTorch model). ONNX is run with onnxruntime (a dev dependency; the
ONNX tests are skipped without it).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from sphnet.checkpoint import load_checkpoint
from sphnet.cli import main
from sphnet.data.formats import read_scan
from sphnet.data.taxonomy import Taxonomy, load_taxonomy
from sphnet.errors import ConfigError, OptionalDependencyError
from sphnet.export import METADATA_FORMAT, export_model, metadata_path
from sphnet.inference import Segmenter
from sphnet.models import create_model
from sphnet.projection import RangeProjection, SphericalProjection, projection_from_dict

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TOLERANCE = 1e-5


def _checkpoint(tiny_checkpoint, folder: Path, name: str, projection: object) -> Path:
    torch.manual_seed(0)
    model = create_model(name)
    with torch.no_grad():  # untrained batch norms are identities: give them statistics to export
        for m in model.modules():
            if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 2.0)
    return tiny_checkpoint(
        folder / f"{name}.pt",
        model={"name": name, "kwargs": {}},
        state_dict=model.state_dict(),
        projection=projection,
    )


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("export")


@pytest.fixture(scope="module")
def hr_checkpoint(tiny_checkpoint, folder: Path) -> Path:
    return _checkpoint(tiny_checkpoint, folder, "sphnet_hr_tiny", SphericalProjection(8))


@pytest.fixture(scope="module")
def hr_onnx(hr_checkpoint: Path, folder: Path):
    pytest.importorskip("onnxruntime")
    torch.set_num_threads(1)
    return export_model(hr_checkpoint, folder / "hr.onnx", "onnx")


@pytest.fixture(scope="module")
def scan(simulated_dataset) -> np.ndarray:
    root = simulated_dataset(["vlp16"], scans=2, seed=5)
    return read_scan(sorted(root.rglob("*.bin"))[0]).points


def _assert_close(check, outputs: tuple[str, ...]) -> None:
    assert check is not None and tuple(check.max_abs_error) == outputs
    for name in outputs:
        assert check.max_rel_error[name] <= TOLERANCE, (name, check)


def test_onnx_of_a_point_head_model_equals_pytorch_with_any_number_of_points(hr_onnx) -> None:
    assert hr_onnx.path.is_file() and hr_onnx.inputs == ("input", "uv", "features")
    assert hr_onnx.outputs == ("logits", "point_logits")
    assert hr_onnx.check.runtime == "onnxruntime" and hr_onnx.check.points == 3000  # not the traced 4096
    _assert_close(hr_onnx.check, hr_onnx.outputs)
    meta = json.loads(metadata_path(hr_onnx.path).read_text())
    assert meta["format"] == METADATA_FORMAT and meta["export_format"] == "onnx" and meta["point_head"]
    assert meta["projection"] == SphericalProjection(8).to_dict()
    assert [i["shape"] for i in meta["inputs"]] == [[1, 2, 16, 16], ["M", 2], ["M", 2]]
    assert [o["shape"] for o in meta["outputs"]] == [[1, 6, 16, 16], ["M", 6]]
    assert meta["check"]["max_rel_error"] == hr_onnx.check.max_rel_error


def test_onnx_graph_holds_no_complex_tensor_and_no_fft(hr_onnx) -> None:
    onnx = pytest.importorskip("onnx")
    model = onnx.load(str(hr_onnx.path))
    ops = {node.op_type for node in model.graph.node}
    assert not ops & {"DFT", "STFT"}
    complex_types = {onnx.TensorProto.COMPLEX64, onnx.TensorProto.COMPLEX128}
    assert all(t.data_type not in complex_types for t in model.graph.initializer)
    for value in [*model.graph.value_info, *model.graph.input, *model.graph.output]:
        assert value.type.tensor_type.elem_type not in complex_types


def test_the_documented_onnx_recipe_gives_the_segmenter_labels(hr_onnx, hr_checkpoint: Path, scan) -> None:
    import onnxruntime

    meta = json.loads(metadata_path(hr_onnx.path).read_text())
    projection = projection_from_dict(meta["projection"])
    encoded = projection.encode(scan)
    feeds = {"input": encoded.input[None].numpy()}
    if meta["point_head"]:
        feeds |= {"uv": encoded.point_uv.numpy(), "features": encoded.point_input.numpy()}
    outputs = onnxruntime.InferenceSession(str(hr_onnx.path)).run(None, feeds)
    point_logits = torch.from_numpy(outputs[1]) if meta["point_head"] else None
    method = "head" if meta["point_head"] else "knn"
    labels = projection.decode(
        encoded, torch.from_numpy(outputs[0][0]), method=method, point_logits=point_logits
    ).points
    expected = Segmenter.from_checkpoint(hr_checkpoint).segment(scan)
    np.testing.assert_array_equal(labels.numpy(), expected)


def test_onnx_of_a_range_image_baseline(tiny_checkpoint, folder: Path) -> None:
    pytest.importorskip("onnxruntime")
    projection = RangeProjection(height=16, width=64, fov_up_deg=15.0, fov_down_deg=-25.0)
    ckpt = _checkpoint(tiny_checkpoint, folder, "squeezeseg", projection)
    result = export_model(ckpt, folder / "squeezeseg.onnx", "onnx")
    assert result.inputs == ("input",) and result.outputs == ("logits",) and result.check.points is None
    _assert_close(result.check, result.outputs)


@pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated")
@pytest.mark.parametrize("name", ["sphnet_tiny", "sphnet_hr_tiny"])
def test_torchscript_equals_pytorch(tiny_checkpoint, folder: Path, name: str) -> None:
    ckpt = _checkpoint(tiny_checkpoint, folder, name, SphericalProjection(8))
    result = export_model(ckpt, folder / f"{name}.ts", "torchscript")
    assert result.check.runtime == "torch.jit"
    _assert_close(result.check, result.outputs)
    module = torch.jit.load(io.BytesIO(result.path.read_bytes()))
    x = torch.rand(1, 2, 16, 16)
    model = create_model(name)
    model.load_state_dict(load_checkpoint(ckpt)["state_dict"])
    model.eval()
    with torch.no_grad():
        if result.outputs == ("logits",):
            torch.testing.assert_close(module(x), model(x), rtol=0, atol=1e-5)
        else:  # a third number of points
            from sphnet.nn import PointQueries

            uv, features = torch.rand(11, 2) * 15, torch.rand(11, 2)
            _, points = module(x, uv, features)
            expected = model(x, PointQueries(uv, features, torch.zeros(11, dtype=torch.int64)))
            torch.testing.assert_close(points, expected[1], rtol=0, atol=1e-5)


@pytest.mark.slow
def test_pt2_program_equals_pytorch_exactly(tiny_checkpoint, folder: Path) -> None:
    ckpt = _checkpoint(tiny_checkpoint, folder, "sphnet_hr_tiny", SphericalProjection(8))
    result = export_model(ckpt, folder / "hr.pt2", "pt2")
    assert result.check.runtime == "torch.export"
    assert all(v == 0.0 for v in result.check.max_abs_error.values())  # the trained network itself


def test_cli_exports_and_reports_the_check(tiny_checkpoint, folder: Path, capsys) -> None:
    out = folder / "cli.ts"
    assert main(["export", str(tiny_checkpoint()), str(out), "--format", "torchscript"]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out} (torchscript) and {out}.json" in printed
    assert "max |torch.jit - PyTorch| on a synthetic scan: logits" in printed
    assert out.is_file() and metadata_path(out).is_file()
    # the default stays the inference-only checkpoint, without a JSON beside it
    assert main(["export", str(tiny_checkpoint()), str(folder / "plain.pt")]) == 0
    assert load_checkpoint(folder / "plain.pt")["training"] is None
    assert not metadata_path(folder / "plain.pt").exists()


@pytest.mark.parametrize(
    "taxonomy, format", [("three", "torchscript"), ("semantickitti19", "onnx"), ("sphnet5", "onnx")]
)
def test_the_metadata_carries_the_taxonomy_of_the_checkpoint(
    tiny_checkpoint, folder: Path, taxonomy: str, format: str
) -> None:
    # a user's three-class taxonomy and the shipped ones: names and colours travel. The ONNX graph of a SphNet
    # (no point head) equals PyTorch: with the transforms written as bmm chains, torch.onnx's optimiser once
    # exported s2_fft_real wrong whenever the batch equalled the degrees, as sphnet5's 6 classes at L = 6 do
    if format == "onnx":
        pytest.importorskip("onnxruntime")
    tax = (
        Taxonomy.from_dict(
            {
                "name": "three",
                "class_names": ["void", "flat", "upright"],
                "colors": [[0, 0, 0], [9, 8, 7], [1, 2, 3]],
            }
        )
        if taxonomy == "three"
        else load_taxonomy(taxonomy)
    )
    k = tax.num_classes
    ckpt = tiny_checkpoint(
        folder / f"{taxonomy}.pt",
        model={"name": "sphnet_tiny", "kwargs": {"num_classes": k}},
        state_dict=create_model("sphnet_tiny", num_classes=k).state_dict(),
        taxonomy=tax,
    )
    result = export_model(ckpt, folder / f"{taxonomy}.{format}", format)
    _assert_close(result.check, ("logits",))
    meta = json.loads(result.metadata.read_text())
    assert meta["taxonomy"] == tax.to_dict()
    assert Taxonomy.from_dict(meta["taxonomy"]) == tax
    assert meta["outputs"][0]["shape"][1] == k


def test_an_export_that_disagrees_with_pytorch_is_not_written(
    tiny_checkpoint, folder: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sphnet.export as export

    real = export._run_export

    def off(*args: object) -> tuple[str, list[np.ndarray]]:  # a miscompiled graph: outputs off by 1 %
        runtime, outputs = real(*args)
        return runtime, [o * 1.01 for o in outputs]

    monkeypatch.setattr(export, "_run_export", off)
    out = folder / "off.ts"
    with pytest.raises(RuntimeError, match=r"torchscript export .* differs from PyTorch by logits 0\.01"):
        export_model(tiny_checkpoint(), out, "torchscript")
    assert not out.exists() and not metadata_path(out).exists()


def test_bad_format_and_missing_exporter(tiny_checkpoint, folder: Path, monkeypatch) -> None:
    with pytest.raises(ConfigError, match="onnx, torchscript, pt2"):
        export_model(tiny_checkpoint(), folder / "x", "tflite")
    import builtins

    real_import = builtins.__import__

    def no_onnxscript(name: str, *args: object, **kwargs: object) -> object:
        if name == "onnxscript":
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_onnxscript)
    with pytest.raises(OptionalDependencyError, match=r"tiny\.pt to ONNX.*onnxscript.*sphnet\[onnx\]"):
        export_model(tiny_checkpoint(), folder / "x.onnx", "onnx")
    assert not (folder / "x.onnx").exists()
