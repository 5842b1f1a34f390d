"""The main demo (``sphnet demo`` / ``make demo``): the bundled model on scans it has and has not seen.

Four cases, each ``scans`` simulated urban scans (``sphnet.data.simulate``, the same scenes for every
case, scan i = scene (seed, i)):

* ``seen``: a sensor the model was trained on (hdl64e by default), straight mount at its usual height;
* ``unseen``: a sensor the model has not seen (os1_64, else pandora40, ...);
* ``tilted``: the seen sensor with its mount physically pitched by ``pitch_deg`` degrees (rotation about
  the vehicle's y axis, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` of :class:`sphnet.data.sensors.Mount`);
* ``front90``: the seen sensor's scans cropped to the front 90 degrees (azimuth -45..+45 deg, as a
  forward-looking unit sees; :func:`sphnet.data.transforms.crop_sectors`).

Which sensors the model has seen is read from its checkpoint (its ``sensors`` entry); when the checkpoint
names none, hdl64e is assumed. Each case is segmented with the model and scored per point (SemanticKITTI
convention, :mod:`sphnet.evaluation.metrics`, by the shared loop :func:`sphnet.evaluation.score`); the
cell metrics are reported beside them, named as such. Output under ``out``: ``<case>/<scan>.ply`` (points
in the sensor frame, coloured by the predicted class, with ``label`` = prediction and ``truth`` = ground
truth), ``<case>/<scan>.png`` (every point: a range view and a bird's-eye view, prediction beside ground
truth), ``<case>/<scan>_grid.png`` (the network's own view: range, prediction and ground truth on its
grid), and ``metrics.md`` / ``metrics.json`` for all cases.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sphnet._io import atomic_open
from sphnet.data.datasets import Sample, open_dataset
from sphnet.data.formats import write_ply
from sphnet.data.sensors import Mount, list_sensors, load_sensor
from sphnet.data.simulate import write_dataset
from sphnet.data.transforms import crop_sectors
from sphnet.errors import ConfigError
from sphnet.evaluation import SegmentationMetrics, score
from sphnet.inference import Segmenter
from sphnet.viz import save_point_views_png, save_prediction_png

__all__ = ["DEFAULT_SEEN", "UNSEEN_CANDIDATES", "DemoCase", "DemoResult", "choose_sensors", "run"]

#: The seen sensor when the checkpoint names none (or names hdl64e among others).
DEFAULT_SEEN = "hdl64e"
#: Unseen sensors in order of preference: the first one the model has not seen is used.
UNSEEN_CANDIDATES = ("os1_64", "pandora40", "hdl32e", "vlp16", "generic128", "waymo_top", "hdl64e")


@dataclass(frozen=True)
class DemoCase:
    """One demo case: a name (output folder), a sensor profile name, the mount pitch in degrees, a note,
    and the half-width of the azimuth sector kept around the front (None: the whole scan)."""

    name: str
    sensor: str
    pitch_deg: float
    note: str
    crop_half_width_deg: float | None = None


@dataclass
class DemoResult:
    """Scores of one case (fractions in [0, 1], NaN when nothing was labelled)."""

    case: DemoCase
    scans: int
    points: int
    point_miou: float
    point_accuracy: float
    cell_miou: float
    folder: Path


def choose_sensors(seen: Sequence[str]) -> tuple[str, str, bool]:
    """(seen sensor, unseen sensor, whether the seen list came from the checkpoint) for the demo.

    The seen sensor is hdl64e if the model saw it (or when ``seen`` names no shipped profile), else the
    first shipped profile in ``seen``; the unseen one is the first of :data:`UNSEEN_CANDIDATES` not in
    ``seen``.
    """
    known = set(list_sensors())
    seen_known = [s for s in seen if s in known]
    from_checkpoint = bool(seen_known)
    if not seen_known:
        seen_known = [DEFAULT_SEEN]
    seen_sensor = DEFAULT_SEEN if DEFAULT_SEEN in seen_known else seen_known[0]
    unseen = [s for s in UNSEEN_CANDIDATES if s in known and s not in seen_known]
    if not unseen:
        raise ConfigError(
            f"the model has seen every shipped sensor ({', '.join(sorted(known))}); "
            "the demo has no unseen sensor to show"
        )
    return seen_sensor, unseen[0], from_checkpoint


def _cropped(sample: Sample, half_width_deg: float | None) -> Sample:
    """The sample with only the points within ``half_width_deg`` of the front (+x) kept."""
    if half_width_deg is None:
        return sample
    scan = sample.scan
    cloud = crop_sectors(scan.points, sample.labels, scan.intensity, half_width_deg=half_width_deg)
    features = {} if cloud.intensity is None else {"intensity": cloud.intensity}
    cropped = dataclasses.replace(scan, points=cloud.points, features=features, labels=None, instances=None)
    return dataclasses.replace(sample, scan=cropped, labels=cloud.labels)


def _pct(x: float) -> str:
    return "  n/a" if x != x else f"{100.0 * x:5.1f}"  # NaN check without math import


def run(
    out: str | os.PathLike[str] = "demo-out",
    model: str | os.PathLike[str] | None = None,
    scans: int = 2,
    seed: int = 7,
    *,
    pitch_deg: float = 12.0,
    scene: str = "urban",
    device: str = "cpu",
    decoder: str | None = None,
    print_fn: Callable[[str], None] = print,
) -> list[DemoResult]:
    """Simulate the four cases, segment them with ``model`` (None: the bundled one), print and write results.

    Args:
        out: output folder (created; files in it are replaced).
        model: checkpoint path, or None for the bundled model.
        scans: scans per case (>= 1).
        seed: simulation seed (the scenes and the sensor noise).
        pitch_deg: pitch of the tilted mount in degrees.
        scene: ``urban`` or ``offroad``.
        device: ``cpu`` or ``cuda``.
        decoder: how points get labels from the cells (``sphnet.projection.DECODERS``), as ``sphnet segment``.
        print_fn: where the report lines go.

    Returns:
        One :class:`DemoResult` per case, in the order seen, unseen, tilted, front90.

    Raises:
        CheckpointError: no bundled model (and no ``model``), or an unusable checkpoint.
        ConfigError: bad ``scans`` / ``seed`` / ``scene``.
    """
    if isinstance(scans, bool) or not isinstance(scans, int) or scans < 1:
        raise ConfigError(f"scans: expected a positive integer, got {scans!r}")
    start = time.perf_counter()
    segmenter = Segmenter.from_checkpoint(model, device=device, decoder=decoder)
    seen_sensor, unseen_sensor, from_ckpt = choose_sensors(segmenter.seen_sensors)
    cases = [
        DemoCase("seen", seen_sensor, 0.0, "a sensor the model was trained on"),
        DemoCase("unseen", unseen_sensor, 0.0, "a sensor the model has never seen"),
        DemoCase("tilted", seen_sensor, float(pitch_deg), f"the seen sensor pitched {pitch_deg:g} deg"),
        DemoCase("front90", seen_sensor, 0.0, "the seen sensor, front 90 deg only", crop_half_width_deg=45.0),
    ]
    print_fn(f"sphnet demo: model {segmenter.describe()}")
    if from_ckpt:
        print_fn(f"  sensors in its training data: {', '.join(segmenter.seen_sensors)}")
    else:
        print_fn(f"  its checkpoint names no training sensors; assuming it has seen {DEFAULT_SEEN}")
    print_fn(f"  simulating {scans} {scene} scan(s) per case (seed {seed})")
    out_dir = Path(out)
    taxonomy = segmenter.taxonomy  # the classes of the model; the simulated labels are mapped into them
    metrics = SegmentationMetrics.of(taxonomy)
    points = dict.fromkeys((c.name for c in cases), 0)

    def case_of(sample: object) -> DemoCase:
        return cases[int(sample.scan_id.split("/")[0])]  # type: ignore[attr-defined]

    with tempfile.TemporaryDirectory(prefix="sphnet-demo-") as tmp:
        profiles = [load_sensor(c.sensor) for c in cases]
        mounts = [Mount.for_sensor(p, pitch=c.pitch_deg) for p, c in zip(profiles, cases, strict=True)]
        write_dataset(tmp, profiles, scene=scene, scans=scans, seed=seed, mounts=mounts, progress=False)
        samples = (
            _cropped(s, case_of(s).crop_half_width_deg)
            for s in open_dataset("simulated", tmp, taxonomy=taxonomy)
        )
        for sample, pred in score(segmenter, samples, metrics, lambda s: case_of(s).name):
            case, scan_name = case_of(sample), sample.scan_id.split("/")[1]
            points[case.name] += len(sample.labels)
            folder = out_dir / case.name
            write_ply(
                folder / f"{scan_name}.ply",
                sample.points,
                labels=pred.labels.astype(np.int32),
                colors=taxonomy.colorize(pred.labels),
                features={"truth": sample.labels.astype(np.int32)},
            )
            title = f"{case.name}: {case.sensor}, {case.note}, scan {scan_name}"
            save_point_views_png(
                folder / f"{scan_name}.png",
                sample.points,
                pred.labels,
                sample.labels,
                title=title,
                taxonomy=taxonomy,
            )
            save_prediction_png(
                folder / f"{scan_name}_grid.png",
                pred.cell_labels,
                occupancy=pred.occupancy,
                cell_range=pred.cell_range,
                cell_target=pred.cell_target,
                axes=segmenter.projection.axes,
                title=f"{title} (the network's grid)",
                taxonomy=taxonomy,
            )
    results = []
    print_fn("")
    for case in cases:
        pm, cm = metrics.point_matrix(case.name), metrics.cell_matrix(case.name)
        result = DemoResult(
            case, scans, points[case.name], pm.miou(), pm.accuracy(), cm.miou(), out_dir / case.name
        )
        results.append(result)
        print_fn(
            f"  {case.name:<7} {case.sensor:<10} {case.note:<36} point mIoU {_pct(result.point_miou)} %"
            f"  accuracy {_pct(result.point_accuracy)} %  cell mIoU {_pct(result.cell_miou)} %"
        )
    title = f"sphnet demo: {segmenter.describe()}"
    with atomic_open(out_dir / "metrics.md", "w") as fh:
        fh.write(metrics.to_markdown(title=title))
    report = {
        "model": segmenter.describe(),
        "seed": seed,
        "scans_per_case": scans,
        "scene": scene,
        "cases": {
            c.name: {
                "sensor": c.sensor,
                "pitch_deg": c.pitch_deg,
                "crop_half_width_deg": c.crop_half_width_deg,
                "note": c.note,
            }
            for c in cases
        },
        **metrics.report(),
    }
    with atomic_open(out_dir / "metrics.json", "w") as fh:
        json.dump(report, fh, indent=2)
        fh.write("\n")
    print_fn("")
    print_fn("  point mIoU / accuracy: every point, SemanticKITTI convention; cell mIoU: labelled grid cells")
    print_fn(
        f"  wrote {out_dir}/<case>/*.ply, *.png and {out_dir}/metrics.md, metrics.json "
        f"in {time.perf_counter() - start:.1f} s"
    )
    return results
