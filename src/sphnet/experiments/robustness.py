"""How a segmenter holds up when the view or the returns change: ``sphnet robustness``.

Each sweep varies one thing along a severity axis; at every severity the model labels the changed scans
and is scored per point (and per grid cell) by the shared loop :func:`sphnet.evaluation.score`:

=========  ==========================================================  ================================
sweep      severity                                                    lines
=========  ==========================================================  ================================
rotation   angle 0..180 deg every 30 about the sensor origin           roll Rx(a), pitch Ry(a), yaw
                                                                       Rz(a), xyz = the paper's
                                                                       Rz(a) Ry(a) Rx(a)
crop       half-width 180/90/60/45/30 deg of the one azimuth sector    one
           kept, centred forward (+x)
tilt       the sensor physically pitched 0/5/12/25 deg (simulated)     the sensor
beams      keep every 1st/2nd/4th beam (rings of the scan order or     one
           elevation, :func:`sphnet.data.transforms.estimate_beams`)
noise      Gaussian range noise sigma 0/0.02/0.05/0.1/0.2 m            one
dropout    0/10/30/50/70 % of the points removed at random             one
fog        extinction 0/0.005/0.02/0.06 per m (visibility -/600/150/   one
           50 m), back-scatter near the sensor
snow       0/1/3/10 % of the returns replaced by a flake's echo         one
crosstalk  0/0.5/1/2 % of the returns moved to a random range           one
=========  ==========================================================  ================================

The transforms are those of :mod:`sphnet.data.transforms`; the rotations are
:func:`~sphnet.projection.rotations.rotation_matrix_rpy` about one axis and
:func:`~sphnet.projection.rotations.rotation_matrix_paper` (xyz).
Every scan of the data is read once; its unchanged cloud is segmented once and counted as the clean
severity of every sweep (angle 0, half-width 180, every beam, 0 noise, ...). Random sweeps draw, for scan
number i (counted over all roots) and sweep s, from ``numpy.random.default_rng([seed, i, crc32(s)])``,
the same stream at every severity, so the results are nested (the points a 30 % dropout removes are among
those 50 % removes). Metrics are pooled over every root given. The tilt sweep needs no data: it simulates
(:func:`sphnet.data.simulate.write_dataset`) the data's sensor (its first shipped profile, else hdl64e)
at its usual height pitched by each angle (:class:`sphnet.data.sensors.Mount`), ``max_scans`` scans
(default 4) of the same scenes for every pitch; on simulated data it takes the data's scene kind and
seed, so its pitch-0 line shows the data's own scenes. Beside data that is not simulated (real scans) the
tilt sweep cannot show the data's scans at all: named in ``sweeps`` it is refused, and among all sweeps
(``sweeps=None``) it is skipped, with the reason in the report (``skipped_sweeps``); run it without data.

Output under ``out``: ``robustness.md`` (one table per sweep: point mIoU, accuracy, cell mIoU and the
labelled points scored, per severity and line), ``<sweep>.png`` (point mIoU against severity, one line
per line) and ``metrics.json`` (every number, plus the full per-class reports of every group
``<sweep>/<line>/<severity>``). Files are written atomically.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sphnet._io import atomic_files, atomic_open
from sphnet._markdown import percent, table
from sphnet.data import transforms
from sphnet.data.datasets import LidarDataset, Sample, open_dataset
from sphnet.data.formats import Scan
from sphnet.data.sensors import Mount, list_sensors, load_sensor
from sphnet.data.simulate import write_dataset
from sphnet.data.taxonomy import SPHNET5
from sphnet.data.transforms import Cloud
from sphnet.errors import ConfigError, InputFileError
from sphnet.evaluation import SegmentationMetrics, score
from sphnet.evaluation.score import Predictor, ScoreLoop
from sphnet.projection import rotate_points, rotation_matrix_paper, rotation_matrix_rpy

__all__ = ["DEFAULT_TILT_SCANS", "SWEEPS", "RobustnessReport", "Sweep", "SweepResult", "run_robustness"]

PathLike = str | os.PathLike[str]

#: Scans the tilt sweep simulates per pitch when ``max_scans`` is not given.
DEFAULT_TILT_SCANS = 4
#: The tilt sweep's sensor when the data names no shipped profile (or there is no data).
DEFAULT_TILT_SENSOR = "hdl64e"

Apply = Callable[[Cloud, str, float, np.random.Generator], Cloud]


@dataclass(frozen=True)
class Sweep:
    """One severity axis.

    Attributes:
        name: the sweep's name (``--sweeps``), also its PNG's name.
        parameter: what the severity measures, for tables and plots; unit: its unit.
        levels: the severities, in the order shown; clean: the level that leaves the cloud unchanged.
        lines: the variants scored at every level (one line each in the plot).
        apply: (cloud, line, level, rng) -> changed cloud; None for the simulated tilt sweep.
    """

    name: str
    parameter: str
    unit: str
    levels: tuple[float, ...]
    clean: float
    lines: tuple[str, ...]
    apply: Apply | None


_AXES = {"roll": 0, "pitch": 1, "yaw": 2}


def _rotate(cloud: Cloud, line: str, level: float, _rng: np.random.Generator) -> Cloud:
    if line == "xyz":
        matrix = rotation_matrix_paper(level)
    else:
        angles = [0.0, 0.0, 0.0]
        angles[_AXES[line]] = math.radians(level)
        matrix = rotation_matrix_rpy(*angles)
    return cloud._replace(points=rotate_points(cloud.points, matrix).astype(np.float32))


SWEEPS: dict[str, Sweep] = {
    s.name: s
    for s in (
        Sweep(
            "rotation",
            "rotation angle",
            "deg",
            (0, 30, 60, 90, 120, 150, 180),
            0,
            ("roll", "pitch", "yaw", "xyz"),
            _rotate,
        ),
        Sweep(
            "crop",
            "half-width of the kept azimuth sector",
            "deg",
            (180, 90, 60, 45, 30),
            180,
            ("crop",),
            lambda c, _line, level, _rng: transforms.crop_sectors(*c, centre_deg=0.0, half_width_deg=level),
        ),
        Sweep("tilt", "sensor pitch", "deg", (0, 5, 12, 25), 0, (), None),
        Sweep(
            "beams",
            "keep every k-th beam",
            "k",
            (1, 2, 4),
            1,
            ("beams",),
            lambda c, _line, level, _rng: transforms.subsample_beams(*c, step=int(level)),
        ),
        Sweep(
            "noise",
            "range noise sigma",
            "m",
            (0, 0.02, 0.05, 0.1, 0.2),
            0,
            ("noise",),
            lambda c, _line, level, rng: transforms.range_noise(*c, rng, sigma_m=level),
        ),
        Sweep(
            "dropout",
            "points dropped",
            "%",
            (0, 10, 30, 50, 70),
            0,
            ("dropout",),
            lambda c, _line, level, rng: transforms.drop_points(*c, rng, fraction=level / 100.0),
        ),
        Sweep(
            "fog",
            "fog extinction coefficient",
            "1/m",
            (0, 0.005, 0.02, 0.06),
            0,
            ("fog",),
            lambda c, _line, level, rng: transforms.fog(*c, rng, extinction_per_m=level),
        ),
        Sweep(
            "snow",
            "returns replaced by snowflake echoes",
            "%",
            (0, 1, 3, 10),
            0,
            ("snow",),
            lambda c, _line, level, rng: transforms.snow(*c, rng, rate=level / 100.0),
        ),
        Sweep(
            "crosstalk",
            "returns moved by crosstalk",
            "%",
            (0, 0.5, 1, 2),
            0,
            ("crosstalk",),
            lambda c, _line, level, rng: transforms.crosstalk(*c, rng, fraction=level / 100.0),
        ),
    )
}
"""Every sweep by name, in the order they run and are reported."""


def _group(sweep: str, line: str, level: float) -> str:
    return f"{sweep}/{line}/{level:g}"


@dataclass
class SweepResult:
    """The numbers of one sweep.

    Attributes:
        sweep: what was varied.
        lines: line -> one row per level: ``level``, ``point_miou``, ``point_accuracy``, ``cell_miou``
            (fractions, None when nothing was labelled), ``points`` (labelled points scored), ``scans``.
        settings: what else fixed the sweep (the tilt's sensor, scene, seed, scans).
    """

    sweep: Sweep
    lines: dict[str, list[dict[str, Any]]]
    settings: dict[str, Any] = field(default_factory=dict)

    def to_markdown(self) -> str:
        """A table: one row per severity, point mIoU / accuracy / cell mIoU / points per line (percent)."""
        sweep = self.sweep
        several = len(self.lines) > 1
        header = [f"{sweep.parameter} ({sweep.unit})"]
        for line in self.lines:
            prefix = f"{line} " if several else ""
            header += [f"{prefix}point mIoU", f"{prefix}point acc.", f"{prefix}cell mIoU", f"{prefix}points"]
        rows = []
        for i, level in enumerate(sweep.levels):
            row = [f"{level:g}"]
            for results in self.lines.values():
                r = results[i]
                row += [
                    percent(r["point_miou"]),
                    percent(r["point_accuracy"]),
                    percent(r["cell_miou"]),
                    str(r["points"]),
                ]
            rows.append(row)
        out = [f"## {sweep.name}", ""]
        if self.settings:
            out += ["; ".join(f"{k} {v}" for k, v in self.settings.items()), ""]
        out += table(header, rows)
        return "\n".join(out) + "\n"

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict: parameter, unit, levels, settings, lines."""
        s = self.sweep
        return {
            "parameter": s.parameter,
            "unit": s.unit,
            "levels": list(s.levels),
            "clean": s.clean,
            "settings": self.settings,
            "lines": self.lines,
        }

    def plot(self, path: PathLike, title: str) -> None:
        """PNG of point mIoU (%) against severity, one line per line (matplotlib Agg), written atomically."""
        import io

        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.figure import Figure

        fig = Figure(figsize=(5.6, 3.8), dpi=110)
        ax = fig.subplots()
        for line, results in self.lines.items():
            y = [math.nan if r["point_miou"] is None else 100.0 * r["point_miou"] for r in results]
            ax.plot(list(self.sweep.levels), y, marker="o", label=line)
        if self.sweep.levels[0] > self.sweep.levels[-1]:
            ax.invert_xaxis()  # severity grows to the right
        ax.set_xticks(list(self.sweep.levels))
        ax.set_xlabel(f"{self.sweep.parameter} ({self.sweep.unit})", fontsize=9)
        ax.set_ylabel("point mIoU (%)", fontsize=9)
        ax.set_ylim(0, 100)  # the same scale in every sweep
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
        ax.legend(fontsize=8)
        ax.set_title(title, fontsize=8, wrap=True)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        with atomic_open(path, "wb") as fh:
            fh.write(buf.getvalue())


@dataclass
class RobustnessReport:
    """Result of :func:`run_robustness`: one :class:`SweepResult` per sweep and every group's metrics;
    ``skipped_sweeps``: sweep name -> why it was not run (the tilt sweep beside real data)."""

    model: str
    data: list[str]
    dataset: str
    scans: int
    skipped: int
    seed: int
    seconds: float
    sweeps: list[SweepResult]
    metrics: SegmentationMetrics
    skipped_sweeps: dict[str, str] = field(default_factory=dict)

    def to_markdown(self) -> str:
        """The title, what was scored, the sweeps left out and why, then one table per sweep."""
        head = [
            f"# Robustness of {self.model}",
            "",
            f"data: {', '.join(self.data) or 'none (simulated tilt only)'} ({self.dataset}); {self.scans} "
            f"labelled scans, seed {self.seed}, {self.seconds:.1f} s. Per-point metrics, SemanticKITTI "
            "convention (spurious returns of fog, snow and crosstalk are labelled 0 and not scored); "
            "percent.",
            "",
        ]
        head += [f"Skipped ({name}): {why}" for name, why in self.skipped_sweeps.items()]
        if self.skipped_sweeps:
            head.append("")
        return "\n".join([*head, *(s.to_markdown() for s in self.sweeps)])

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict with every number (the sweeps and the full report of every group)."""
        return {
            "model": self.model,
            "data": self.data,
            "dataset": self.dataset,
            "scans": self.scans,
            "skipped_unlabelled": self.skipped,
            "seed": self.seed,
            "seconds": self.seconds,
            "sweeps": {s.sweep.name: s.to_dict() for s in self.sweeps},
            "skipped_sweeps": self.skipped_sweeps,
            "report": self.metrics.report(),
        }

    def write(self, out: PathLike) -> list[Path]:
        """Write ``robustness.md``, ``metrics.json`` and ``<sweep>.png`` under ``out``; returns the paths.

        The files are committed together (:func:`sphnet._io.atomic_files`), and the plot of a sweep of
        :data:`SWEEPS` that this report does not hold (left there by an earlier run into ``out``) is
        removed in the same commit: every plot in the folder belongs to its ``metrics.json``.
        """
        folder = Path(out)
        md, js = folder / "robustness.md", folder / "metrics.json"
        paths = [md, js]
        with atomic_files() as files:
            with atomic_open(files.temporary(md), "w") as fh:
                fh.write(self.to_markdown())
            with atomic_open(files.temporary(js), "w") as fh:
                json.dump(self.to_dict(), fh, indent=1, allow_nan=False)
                fh.write("\n")
            for s in self.sweeps:
                png = folder / f"{s.sweep.name}.png"
                s.plot(files.temporary(png), f"{s.sweep.name}: {self.model}")
                paths.append(png)
            written = {s.sweep.name for s in self.sweeps}
            for name in SWEEPS:
                if name not in written:
                    files.remove(folder / f"{name}.png")
        return paths


@dataclass
class _Variant:
    """A changed copy of one scan, as :func:`score` reads samples; ``groups`` are its metric groups."""

    points: np.ndarray
    labels: np.ndarray | None
    scan: Scan
    groups: tuple[str, ...]


def _variant(cloud: Cloud, groups: Sequence[str]) -> _Variant:
    features = {} if cloud.intensity is None else {"intensity": cloud.intensity}
    return _Variant(cloud.points, cloud.labels, Scan(cloud.points, features=features), tuple(groups))


def _variants(sample: Sample, number: int, sweeps: Sequence[Sweep], seed: int) -> Iterator[_Variant]:
    """The clean scan (in every sweep's clean group), then every other (sweep, line, level) of it."""
    clean = Cloud(sample.points, sample.labels, sample.scan.intensity)
    yield _variant(clean, [_group(s.name, line, s.clean) for s in sweeps for line in s.lines])
    for s in sweeps:
        assert s.apply is not None
        for line in s.lines:
            for level in s.levels:
                if level == s.clean:
                    continue
                # one stream per (scan, sweep), the same at every level: nested severities
                rng = np.random.default_rng([seed, number, zlib.crc32(s.name.encode())])
                changed = s.apply(clean, line, float(level), rng)
                if len(changed.points):
                    yield _variant(changed, [_group(s.name, line, level)])


def _rows(report: dict[str, Any], sweep: Sweep, line: str) -> list[dict[str, Any]]:
    """One row per level of ``line`` from ``SegmentationMetrics.report()`` (None where nothing was scored)."""
    rows = []
    for level in sweep.levels:
        group = report["groups"].get(_group(sweep.name, line, level))
        point = {} if group is None else group["point"]
        rows.append(
            {
                "level": level,
                "point_miou": point.get("miou"),
                "point_accuracy": point.get("accuracy"),
                "cell_miou": None if group is None else group["cell"]["miou"],
                "points": point.get("labelled", 0),
                "scans": 0 if group is None else group["scans"],
            }
        )
    return rows


def _simulated_scene(ds: LidarDataset) -> tuple[str, int] | None:
    """(scene kind, seed) of the first scan of ``ds`` when sphnet's simulator wrote it (its ``sensor.yaml``
    names both, so the tilt sweep can simulate the same scenes); None for other data or an empty ``ds``."""
    config = ds[0].scan.metadata.get("sensor_config") if len(ds) else None
    if (
        isinstance(config, dict)
        and isinstance(config.get("seed"), int)
        and isinstance(config.get("scene"), str)
    ):
        return config["scene"], config["seed"]
    return None


def _simulated(ds: LidarDataset) -> bool:
    """Whether ``ds`` holds simulated scans (:func:`_simulated_scene`); an empty dataset counts as simulated
    (it raises later, as every root without labelled scans)."""
    return not len(ds) or _simulated_scene(ds) is not None


def _tilt_source(datasets: Sequence[LidarDataset], seed: int) -> tuple[str, str, int]:
    """(sensor, scene, seed) of the tilt simulation: the first root's first shipped sensor (else hdl64e),
    and for simulated data the scene kind and seed of its first scan's sensor.yaml."""
    if not datasets:
        return DEFAULT_TILT_SENSOR, "urban", seed
    known = set(list_sensors())
    sensor = next((s for s in datasets[0].sensors() if s in known), DEFAULT_TILT_SENSOR)
    scene = _simulated_scene(datasets[0])
    return (sensor, *scene) if scene is not None else (sensor, "urban", seed)


def run_robustness(
    predictor: Predictor,
    data: Sequence[PathLike] = (),
    *,
    model: str = "model",
    dataset: str = "semantickitti",
    split: str | None = None,
    max_scans: int | None = None,
    sweeps: Sequence[str | Sweep] | None = None,
    seed: int = 0,
    threads: int | None = None,
    progress: bool = False,
    **dataset_options: Any,
) -> RobustnessReport:
    """Score ``predictor`` along every sweep of :data:`SWEEPS` named in ``sweeps`` (None: all); an entry may
    also be a :class:`Sweep` of the caller's (e.g. a sweep of :data:`SWEEPS` with other levels).

    Args:
        predictor: the model (e.g. :class:`sphnet.inference.Segmenter`), reused for every scan.
        data: dataset roots in the ``dataset`` adapter's layout; every sweep but ``tilt`` needs one.
        model: how tables name the model (e.g. ``Segmenter.describe()``).
        dataset, split, dataset_options: how to open every root (:func:`sphnet.data.datasets.open_dataset`).
        max_scans: at most this many scans per root (the first ones), and the tilt sweep's scans per pitch
            (default :data:`DEFAULT_TILT_SCANS`).
        seed: seed of the random sweeps (and of the tilt simulation on data that is not simulated).
        threads: torch CPU threads while it runs (None: unchanged).
        progress: progress on stderr (:mod:`sphnet._progress`).

    Raises:
        ConfigError: an unknown sweep, a bad ``max_scans`` / ``seed`` / ``threads``, sweeps that need data
            without data, the tilt sweep named in ``sweeps`` beside data that is not simulated (with
            ``sweeps=None`` it is skipped there instead, named in ``RobustnessReport.skipped_sweeps``).
        InputFileError: a root that does not exist or holds no labelled scan.
    """
    chosen = list(SWEEPS.values()) if sweeps is None else [s for s in sweeps if isinstance(s, Sweep)]
    named = [] if sweeps is None else [s for s in sweeps if not isinstance(s, Sweep)]
    unknown = [str(n) for n in named if n not in SWEEPS]
    if unknown or (sweeps is not None and not list(sweeps)):
        raise ConfigError(
            f"sweeps: expected names among {', '.join(SWEEPS)}, got {', '.join(unknown) or 'none'}"
        )
    chosen += [SWEEPS[n] for n in dict.fromkeys(named)]
    names = [s.name for s in chosen]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"sweeps: each sweep at most once, got {', '.join(twice)} twice")
    for key, value in (("max_scans", max_scans), ("threads", threads)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ConfigError(f"{key}: expected a positive integer or None, got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed: expected an integer >= 0, got {seed!r}")
    on_data = [s for s in chosen if s.name != "tilt"]
    if on_data and not data:
        raise ConfigError(
            f"sweeps {', '.join(s.name for s in on_data)} need a dataset root (DATA); only tilt runs without"
        )
    roots = [Path(d) for d in data]
    for root in roots:
        if not root.exists():
            raise InputFileError(root, "no such dataset folder")
    taxonomy = getattr(predictor, "taxonomy", None) or SPHNET5  # score in the model's classes
    datasets = [open_dataset(dataset, r, split=split, taxonomy=taxonomy, **dataset_options) for r in roots]
    skipped: dict[str, str] = {}
    real = next((root for root, ds in zip(roots, datasets, strict=True) if not _simulated(ds)), None)
    tilts = [s for s in chosen if s.name == "tilt"]
    if tilts and real is not None:
        why = (
            f"the tilt sweep simulates a pitched sensor and cannot tilt the scans of {real}, which are not "
            "simulated (its pitch 0 would not score the data's clean scans)"
        )
        if sweeps is not None:
            raise ConfigError(
                f"sweeps: {why}; run it without DATA (--sweeps tilt), or leave it out of --sweeps"
            )
        skipped["tilt"] = f"{why}; run it without DATA (--sweeps tilt)"
        chosen = [s for s in chosen if s.name != "tilt"]

    threads_before = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    start = time.perf_counter()
    metrics = SegmentationMetrics.of(taxonomy)
    try:
        counts = _score_data(predictor, datasets, roots, on_data, metrics, max_scans, seed, progress)
        report = metrics.report()
        results = [SweepResult(s, {line: _rows(report, s, line) for line in s.lines}) for s in on_data]
        for tilt in (s for s in chosen if s.name == "tilt"):
            results.append(_tilt(predictor, tilt, datasets, metrics, max_scans, seed, progress))
    finally:
        torch.set_num_threads(threads_before)
    order = {n: i for i, n in enumerate(SWEEPS)}
    results.sort(key=lambda r: order.get(r.sweep.name, len(order)))
    return RobustnessReport(
        model=model,
        data=[str(r) for r in roots],
        dataset=dataset,
        scans=counts.scans,
        skipped=counts.skipped,
        seed=seed,
        seconds=time.perf_counter() - start,
        sweeps=results,
        metrics=metrics,
        skipped_sweeps=skipped,
    )


@dataclass
class _Counts:
    """Labelled scans scored and unlabelled scans skipped."""

    scans: int = 0
    skipped: int = 0


def _score_data(
    predictor: Predictor,
    datasets: Sequence[LidarDataset],
    roots: Sequence[Path],
    sweeps: Sequence[Sweep],
    metrics: SegmentationMetrics,
    max_scans: int | None,
    seed: int,
    progress: bool,
) -> _Counts:
    """Read every scan once and score all its variants; counts of labelled and unlabelled scans."""
    counts = _Counts()
    if not sweeps:
        return counts
    per_scan = 1 + sum(len(s.lines) * (len(s.levels) - 1) for s in sweeps)
    for root, ds in zip(roots, datasets, strict=True):
        count = len(ds) if max_scans is None else min(len(ds), max_scans)
        labelled_before = counts.scans

        def samples(ds: LidarDataset = ds, count: int = count) -> Iterator[_Variant]:
            for i in range(count):
                sample = ds[i]
                if sample.labels is None:
                    counts.skipped += 1
                    continue
                number = counts.scans
                counts.scans += 1
                yield from _variants(sample, number, sweeps, seed)

        bar = f"robustness {root.name}" if progress else None
        for _ in score(
            predictor, samples(), metrics, lambda v: v.groups, progress=bar, total=count * per_scan
        ):
            pass
        if counts.scans == labelled_before:
            raise InputFileError(
                root, f"{ds.name}: no labelled scan among the {count} listed; robustness needs labels"
            )
    return counts


def _tilt(
    predictor: Predictor,
    sweep: Sweep,
    datasets: Sequence[LidarDataset],
    metrics: SegmentationMetrics,
    max_scans: int | None,
    seed: int,
    progress: bool,
) -> SweepResult:
    """Simulate the tilted sensor at each pitch of ``sweep`` into a temporary folder and score it (groups
    ``tilt/<sensor>/<pitch>``)."""
    sensor, scene, sim_seed = _tilt_source(datasets, seed)
    scans = DEFAULT_TILT_SCANS if max_scans is None else max_scans
    profile = load_sensor(sensor)
    pitches = sweep.levels
    with tempfile.TemporaryDirectory(prefix="sphnet-tilt-") as tmp:
        mounts = [Mount.for_sensor(profile, pitch=float(p)) for p in pitches]
        write_dataset(
            tmp,
            [profile] * len(pitches),
            scene=scene,
            scans=scans,
            seed=sim_seed,
            mounts=mounts,
            progress=progress,
        )
        simulated = open_dataset("simulated", tmp, taxonomy=getattr(predictor, "taxonomy", None) or SPHNET5)

        def groups(sample: Sample) -> str:
            return _group(sweep.name, sensor, pitches[int(sample.scan_id.split("/")[0])])

        loop = ScoreLoop()
        bar = "robustness tilt" if progress else None
        for _ in score(predictor, simulated, metrics, groups, loop=loop, progress=bar, total=len(simulated)):
            pass
    filled = Sweep(sweep.name, sweep.parameter, sweep.unit, sweep.levels, sweep.clean, (sensor,), None)
    settings = {"sensor": sensor, "scene": scene, "seed": sim_seed, "scans per pitch": scans}
    return SweepResult(filled, {sensor: _rows(metrics.report(), filled, sensor)}, settings)
