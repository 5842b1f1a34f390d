"""Pipeline benchmark: training throughput and peak memory per preset, and the inference time of one scan
split into reading, sampling, network and back-projection (the paper's runtime figure).

Writes docs/benchmarks/pipeline.md and .json. Run: ``python -m benchmarks.pipeline [--threads 2]``.

Training: one optimiser step of SGD (the paper recipe) on weighted CE + Lovász-softmax, over grids of
simulated HDL-64E scans, timed after one warm-up step; every preset runs in a fresh subprocess so that its
peak resident memory (ru_maxrss) is its own. Inference: ``Segmenter.segment_file`` on simulated scans
written to disk (untrained weights: the time does not depend on them), kNN refinement on; and the bundled
models (``sphnet/weights``, their default decoders) on the same files with one torch thread, the CPU
inference target of the bundled model (reading to labels <= 0.6 s per ~120k-point scan).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from benchmarks._common import ROOT, machine_markdown, timed, write_outputs
from sphnet._device import machine_info
from sphnet.checkpoint import save_checkpoint
from sphnet.data.simulate import write_dataset
from sphnet.inference import Segmenter
from sphnet.models import create_model
from sphnet.projection import SphericalProjection
from sphnet.training.losses import SegmentationLoss
from sphnet.weights import available_weights

PRESETS = {
    "sphnet_small": 4,
    "sphnet_paper": 2,
}  # preset -> batch size (the configs' batch sizes: small-sim 4, paper 5-6)


def hdl64e_scans(root: Path, count: int) -> list[Path]:
    """``count`` simulated urban HDL-64E scans (seed 3) written under ``root``; their .bin paths in order."""
    write_dataset(root, ["hdl64e"], scene="urban", scans=count, seed=3, progress=False)
    return sorted((root / "sequences" / "00" / "velodyne").glob("*.bin"))


def train_case(preset: str, batch: int, steps: int) -> dict[str, float]:
    """Seconds per optimiser step and scans/s for ``preset`` (run inside a fresh process)."""
    from sphnet.data.formats import read_scan
    from sphnet.data.taxonomy import load_label_map

    model = create_model(preset)
    b = model.config.input_bandwidth
    projection = SphericalProjection(b)
    label_map = load_label_map("semantickitti")
    with tempfile.TemporaryDirectory() as tmp:
        grids, targets = [], []
        for path in hdl64e_scans(Path(tmp), batch):
            scan = read_scan(path)
            encoded = projection.encode(scan.points, label_map.map(scan.labels).astype(np.int64))
            grids.append(encoded.input)
            targets.append(encoded.target)
    x, y = torch.stack(grids), torch.stack(targets)
    loss_fn = SegmentationLoss()
    opt = torch.optim.SGD(model.parameters(), lr=5e-3, momentum=0.9, nesterov=True, weight_decay=1e-4)
    model.train()

    def optimiser_step() -> None:
        opt.zero_grad(set_to_none=True)
        total, _ = loss_fn(model(x), y)
        total.backward()
        opt.step()

    step = timed(optimiser_step, steps, warmup=1).min
    return {
        "preset": preset,
        "bandwidth": b,
        "batch": batch,
        "step_s": step,
        "scans_per_s": batch / step,
        "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    }


def segment_timings(segmenter: Segmenter, paths: list[Path]) -> dict[str, float]:
    """Minimum over ``paths[1:]`` of each part of ``segment_file``'s time split (``paths[0]`` warms up)."""
    segmenter.segment_file(paths[0])  # warm-up: tables and plans
    rows = [segmenter.segment_file(path).prediction.timings.to_dict() for path in paths[1:]]
    return {k: min(r[k] for r in rows) for k in rows[0]}


def inference_case(preset: str, scans: int) -> dict[str, float]:
    model = create_model(preset).eval()
    projection = SphericalProjection(model.config.input_bandwidth)
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = Path(tmp) / "model.pt"
        save_checkpoint(
            ckpt, model={"name": preset, "kwargs": {}}, state_dict=model.state_dict(), projection=projection
        )
        best = segment_timings(Segmenter.from_checkpoint(ckpt), hdl64e_scans(Path(tmp) / "data", scans + 1))
    best.update(preset=preset, bandwidth=model.config.input_bandwidth)
    return best


def bundled_inference(scans: int) -> list[dict[str, float | str]]:
    """Every bundled model on simulated scans with one torch thread (restored afterwards)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            paths = hdl64e_scans(Path(tmp) / "data", scans + 1)
            rows = []
            for name in available_weights():
                segmenter = Segmenter.from_checkpoint(name)
                row = segment_timings(segmenter, paths)
                rows.append({**row, "model": name, "decoder": segmenter.decoder})
    finally:
        torch.set_num_threads(threads)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--steps", type=int, default=2)
    parser.add_argument("--scans", type=int, default=3)
    parser.add_argument("--inference-only", action="store_true", help="skip the training steps")
    parser.add_argument("--train-case", help=argparse.SUPPRESS)  # internal: one preset in a subprocess
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.train_case:
        print(json.dumps(train_case(args.train_case, PRESETS[args.train_case], args.steps)))
        return

    training = []
    for preset in () if args.inference_only else PRESETS:
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "benchmarks.pipeline",
                "--train-case",
                preset,
                "--threads",
                str(args.threads),
                "--steps",
                str(args.steps),
            ],
            capture_output=True,
            text=True,
            check=True,
            cwd=ROOT,
        )
        training.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(training[-1])
    inference = [inference_case(p, args.scans) for p in PRESETS]
    bundled = bundled_inference(args.scans)
    for row in [*inference, *bundled]:
        print(row)

    info = machine_info()
    md = [
        "# Pipeline benchmark",
        "",
        "Produced by `python -m benchmarks.pipeline` (part of `make bench`). CPU, float32.",
        "",
        "## Machine",
        machine_markdown(info),
        "",
        "## Training step (SGD, weighted CE + Lovász, simulated HDL-64E grids)",
        "",
        "| preset | bandwidth | batch | s per step (min) | scans / s | peak RSS GB |",
        "|---|---|---|---|---|---|",
    ]
    md += [
        f"| {r['preset']} | {r['bandwidth']} | {r['batch']} | {r['step_s']:.2f} | {r['scans_per_s']:.2f} | "
        f"{r['peak_rss_gb']:.2f} |"
        for r in training
    ]
    md += [
        "",
        "## Inference of one scan (`Segmenter.segment_file`, ~120k points, kNN on; min over scans, ms)",
        "",
        "| preset | bandwidth | reading | sampling | network | back-projection | total |",
        "|---|---|---|---|---|---|---|",
    ]
    md += [
        f"| {r['preset']} | {r['bandwidth']} | {r['reading'] * 1e3:.0f} | {r['sampling'] * 1e3:.0f} | "
        f"{r['network'] * 1e3:.0f} | {r['back_projection'] * 1e3:.0f} | {r['total'] * 1e3:.0f} |"
        for r in inference
    ]
    md += [
        "",
        "## Bundled models, one torch thread (`Segmenter.segment_file`, default decoder; min over scans, ms)",
        "",
        "| model | decoder | reading | sampling | network | back-projection | total |",
        "|---|---|---|---|---|---|---|",
    ]
    md += [
        f"| {r['model']} | {r['decoder']} | {r['reading'] * 1e3:.0f} | {r['sampling'] * 1e3:.0f} | "
        f"{r['network'] * 1e3:.0f} | {r['back_projection'] * 1e3:.0f} | {r['total'] * 1e3:.0f} |"
        for r in bundled
    ]
    md.append("")
    data = {"machine": info, "training": training, "inference": inference, "bundled": bundled}
    path = write_outputs("pipeline", "\n".join(md), data)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
