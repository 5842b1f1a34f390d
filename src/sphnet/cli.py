"""Command-line interface: ``sphnet COMMAND ...``.

This module only parses arguments and prints; every command calls a library function. Errors caused
by the user (:class:`sphnet.errors.SphnetError`, output errors included) are printed as one line on
stderr, exit status 2; so is every scan a batch run (``segment``, ``evaluate``) could not process, one line
each at the end, after the others were processed (``--fail-fast``: the first one stops the run). Output
folders are checked for writability before a model loads. Other system errors (``OSError``) give one line
and exit status 1, an interruption 130, and a closed output pipe (``sphnet ... | head``) ends the run
quietly with 141.
"""

from __future__ import annotations

import argparse
import io
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from sphnet.errors import SphnetError

if TYPE_CHECKING:
    from sphnet.data.simulate.randomize import MountRanges, SensorRanges
    from sphnet.evaluation import ScanFailure


def _add_decoder(p: argparse.ArgumentParser) -> None:
    from sphnet.projection import DECODERS

    p.add_argument(
        "--decoder",
        choices=DECODERS,
        default=None,
        help="how points get labels from the grid: head (a learned point head; the default of models "
        "that have one), knn (the default of the others: each point its cell's class, refined by "
        "RangeNet++'s kNN vote), cell, or bilinear (range-gated interpolation)",
    )
    p.add_argument("--no-knn", action="store_true", help="the same as --decoder cell")


def _decoder(args: argparse.Namespace) -> str | None:
    if args.decoder is not None:
        return args.decoder
    return "cell" if args.no_knn else None


def _add_fail_fast(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--fail-fast",
        action="store_true",
        help="stop at the first scan that cannot be read or segmented (default: process all the others "
        "and list the failures at the end; the exit status is 2 either way)",
    )


def _report_failures(command: str, failures: Sequence[ScanFailure], total: int, note: str) -> int:
    """One stderr line per failed scan, a count when there were several scans; the exit status."""
    if not failures:
        return 0
    for failure in failures:
        print(f"sphnet {command}: error: {failure}", file=sys.stderr)
    if total > 1:
        print(
            f"sphnet {command}: error: {len(failures)} of {total} scans failed (listed above); {note}",
            file=sys.stderr,
        )
    return 2


def _cmd_demo(args: argparse.Namespace) -> int:
    if args.transforms:
        from sphnet.harmonics.demo import run_demo

        run_demo(print_fn=print)
        return 0
    from sphnet._io import check_output_folder
    from sphnet.demo import run

    check_output_folder(args.out)

    run(out=args.out, model=args.model, scans=args.scans, seed=args.seed, device=args.device, print_fn=print)
    return 0


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="segment simulated scans of a seen sensor, an unseen one, a tilted mount and a front-90 deg "
        "crop with the bundled model; print per-point mIoU, write pictures",
    )
    p.add_argument(
        "--out", default="demo-out", help="output folder for PLY, PNG and metrics (default: demo-out)"
    )
    p.add_argument(
        "--model", default=None, help="checkpoint or bundled model name (default: the bundled model)"
    )
    p.add_argument("--scans", type=int, default=2, help="simulated scans per case (default: 2)")
    p.add_argument("--seed", type=int, default=7, help="simulation seed (default: 7)")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N (default: auto)")
    p.add_argument(
        "--transforms",
        action="store_true",
        help="run the spherical-transform demo (round-trip errors and timings) instead",
    )
    p.set_defaults(func=_cmd_demo)


def _add_labelled_data(p: argparse.ArgumentParser) -> None:
    """The labelled dataset roots a model is scored on (evaluate, calibrate), and the model and device."""
    p.add_argument("data", nargs="+", metavar="DATA", help="dataset roots (e.g. ROOT with ROOT/sequences/NN)")
    p.add_argument(
        "--model", default=None, help="checkpoint or bundled model name (default: the bundled model)"
    )
    p.add_argument(
        "--dataset",
        default="semantickitti",
        help="dataset adapter of every root: semantickitti (default; also reads simulated data), "
        "simulated, semanticposs, semanticusl, nuscenes, a2d2, pcurban, waymo",
    )
    p.add_argument(
        "--split", default=None, help="the adapter's split (e.g. val); default: every sequence present"
    )
    p.add_argument(
        "--label-map",
        default=None,
        help="label map (shipped name or YAML path) of the roots' raw ids into the model's taxonomy "
        "(default: the dataset's shipped map into it)",
    )
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N (default: auto)")


def _add_sensor_origin(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--sensor-origin",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="the sensor's position in the scans' coordinates, for georeferenced scans (e.g. UTM): the "
        "points are re-centred on it (default: the file's origin; a cloud whose median range from it "
        "exceeds 1 km is refused)",
    )


def _cmd_segment(args: argparse.Namespace) -> int:
    from sphnet._io import check_output_folder
    from sphnet.evaluation import ScoreLoop
    from sphnet.inference import API_CONFIG, Segmenter, find_scans, iter_segment_files
    from sphnet.inference._bags import check_bag_topics

    scans = find_scans(args.inputs, exclude=args.out, format=args.format)  # before the model loads
    check_bag_topics(scans, args.topic)
    check_output_folder(args.out)
    segmenter = Segmenter.from_checkpoint(args.model, device=args.device, decoder=_decoder(args))
    loop = ScoreLoop(fail_fast=args.fail_fast)
    dropped = 0
    files = iter_segment_files(
        segmenter,
        args.inputs,
        args.out,
        format=args.format,
        label_ids=args.label_ids,
        progress=not args.quiet,
        loop=loop,
        topic=args.topic,
        labelled_bag=args.labelled_bag,
        sensor_origin=args.sensor_origin,
    )
    raw = 0
    for result in files:
        raw += result.label_ids == "semantickitti"
        dropped += result.points_read - result.points_segmented
        if result.points_beyond_range:
            print(
                f"{result.source}: {result.points_beyond_range} points beyond the maximum range "
                f"({segmenter.projection.max_range:g} m) got label 0"
            )
    if loop.scans:
        note = f"; {dropped} rows without valid coordinates got label 0" if dropped else ""
        print(f"segmented {loop.scans} scan(s) with {segmenter.describe()} into {args.out}{note}")
        ids = (
            "raw SemanticKITTI ids"
            if raw == loop.scans
            else "class ids"
            if not raw
            else "raw ids / class ids"
        )
        print(
            f".label files hold {ids} ({segmenter.taxonomy.name}: {segmenter.taxonomy.num_classes} classes)"
        )
        api = os.path.join(args.out, API_CONFIG)
        if raw and os.path.isfile(api):
            print(f"semantic-kitti-api config: {api} (its evaluate_semantics.py --datacfg)")
        print(
            "mean seconds per scan: "
            + ", ".join(
                f"{k.replace('_', '-')} {v / loop.scans:.3f}" for k, v in loop.timings.to_dict().items()
            )
        )
    done = f"the other {loop.scans} were written to {args.out}" if loop.scans else "nothing was written"
    return _report_failures("segment", loop.failures, len(scans), done)


def _add_segment(sub: argparse._SubParsersAction) -> None:
    from sphnet.data.formats import FORMATS, SCAN_EXTENSIONS
    from sphnet.data.formats.registry import CONTAINER_SUFFIXES

    p = sub.add_parser("segment", help="label scan files: one .label, a coloured PLY and a PNG per scan")
    p.add_argument(
        "inputs",
        nargs="+",
        metavar="SCAN_OR_DIR",
        help=f"scan files, ROS bags ({', '.join(CONTAINER_SUFFIXES)} or a ROS2 bag folder) or folders "
        f"(searched recursively for {', '.join(SCAN_EXTENSIONS)} and bags)",
    )
    p.add_argument(
        "--model", default=None, help="checkpoint or bundled model name (default: the bundled model)"
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N (default: auto)")
    p.add_argument(
        "--format",
        default=None,
        help=f"point format of every input ({', '.join(FORMATS)}); default: from each file's extension",
    )
    p.add_argument(
        "--label-ids",
        choices=("auto", "class", "sphnet5", "semantickitti"),
        default="auto",
        help="ids in the .label files: auto (default) = raw SemanticKITTI ids for scans in the "
        "SemanticKITTI layout (ROOT/sequences/NN/velodyne, written to OUT/sequences/NN/predictions with "
        "semantic-kitti-api's config in OUT), class ids otherwise; class = the model's class ids (sphnet5: "
        "the same for a five-class model: 0..5); semantickitti = raw SemanticKITTI ids (19 classes: the "
        "api's learning_map_inv; five classes: 0, 10 car, 30 person, 40 road, 50 building, 70 vegetation)",
    )
    _add_sensor_origin(p)
    g = p.add_argument_group(
        "ROS bags (needs sphnet[ros])",
        "every PointCloud2 message of a bag is a scan: OUT/BAG/000000.label, ... and OUT/BAG/messages.txt",
    )
    g.add_argument(
        "--topic",
        default=None,
        help="the PointCloud2 topic of the bags, e.g. /points (default: a bag's only PointCloud2 topic)",
    )
    g.add_argument(
        "--labelled-bag",
        action="store_true",
        help="also write a copy of each bag with the topic TOPIC/labelled: its clouds with a uint32 "
        "field label (OUT/BAG_labelled.bag, or the ROS2 bag folder OUT/BAG_labelled)",
    )
    _add_decoder(p)
    _add_fail_fast(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_segment)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from sphnet._io import check_output_folder
    from sphnet.evaluation import evaluate
    from sphnet.inference import Segmenter

    out = check_output_folder(args.out)
    segmenter = Segmenter.from_checkpoint(args.model, device=args.device, decoder=_decoder(args))
    result = evaluate(
        segmenter,
        args.data,
        model=segmenter.describe(),
        dataset=args.dataset,
        split=args.split,
        max_scans=args.max_scans,
        progress=not args.quiet,
        fail_fast=args.fail_fast,
        sensor_origin=args.sensor_origin,
        **({} if args.label_map is None else {"label_map": args.label_map}),
    )
    print(result.to_markdown())
    md, js = result.write(out)
    print(f"wrote {md} and {js}")
    shown = 5
    for d in result.datasets:
        if d.unlabelled:
            rest = len(d.unlabelled) - shown
            more = f" and {rest} more (all in {js.name})" if rest > 0 else ""
            print(
                f"{d.name}: skipped {d.skipped} scan(s) without labels (no label file): "
                + ", ".join(d.unlabelled[:shown])
                + more
            )
    total = sum(d.scans + d.skipped + len(d.failures) for d in result.datasets)
    scored = sum(d.scans for d in result.datasets)
    note = f"the tables hold the other {scored}" if scored else "nothing was scored"
    return _report_failures("evaluate", result.failures, total, note)


def _add_evaluate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="score a checkpoint on labelled datasets: point and cell IoU tables in the checkpoint's "
        "taxonomy (mIoU over the classes present and over all classes, as semantic-kitti-api)",
    )
    _add_labelled_data(p)
    p.add_argument("--max-scans", type=int, default=None, help="score at most this many scans per root")
    p.add_argument(
        "--out", default="eval-out", help="folder for metrics.md and metrics.json (default: eval-out)"
    )
    _add_sensor_origin(p)
    _add_decoder(p)
    _add_fail_fast(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from sphnet._io import check_output_file
    from sphnet.checkpoint import export_weights
    from sphnet.evaluation.calibrate import calibrate
    from sphnet.export import refuse_the_source
    from sphnet.inference import Segmenter
    from sphnet.weights import resolve_weights

    out = check_output_file(args.out)
    source = resolve_weights(args.model)
    refuse_the_source(source, out)
    segmenter = Segmenter.from_checkpoint(
        source, device=args.device, decoder=_decoder(args), calibrated=False
    )
    result = calibrate(
        segmenter,
        args.data,
        dataset=args.dataset,
        split=args.split,
        max_scans=args.max_scans,
        max_class_loss=args.max_class_loss / 100.0,
        progress=not args.quiet,
        **({} if args.label_map is None else {"label_map": args.label_map}),
    )
    print(result.to_markdown())
    export_weights({**segmenter.checkpoint, "calibration": result.entry()}, out)
    print(f"wrote {out}: the model of {args.model or 'the bundled model'} with these offsets")
    return 0


def _add_calibrate(sub: argparse._SubParsersAction) -> None:
    from sphnet.evaluation.calibrate import MAX_CLASS_LOSS

    p = sub.add_parser(
        "calibrate",
        help="fit one logit offset per class on labelled scans the model was not trained on (the mIoU of "
        "their points for a point-head model, of their cells otherwise, is maximised) and write the model "
        "with them, for every other command",
    )
    _add_labelled_data(p)
    p.add_argument("--out", required=True, help="the checkpoint to write (the model and its offsets)")
    p.add_argument(
        "--max-scans", type=_positive_int, default=None, help="use at most this many scans per root"
    )
    p.add_argument(
        "--max-class-loss",
        type=_percentage_points,
        default=100.0 * MAX_CLASS_LOSS,
        metavar="POINTS",
        help=f"the most IoU points any class may lose to the offsets (default {100.0 * MAX_CLASS_LOSS:g})",
    )
    _add_decoder(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_calibrate)


def _cmd_ceiling(args: argparse.Namespace) -> int:
    from sphnet._io import check_output_folder
    from sphnet.evaluation.ceiling import ceiling, parse_projections

    if args.out is not None:
        check_output_folder(args.out)
    result = ceiling(
        args.data,
        parse_projections(args.projections.split(",")),
        decoders=[d.strip() for d in args.decoders.split(",")],
        dataset=args.dataset,
        max_scans=args.max_scans,
        progress=not args.quiet,
    )
    print(result.to_markdown())
    if args.out is not None:
        md, js = result.write(args.out)
        print(f"wrote {md} and {js}")
    return 0


def _add_ceiling(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ceiling",
        help="per-point mIoU a perfect cell classifier would reach on a projection (to pick a bandwidth)",
    )
    p.add_argument("data", nargs="+", metavar="DATA", help="labelled dataset roots")
    p.add_argument(
        "--projections",
        default="b32,b64,b100,b128,64x2048",
        help="comma-separated: bB for the sphere at bandwidth B, HxW for a range image "
        "(default: b32,b64,b100,b128,64x2048)",
    )
    p.add_argument("--decoders", default="cell,knn,bilinear", help="default: cell,knn,bilinear")
    p.add_argument(
        "--dataset", default="semantickitti", help="dataset adapter of every root (default: semantickitti)"
    )
    p.add_argument("--max-scans", type=int, default=None, help="at most this many scans per root")
    p.add_argument("--out", default=None, help="also write ceiling.md and ceiling.json here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_ceiling)


def _cmd_robustness(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sphnet._io import check_output_folder
    from sphnet.experiments import run_robustness
    from sphnet.inference import Segmenter

    check_output_folder(args.out)
    segmenter = Segmenter.from_checkpoint(args.model, device=args.device, decoder=_decoder(args))
    report = run_robustness(
        segmenter,
        args.data,
        model=segmenter.describe(),
        dataset=args.dataset,
        split=args.split,
        max_scans=args.max_scans,
        sweeps=None if args.sweeps is None else [s.strip() for s in args.sweeps.split(",") if s.strip()],
        seed=args.seed,
        progress=not args.quiet,
    )
    print(report.to_markdown())
    paths = report.write(Path(args.out))
    print(f"wrote {', '.join(p.name for p in paths)} to {args.out} ({report.seconds:.1f} s)")
    return 0


def _add_robustness(sub: argparse._SubParsersAction) -> None:
    from sphnet.experiments import DEFAULT_TILT_SCANS, SWEEPS

    p = sub.add_parser(
        "robustness",
        help="point mIoU of a checkpoint against the severity of view changes and corruptions "
        "(rotation, crop, tilt, beams, noise, dropout, fog, snow, crosstalk): tables, plots, metrics.json",
    )
    p.add_argument(
        "data",
        nargs="*",
        metavar="DATA",
        help="dataset roots (e.g. ROOT with ROOT/sequences/NN); every sweep but tilt needs one",
    )
    p.add_argument(
        "--model", default=None, help="checkpoint or bundled model name (default: the bundled model)"
    )
    p.add_argument("--out", required=True, help="folder for robustness.md, metrics.json and SWEEP.png")
    p.add_argument(
        "--dataset",
        default="semantickitti",
        help="dataset adapter of every root (default: semantickitti, which also reads simulated data)",
    )
    p.add_argument("--split", default=None, help="the adapter's split; default: every sequence present")
    p.add_argument(
        "--max-scans",
        type=int,
        default=None,
        help=f"at most this many scans per root, and the tilt sweep's simulated scans per pitch "
        f"(default: every scan; tilt {DEFAULT_TILT_SCANS})",
    )
    p.add_argument(
        "--sweeps",
        default=None,
        help=f"comma-separated sweeps among {','.join(SWEEPS)} (default: all)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random corruptions (default: 0)")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N (default: auto)")
    _add_decoder(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_robustness)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from sphnet._io import check_output_folder
    from sphnet.experiments.reproduce import reproduce

    out = check_output_folder(args.out)
    models = None if args.models is None else [m.strip() for m in args.models.split(",") if m.strip()]
    studies = [s.strip() for s in args.study.split(",") if s.strip()]
    results = reproduce(
        "all" if studies == ["all"] else studies,
        out,
        preset=args.preset,
        data=args.data,
        models=models,
        device=args.device,
        threads=args.threads,
        progress=not args.quiet,
        print_fn=(lambda _s: None) if args.quiet else print,
    )
    done = ", ".join(f"{study} ({len(r)} models)" for study, r in results.items())
    print(f"wrote the reports of {done} to {out} (README.md, STUDY.md, STUDY.json, PNG plots)")
    return 0


def _add_reproduce(sub: argparse._SubParsersAction) -> None:
    from sphnet.experiments.reproduce import MODELS, PRESETS, STUDIES

    p = sub.add_parser(
        "reproduce",
        help="the SphNet paper's studies (cross-sensor, new-domain, rotations, runtime): train SphNet and "
        "the five range-image baselines alike, evaluate, write tables and plots; resumable",
    )
    p.add_argument(
        "study",
        metavar="STUDY",
        help=f"{', '.join(STUDIES)}, several of them comma-separated, or all (the four in order)",
    )
    p.add_argument(
        "--preset",
        choices=list(PRESETS),
        default="cpu",
        help="micro (about a minute, for tests), cpu (about 70 minutes on 2 cores, reduced sizes), paper "
        "(the paper's protocol, for a GPU); default: cpu",
    )
    p.add_argument(
        "--data",
        default="sim",
        help="sim (simulate the scans; default) or a YAML file naming train / val / unseen / new_domain "
        "datasets (see sphnet.experiments.reproduce.load_study_data)",
    )
    p.add_argument("--out", required=True, help="folder for the reports, the trained models and the results")
    p.add_argument(
        "--models",
        default=None,
        help=f"comma-separated subset of {','.join(MODELS)} (default: all; another process may run the "
        "others into the same folder)",
    )
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N (default: auto)")
    p.add_argument("--quiet", action="store_true", help="no progress or status lines")
    p.set_defaults(func=_cmd_reproduce)


#: ``sphnet simulate`` options of the random sensors' ranges (:class:`SensorRanges` fields), of the drawn
#: mounts' ranges (:class:`MountRanges` fields), and the mount height range both use.
_SENSOR_RANGE_OPTIONS = {
    "beams": "beams",
    "vfov_deg": "vertical_fov_deg",
    "vfov_centre_deg": "centre_deg",
    "spacing": "spacings",
    "jitter_deg": "jitter_deg",
    "columns": "columns",
}
_MOUNT_RANGE_OPTIONS = {
    "max_roll_deg": "max_roll_deg",
    "max_pitch_deg": "max_pitch_deg",
    "yaw_range_deg": "yaw_deg",
    "mount_xy_m": "max_xy_m",
}


def _simulate_ranges(args: argparse.Namespace) -> tuple[SensorRanges, MountRanges]:
    """The draws' ranges of ``sphnet simulate``: the given range options over the defaults.

    Raises:
        ConfigError: a range option that no draw of the run would use (sensor ranges without a random
            sensor, mount ranges without ``--randomize mount``), instead of ignoring it.
    """
    from sphnet.data.simulate.randomize import RANDOM_SENSOR, MountRanges, SensorRanges
    from sphnet.errors import ConfigError

    def words(values: Sequence[str]) -> set[str]:
        return {w.strip() for v in values for w in str(v).split(",") if w.strip()}

    what = words([args.randomize] if args.randomize else [])
    random_sensor = "sensor" in what or RANDOM_SENSOR in words(args.sensor or [])
    drawn_mount = "mount" in what

    def given(options: dict[str, str], used: bool, why: str) -> dict[str, object]:
        values = {f: getattr(args, o) for o, f in options.items()}
        chosen = {f: tuple(v) if isinstance(v, list) else v for f, v in values.items() if v is not None}
        if chosen and not used and what <= {"sensor", "mount"}:  # else simulate_dataset names the typo
            names = ", ".join("--" + o.replace("_", "-") for o, f in options.items() if f in chosen)
            raise ConfigError(f"{names}: {why}; drop the option or draw what it ranges over")
        return chosen

    sensor = given(
        _SENSOR_RANGE_OPTIONS,
        random_sensor,
        f"ranges of random sensors, and none is drawn (give --sensor {RANDOM_SENSOR} or --randomize sensor)",
    )
    mount = given(
        _MOUNT_RANGE_OPTIONS,
        drawn_mount,
        "ranges of drawn mounts, and no mount is drawn (give --randomize mount)",
    )
    if args.height_range_m is not None:
        given(
            {"height_range_m": "mount_height_m"},
            random_sensor or drawn_mount,
            "the height range of random sensors and drawn mounts, and neither is drawn "
            f"(give --sensor {RANDOM_SENSOR} or --randomize sensor or mount)",
        )
        sensor["mount_height_m"] = mount["height_m"] = tuple(args.height_range_m)
    if "spacings" in sensor:
        sensor["spacings"] = tuple(x.strip() for x in str(sensor["spacings"]).split(",") if x.strip())
    return SensorRanges(**sensor), MountRanges(**mount)  # type: ignore[arg-type]


def _cmd_simulate(args: argparse.Namespace) -> int:
    from sphnet._io import check_output_folder
    from sphnet.data.simulate.writer import simulate_dataset

    check_output_folder(args.out)
    sensor_ranges, mount_ranges = _simulate_ranges(args)
    seqs = simulate_dataset(
        args.out,
        args.sensor or [],
        scene=args.scene,
        scans=args.scans,
        seed=args.seed,
        height=args.height,
        x=args.x,
        y=args.y,
        roll_deg=args.roll_deg,
        pitch_deg=args.pitch_deg,
        yaw_deg=args.yaw_deg,
        ego_speed=args.ego_speed,
        progress=not args.quiet,
        randomize=args.randomize or (),
        rig=args.rig,
        sensor_ranges=sensor_ranges,
        mount_ranges=mount_ranges,
    )
    for seq in seqs:
        print(seq)
    return 0


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate labelled LiDAR scans into a SemanticKITTI-layout dataset")
    p.add_argument(
        "--sensor",
        action="append",
        default=None,
        help="sensor profile name or .yaml path, or 'random' (a new sensor drawn per scan); repeat or "
        "comma-separate for several (one sequence each, or one rig with --rig)",
    )
    p.add_argument("--scene", default="urban", help="scene kind: urban or offroad (default: urban)")
    p.add_argument("--scans", type=int, default=10, help="scans per sequence (default: 10)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default: 0)")
    p.add_argument("--out", required=True, help="dataset root; writes OUT/sequences/NN/...")
    p.add_argument("--height", type=float, default=None, help="mount height in m (default: the profile's)")
    p.add_argument("--x", type=float, default=0.0, help="mount x in m (default: 0)")
    p.add_argument("--y", type=float, default=0.0, help="mount y in m (default: 0)")
    p.add_argument("--roll-deg", type=float, default=0.0, help="mount roll in degrees (default: 0)")
    p.add_argument("--pitch-deg", type=float, default=0.0, help="mount pitch in degrees (default: 0)")
    p.add_argument("--yaw-deg", type=float, default=0.0, help="mount yaw in degrees (default: 0)")
    p.add_argument(
        "--ego-speed",
        type=_speed,
        default=0.0,
        help=f"vehicle speed during a sweep, m/s, within +-{_MAX_SPEED:g} (default: 0)",
    )
    g = p.add_argument_group(
        "randomisation",
        "draw a new sensor and/or mount pose for every scan, deterministically from the seed; each scan's "
        "draw is recorded in OUT/sequences/NN/sensors/XXXXXX.yaml",
    )
    g.add_argument(
        "--randomize",
        metavar="WHAT",
        default=None,
        help="sensor, mount or sensor,mount: sensor = every sensor random (as --sensor random), "
        "mount = every mount pose drawn from the ranges below",
    )
    g.add_argument(
        "--rig",
        action="store_true",
        help="all sensors form one rig: one sequence, their points merged in the vehicle frame",
    )
    g.add_argument("--beams", type=int, nargs=2, default=None, metavar=("MIN", "MAX"), help="(16 128)")
    g.add_argument("--vfov-deg", type=float, nargs=2, default=None, metavar=("MIN", "MAX"), help="(20 90)")
    g.add_argument(
        "--vfov-centre-deg",
        type=float,
        nargs=2,
        default=None,
        metavar=("MIN", "MAX"),
        help="elevation of the field's centre (default: any that keeps the beams within +-89 deg)",
    )
    g.add_argument(
        "--spacing",
        default=None,
        help="elevation patterns to draw from (default: uniform,two-block,irregular)",
    )
    g.add_argument(
        "--jitter-deg", type=float, default=None, help="largest per-laser elevation jitter std (0.1)"
    )
    g.add_argument("--columns", type=int, nargs=2, default=None, metavar=("MIN", "MAX"), help="(512 4096)")
    g.add_argument("--max-roll-deg", type=float, default=None, help="roll within +-this (30)")
    g.add_argument("--max-pitch-deg", type=float, default=None, help="pitch within +-this (30)")
    g.add_argument(
        "--yaw-range-deg",
        type=float,
        nargs=2,
        default=None,
        metavar=("MIN", "MAX"),
        help="(-180 180)",
    )
    g.add_argument(
        "--height-range-m",
        type=float,
        nargs=2,
        default=None,
        metavar=("MIN", "MAX"),
        help="mount height (0.3 3)",
    )
    g.add_argument("--mount-xy-m", type=float, default=None, help="horizontal offset within this radius (0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_simulate)


def _cmd_train(args: argparse.Namespace) -> int:
    from sphnet.training.config import load_config
    from sphnet.training.trainer import train

    overrides = list(args.set or [])
    if args.out is not None:
        overrides.append(f"out_dir={args.out}")
    if args.device is not None:
        overrides.append(f"device={args.device}")
    if args.quiet:
        overrides.append("progress=false")
    if args.threads is not None:
        overrides.append(f"threads={args.threads}")
    config = load_config(args.config, overrides)
    summary = train(config, resume=args.resume, print_fn=print)
    if int(os.environ.get("RANK", "0")) != 0:  # under torchrun only rank 0 reports
        return 0
    best = "n/a" if summary.best_miou is None else f"{100 * summary.best_miou:.1f}%"
    print(
        f"done: {summary.epochs} epochs, {summary.steps} steps; best val point mIoU {best}; "
        f"checkpoints in {summary.out_dir}"
    )
    return 0


def _add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a model from a YAML config (see configs/)")
    p.add_argument("config", help="training config, e.g. configs/small-sim.yaml")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set optimizer.lr=0.01 --set data.train.0.root=/data "
        "(repeatable)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in the run folder from last.pt")
    p.add_argument("--out", default=None, help="run folder (overrides out_dir)")
    p.add_argument("--device", default=None, help="auto, cpu, cuda or cuda:N (overrides device)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_train)


def _cmd_export(args: argparse.Namespace) -> int:
    from sphnet.export import export_model

    result = export_model(args.checkpoint, args.out, args.format, check=not args.no_check)
    if result.metadata is None:
        print(f"wrote {result.path}")
        return 0
    print(f"wrote {result.path} ({result.format}) and {result.metadata}")
    print(f"inputs {', '.join(result.inputs)}; outputs {', '.join(result.outputs)}")
    check = result.check
    if check is not None:
        errors = ", ".join(
            f"{k} {v:.2g} (relative {check.max_rel_error[k]:.2g})" for k, v in check.max_abs_error.items()
        )
        print(f"max |{check.runtime} - PyTorch| on a synthetic scan: {errors}")
    elif not args.no_check:
        print("not checked: onnxruntime is not installed (pip install onnxruntime)")
    return 0


def _add_export(sub: argparse._SubParsersAction) -> None:
    from sphnet.export import EXPORT_FORMATS

    p = sub.add_parser(
        "export",
        help="write a checkpoint for inference: an inference-only checkpoint (default), ONNX, TorchScript "
        "or a torch.export program",
    )
    p.add_argument(
        "checkpoint",
        help="a checkpoint written by sphnet train (e.g. runs/small-sim/best.pt) or a bundled model's name",
    )
    p.add_argument(
        "out",
        help="the file to write; every format but checkpoint also writes OUT.json (the projection that "
        "turns points into the network input and logits into labels, input and output names)",
    )
    p.add_argument(
        "--format",
        choices=EXPORT_FORMATS,
        default="checkpoint",
        help="checkpoint (default: without the training state), onnx (needs sphnet[onnx]), torchscript "
        "(torch.jit) or pt2 (torch.export)",
    )
    p.add_argument(
        "--no-check",
        action="store_true",
        help="do not run the written export against PyTorch on a synthetic scan",
    )
    p.set_defaults(func=_cmd_export)


# Each entry adds one sub-command; commands register here and nowhere else.
_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_demo,
    _add_simulate,
    _add_segment,
    _add_evaluate,
    _add_calibrate,
    _add_ceiling,
    _add_robustness,
    _add_reproduce,
    _add_train,
    _add_export,
]


#: m/s (360 km/h): faster than any road vehicle; beyond it a sweep smears the scene over hundreds of metres
_MAX_SPEED = 100.0


def _speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of m/s, got {text!r}") from None
    if not (math.isfinite(value) and abs(value) <= _MAX_SPEED):
        raise argparse.ArgumentTypeError(f"expected a speed in m/s within +-{_MAX_SPEED:g}, got {text}")
    return value


def _percentage_points(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of IoU points in 0..100, got {text!r}") from None
    if not 0.0 <= value <= 100.0:
        raise argparse.ArgumentTypeError(f"expected a number of IoU points in 0..100, got {text}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    from sphnet import __version__

    parser = argparse.ArgumentParser(prog="sphnet", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"sphnet {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    for command in sub.choices.values():
        command.add_argument(
            "--threads",
            type=_positive_int,
            default=None,
            help="torch CPU threads (default: the cores that are free now, so that a busy machine is not "
            "oversubscribed)",
        )
    return parser


def _text_output() -> None:
    """File names that are not UTF-8 print with escapes instead of raising UnicodeEncodeError."""
    for stream in (sys.stdout, sys.stderr):
        if isinstance(stream, io.TextIOWrapper):
            stream.reconfigure(errors="backslashreplace")


def _silence_stdout() -> None:
    """After a closed pipe: send the rest of stdout (and the flush at exit) to /dev/null."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no file descriptor (stdout replaced in-process)
        pass


class _Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, a scheduler, torchrun stopping the other ranks) as an interruption: what cleans up
    after Ctrl-C (temporary files, folder locks) runs for it too."""


def _raise_terminated(_signum: int, _frame: object) -> None:
    raise _Terminated


def main(argv: Sequence[str] | None = None) -> int:
    import torch

    from sphnet._device import default_threads

    _text_output()
    args = build_parser().parse_args(argv)
    torch.set_num_threads(args.threads or default_threads())
    in_main_thread = threading.current_thread() is threading.main_thread()  # signal handlers live there
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if in_main_thread else None
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # here, where a closed pipe is caught, rather than at the interpreter's exit
        return code
    except SphnetError as err:
        print(f"sphnet {args.command}: error: {err}", file=sys.stderr)
        return 2
    except _Terminated:
        print(f"sphnet {args.command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print(f"sphnet {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # sphnet ... | head: the reader has gone
        _silence_stdout()
        return 141
    except OSError as err:  # the system refused something no check foresaw: say what, where
        where = f"{err.filename}: " if err.filename is not None else ""
        print(f"sphnet {args.command}: error: {where}{err.strerror or err}", file=sys.stderr)
        return 1
    finally:
        if in_main_thread:  # None: a handler installed outside Python, which we cannot put back
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


if __name__ == "__main__":
    raise SystemExit(main())
