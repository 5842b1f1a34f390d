"""GPU benchmark: the bundled models on CUDA against the CPU, and their inference time on the GPU.

Writes docs/benchmarks/gpu.md and .json (the card's name in both). Run on a machine with a CUDA device:
``python -m benchmarks.gpu``; without one it says so and writes nothing (exit status 0, so that ``make bench``
goes on). ``benchmarks/device_session.sh`` runs it during a lease of the device machine.

- Agreement: each bundled model's cell logits (and point logits, for a point head) on the same encoded
  simulated HDL-64E scans on CUDA and on the CPU, as max |cuda - cpu| / max |cpu|, and the share of points
  whose label differs after back-projection (float32 on both; near-ties may flip a few points).
- Inference: ``Segmenter.segment_file`` on the GPU (reading to labels, split by stage, the device
  synchronised between stages), the minimum over the scans after a warm-up scan.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import torch

from benchmarks._common import machine_markdown, write_outputs
from benchmarks.pipeline import hdl64e_scans, segment_timings
from sphnet._device import machine_info
from sphnet.data.formats import read_scan
from sphnet.inference import Segmenter
from sphnet.nn import PointQueries
from sphnet.weights import available_weights


def _logits(segmenter: Segmenter, points: np.ndarray, device: str) -> list[torch.Tensor]:
    """The network's outputs for one scan encoded on the CPU: cell logits `[K, H, W]` (and point logits
    `[N, K]` for a point head), returned on the CPU."""
    encoded = segmenter.projection.encode(torch.from_numpy(points))
    model = segmenter.model.to(device)
    with torch.inference_mode():
        x = encoded.input[None].to(device)
        if segmenter.decoder != "head":
            return [model(x)[0].cpu()]
        n = encoded.num_points
        queries = PointQueries(encoded.point_uv, encoded.point_input, torch.zeros(n, dtype=torch.int64))
        cells, points_out = model(x, queries.to(device))
        return [cells[0].cpu(), points_out.cpu()]


def agreement(name: str, paths: list[Path], device: str) -> dict[str, float | str]:
    """Largest relative logit difference and share of differing labels, ``device`` against the CPU, over
    ``paths``."""
    cpu, gpu = Segmenter.from_checkpoint(name, device="cpu"), Segmenter.from_checkpoint(name, device=device)
    worst, differing, total = 0.0, 0, 0
    for path in paths:
        points = read_scan(path).points
        for a, b in zip(_logits(cpu, points, "cpu"), _logits(gpu, points, device), strict=True):
            worst = max(worst, float((b - a).abs().max() / a.abs().max().clamp_min(1e-12)))
        la, lb = cpu.segment(points), gpu.segment(points)
        differing += int((la != lb).sum())
        total += len(la)
    return {"model": name, "max_relative_logit_difference": worst, "labels_differing": differing / total}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=5, help="timed scans per model (after one warm-up)")
    parser.add_argument(
        "--device", default="cuda", help="the device measured against the CPU (default cuda; cpu: a dry run)"
    )
    parser.add_argument("--stem", default="gpu", help="docs/benchmarks/STEM.md and .json (default gpu)")
    args = parser.parse_args()
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        print("benchmarks.gpu: no CUDA device on this machine; nothing written")
        return
    with tempfile.TemporaryDirectory() as tmp:
        paths = hdl64e_scans(Path(tmp), args.scans + 1)
        agree = [agreement(name, paths[:3], args.device) for name in available_weights()]
        timings = []
        for name in available_weights():
            segmenter = Segmenter.from_checkpoint(name, device=args.device)
            timings.append({**segment_timings(segmenter, paths), "model": name, "decoder": segmenter.decoder})
    for row in [*agree, *timings]:
        print(row)
    info = machine_info()
    md = [
        "# GPU benchmark",
        "",
        "Produced by `python -m benchmarks.gpu` on the machine below (a lease of the device machine runs it"
        " through `benchmarks/device_session.sh`). float32.",
        "",
        "## Machine",
        machine_markdown(info),
        "",
        "## CUDA against CPU (3 simulated HDL-64E scans, the same encoded input on both)",
        "",
        "| model | max relative logit difference | labels differing |",
        "|---|---:|---:|",
        *(
            f"| {r['model']} | {r['max_relative_logit_difference']:.1e} | "
            f"{100 * r['labels_differing']:.3f} % |"
            for r in agree
        ),
        "",
        "## Inference of one scan on the GPU (`Segmenter.segment_file`, default decoder; min over "
        f"{args.scans} scans, ms)",
        "",
        "| model | decoder | reading | sampling | network | back-projection | total |",
        "|---|---|---:|---:|---:|---:|---:|",
        *(
            f"| {r['model']} | {r['decoder']} | {r['reading'] * 1e3:.1f} | {r['sampling'] * 1e3:.1f} | "
            f"{r['network'] * 1e3:.1f} | {r['back_projection'] * 1e3:.1f} | {r['total'] * 1e3:.1f} |"
            for r in timings
        ),
        "",
    ]
    data = {"machine": info, "agreement": agree, "inference": timings}
    path = write_outputs(args.stem, "\n".join(md), data)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
