"""Robustness before and after: the robustness reports of several models side by side, against the targets.

Writes docs/robustness.md (+ .json beside it) and docs/robustness/compare-<sweep>.png from the reports that
``sphnet robustness`` wrote under docs/robustness/<model>/sim (simulated validation scans) and
docs/robustness/<model>/real (real scans); it runs no network. Run: ``python -m benchmarks.robustness``.
The commands that write the reports are :data:`COMMANDS` (printed in the document); a model whose folder is
missing is left out of the tables.

Targets (relative figures are ratios of point mIoU to the same model's clean figure on the same scans):
azimuth crop +-45 deg >= 0.9 x and +-90 deg >= 0.95 x the full scan; a physically pitched sensor 12 deg
>= 0.9 x and 25 deg >= 0.8 x the straight one; pure rotations within 1.5 points of the unrotated scans at
every angle; real scans >= 45 % point mIoU.
"""

from __future__ import annotations

import argparse
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks._common import ROOT
from sphnet._io import atomic_open
from sphnet._markdown import percent

FOLDER = ROOT / "docs" / "robustness"

#: (folder name, the MODEL of COMMANDS, what the model is and how it was made) in the order of the tables:
#: before, after, the bundled models.
MODELS: tuple[tuple[str, str, str], ...] = (
    (
        "sphnet_small_sim",
        "sphnet_small_sim",
        "before: the first bundled model (`sphnet_small`, bandwidth 32, `configs/small-sim.yaml`: fixed "
        "sensors, straight mounts, z-rotations only)",
    ),
    (
        "small_robust_v1",
        "runs/small-robust-v1/best.pt",
        "after: the same preset, epochs and scans on the robust data and augmentations, with the first "
        "model's optimiser settings (lr 0.002, batch 4); `configs/small-robust.yaml` with `--set "
        "optimizer.lr=0.002`; its 8 epochs took 69 min of wall time at the lowest priority beside other jobs "
        "on the 2-core Intel Xeon machine, the first model's 21 min alone",
    ),
    (
        "small_robust",
        "runs/small-robust/best.pt",
        "after, fitted to the short schedule: the same with lr 0.005 (`configs/small-robust.yaml`; its 8 "
        "epochs took 20 min of wall time beside one other training on the 2-core Intel Xeon machine, one "
        "thread each)",
    ),
    (
        "small_robust_spread",
        "runs/small-robust-spread/best.pt",
        "the same with batch 2 and the cells' depth spread as a third input, as the bundled model reads it "
        "(the `--set` line in `configs/small-robust.yaml`; 20 min likewise)",
    ),
    (
        "sphnet_hr128_sim",
        "sphnet_hr128_sim",
        "the second bundled model (`sphnet_hr128`, bandwidth 128 with a point head; `configs/bundled.yaml` "
        "without the spread channel)",
    ),
    (
        "sphnet_hr128_spread_sim",
        "sphnet_hr128_spread_sim",
        "the third bundled model: the same architecture, data and recipe, its cells also reading their depth "
        "spread (`configs/bundled.yaml`)",
    ),
    (
        "sphnet_hr128_spread_sim2",
        "sphnet_hr128_spread_sim2",
        "the fourth bundled model: the third's recipe on the simulator with denser foliage; its simulated "
        "report is on the `data/sim-val` of that simulator (the same scenes, denser crowns, bushes and "
        "hedges), the rows above on the earlier one's",
    ),
)

#: How each model's reports were written (MODEL: a checkpoint or bundled model name; REAL: real scans).
COMMANDS = (
    "sphnet robustness --model MODEL data/sim-val --out docs/robustness/NAME/sim --threads 1",
    "sphnet robustness --model MODEL REAL --sweeps rotation,crop,beams,noise,dropout "
    "--out docs/robustness/NAME/real --threads 1",
    "sphnet ceiling data/sim-val --dataset simulated --projections b32,b128 "
    "--out docs/robustness/ceiling/sim",
    "sphnet ceiling REAL --projections b32,b128 --out docs/robustness/ceiling/real",
    "python -m benchmarks.robustness",
)

#: What the tables show, in words (kept free of numbers, which live in the tables it precedes).
READING = """\
Reading:

- The robust data and augmentations remove the view collapse at the first model's bandwidth: crops and
  physically tilted mounts no longer break the small preset, and its rotation curves stay flat (its S2 and
  SO(3) layers are rotation-equivariant, and the data now holds tilted sensors). With the first model's
  budget spread over random sensors, mounts and the off-road scene, though, the small preset fits none of
  them well at the first model's learning rate: its full-scan figure barely moves and its real-scan figure
  falls, most on man-made and ground. A learning rate fitted to the 304 steps meets every simulated crop,
  tilt and rotation target and lifts the full-scan figure above the first model's, but brings the
  real-scan figure only part of the way back. The data does not reach the real-scan target at bandwidth
  32 and that budget: on the real frames the small preset calls about a fifth of the ground vehicle, and
  its vehicle IoU stays below the first model's.
- The depth spread lifts the small preset's full-scan and real-scan figures most (man-made and
  vegetation) but costs it the crop ratios and its rotation invariance: a cell's spread grows with the
  cell's extent, which the Driscoll-Healy grid varies with latitude, so a roll that moves the scan's
  horizon off the equator changes the input by more than a rotation.
- Resolution, the point head and about five times the training time reach every crop, tilt and real-scan
  target with the second bundled model, and its real-scan figure gains most where the first model failed
  (vegetation and vehicles). Its one regression is rotation: its S2 grid layers are equivariant about z
  only and it has seen roll and pitch up to 30 deg, so rolled or pitched scans beyond that lose most of
  their accuracy, while the first model stays flat. Scans in arbitrary orientations need the first model
  or training with `augmentation.rotation: so3`.
- The ceiling table bounds what any network can reach at a bandwidth: the per-point mIoU of oracle cell
  labels through each decoder. The small presets reach about half of their bandwidth's kNN ceiling, on
  the simulated and on the real scans alike; the real-scan target asks for more than two thirds of the
  real frames' ceiling at bandwidth 32, which neither the data nor the learning rate comes near at that
  budget, while the bundled models' bandwidth 128 raises the ceiling itself.
- The weather-like corruptions (fog, snow) cost the first model almost everything and the second model a
  part; beams, noise and dropout barely matter to either.
- The third bundled model reads each cell's depth spread besides its closest return. On the full simulated
  scans that adds more than any earlier step, and it keeps every tilt target. It keeps less of its
  full-scan figure under crops (though more in absolute terms than the second model), loses more under fog
  and snow (spurious returns inside a cell raise its spread) and stays as little rotation-invariant as the
  second; on the real frames it is level with the second model.
- The fourth bundled model is the third's recipe on denser simulated foliage, whose depth spread matches
  the real frames' vegetation. Its simulated rows are on the denser scenes, so they compare with the rows
  above in ratios rather than levels. On the real frames, the same scans for every model, its level rises;
  range noise still raises it a little at a few centimetres but no longer at a decimetre, where the third
  model gained most: its foliage now scatters in depth about as the real frames' does. On simulated scans
  it loses more than the third model under a decimetre of range noise, fog and snow, which add scatter
  that now crosses the smaller margin between foliage and solid surfaces.
"""
COLOURS = ("tab:red", "tab:orange", "tab:green", "tab:olive", "tab:blue", "tab:purple", "tab:brown")
SIM_SWEEPS = ("rotation", "crop", "tilt", "beams", "noise", "dropout", "fog", "snow", "crosstalk")
REAL_SWEEPS = ("rotation", "crop", "beams", "noise", "dropout")


@dataclass(frozen=True)
class Target:
    """One target: ``sweep``'s point mIoU at ``level`` divided by its clean level's, at least ``ratio``."""

    name: str
    sweep: str
    level: float
    ratio: float


RATIO_TARGETS = (
    Target("azimuth crop +-45 deg / full scan", "crop", 45, 0.9),
    Target("azimuth crop +-90 deg / full scan", "crop", 90, 0.95),
    Target("HDL-64E pitched 12 deg / straight", "tilt", 12, 0.9),
    Target("HDL-64E pitched 25 deg / straight", "tilt", 25, 0.8),
)
ROTATION_SPREAD_POINTS = 1.5
REAL_MIOU = 0.45


def _load(path: Path) -> dict[str, Any] | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _curve(report: dict[str, Any], sweep: str, line: str | None = None) -> dict[float, float | None]:
    """level -> point mIoU (fraction) of one line of a sweep (its only line when ``line`` is None)."""
    lines = report["sweeps"][sweep]["lines"]
    rows = lines[line] if line is not None else next(iter(lines.values()))
    return {float(r["level"]): r["point_miou"] for r in rows}


def _clean(report: dict[str, Any], sweep: str) -> float | None:
    return _curve(report, sweep)[float(report["sweeps"][sweep]["clean"])]


def ratio(report: dict[str, Any] | None, target: Target) -> float | None:
    """Point mIoU at the target's level over the clean level's, or None when either is missing."""
    if report is None or target.sweep not in report["sweeps"]:
        return None
    value, clean = _curve(report, target.sweep).get(float(target.level)), _clean(report, target.sweep)
    return None if value is None or not clean else value / clean


def rotation_spread(report: dict[str, Any] | None) -> float | None:
    """Largest |mIoU(angle) - mIoU(0)| in points over every rotation line and angle."""
    if report is None or "rotation" not in report["sweeps"]:
        return None
    spread = 0.0
    for line in report["sweeps"]["rotation"]["lines"]:
        curve = _curve(report, "rotation", line)
        base = curve[0.0]
        spread = max(spread, *(abs(v - base) * 100.0 for v in curve.values() if v is not None and base))
    return spread


def _num(x: float | None, fmt: str = ".2f") -> str:
    return "–" if x is None else format(x, fmt)


def _met(x: float | None, ok: bool) -> str:
    return "" if x is None else (" (met)" if ok else " (missed)")


def _row(label: str, cells: list[str]) -> str:
    return "| " + " | ".join([label, *cells]) + " |"


def _plot(sweep: str, reports: dict[str, dict[str, Any]], path: Path) -> None:
    """One PNG: point mIoU against severity, one colour per model, one line style per sweep line."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0), dpi=110)
    ax = fig.subplots()
    styles = ("-", "--", ":", "-.")
    first = next(iter(reports.values()))["sweeps"][sweep]
    order = [n for n, *_ in MODELS]
    for name, report in reports.items():
        colour = COLOURS[order.index(name) % len(COLOURS)]  # one colour per model in every plot
        lines = report["sweeps"][sweep]["lines"]
        for style, line in zip(styles, lines, strict=False):
            levels = [r["level"] for r in lines[line]]
            y = [math.nan if r["point_miou"] is None else 100.0 * r["point_miou"] for r in lines[line]]
            label = name if len(lines) == 1 else f"{name} {line}"
            ax.plot(levels, y, style, color=colour, marker="o", markersize=3, label=label)
    levels = first["levels"]
    if levels[0] > levels[-1]:
        ax.invert_xaxis()  # severity grows to the right
    ax.set_xticks(levels)
    ax.set_xlabel(f"{first['parameter']} ({first['unit']})", fontsize=9)
    ax.set_ylabel("point mIoU (%)", fontsize=9)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=8)
    ax.legend(fontsize=7, ncol=2 if len(first["lines"]) > 1 else 1)
    ax.set_title(f"{sweep}: simulated validation scans", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    with atomic_open(path, "wb") as fh:
        fh.write(buf.getvalue())


def _sweep_table(sweep: str, reports: dict[str, dict[str, Any]]) -> list[str]:
    """Rows = severities, columns = model (x line): point mIoU in percent."""
    present = {n: r for n, r in reports.items() if sweep in r["sweeps"]}
    if not present:
        return []
    first = next(iter(present.values()))["sweeps"][sweep]
    columns = [(n, line) for n, r in present.items() for line in r["sweeps"][sweep]["lines"]]
    several = len(first["lines"]) > 1
    header = [f"{first['parameter']} ({first['unit']})"] + [
        f"{n} {ln}" if several else n for n, ln in columns
    ]
    out = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * len(columns)]
    for level in first["levels"]:
        row = [f"{level:g}"]
        row += [percent(_curve(present[n], sweep, ln).get(float(level))) for n, ln in columns]
        out.append("| " + " | ".join(row) + " |")
    return out


def _class_table(reports: dict[str, dict[str, Any]], title: str) -> list[str]:
    """Per-class point IoU of the clean scans (the crop sweep's full-scan group) per model."""
    rows: list[str] = []
    for name, report in reports.items():
        group = report["report"]["groups"].get("crop/crop/180")
        if group is None:
            continue
        iou = group["point"]["iou"]
        if not rows:
            rows = [_row(title, [*iou, "mIoU"]), "|---|" + "---:|" * (len(iou) + 1)]
        rows.append(
            f"| {name} | "
            + " | ".join(percent(v) for v in iou.values())
            + f" | {percent(group['point']['miou'])} |"
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", type=Path, default=FOLDER, help="where the models' report folders are")
    args = parser.parse_args()
    folder: Path = args.folder
    sim = {n: r for n, *_ in MODELS if (r := _load(folder / n / "sim" / "metrics.json")) is not None}
    real = {n: r for n, *_ in MODELS if (r := _load(folder / n / "real" / "metrics.json")) is not None}
    if not sim and not real:
        raise SystemExit(f"{folder}: no report of any model of MODELS; run the commands in {__file__} first")

    summary: dict[str, dict[str, Any]] = {}
    for name, *_ in MODELS:
        s, r = sim.get(name), real.get(name)
        if s is None and r is None:
            continue
        summary[name] = {
            "full_scan_sim": None if s is None else _clean(s, "crop"),
            **{t.name: ratio(s, t) for t in RATIO_TARGETS},
            "rotation_spread_points": rotation_spread(s),
            "real": None if r is None else _clean(r, "crop"),
            "real_crop_90": None if r is None else _curve(r, "crop").get(90.0),
            "real_crop_45": None if r is None else _curve(r, "crop").get(45.0),
        }

    intro = (
        "Written by `python -m benchmarks.robustness` from the reports of `sphnet robustness` in "
        "`docs/robustness/<model>/sim` (the 24 simulated validation scans of `data/sim-val`: HDL-64E, "
        "VLP-16, OS1-64, 8 each, `sphnet simulate --sensor hdl64e,vlp16,os1_64 --scans 8 --seed 1000`; the "
        "tilt sweep simulates its HDL-64E scans itself) and `docs/robustness/<model>/real` (the three real "
        "SemanticKITTI frames of the workplace's shared data, measured only: never trained or tuned on). "
        "Per-point mIoU, SemanticKITTI convention (classes present), percent. Each report folder holds the "
        "full tables, metrics.json and one plot per sweep."
    )
    lines = [
        "# Robustness: before and after the robust training data",
        "",
        intro,
        "",
        "Models:",
        "",
        *[f"- `{n}`: {what}" for n, _, what in MODELS if n in summary],
        "",
        "Commands (MODEL: " + ", ".join(f"`{m}`" for _, m, _ in MODELS) + "):",
        "",
        "```",
        *COMMANDS,
        "```",
        "",
        READING,
        "## Targets",
        "",
        _row("target", [f"`{n}`" for n in summary]),
        "|---|" + "---:|" * len(summary),
        _row("full scan, simulated validation", [percent(v["full_scan_sim"]) for v in summary.values()]),
    ]
    for t in RATIO_TARGETS:
        cells = [_num(v[t.name]) + _met(v[t.name], (v[t.name] or 0) >= t.ratio) for v in summary.values()]
        lines.append(_row(f"{t.name} >= {t.ratio:g} x", cells))
    spreads = [v["rotation_spread_points"] for v in summary.values()]
    cells = [_num(x, ".1f") + _met(x, (x or 0) <= ROTATION_SPREAD_POINTS) for x in spreads]
    lines.append(_row(f"largest rotation change (points) <= {ROTATION_SPREAD_POINTS:g}", cells))
    cells = [percent(v["real"]) + _met(v["real"], (v["real"] or 0) >= REAL_MIOU) for v in summary.values()]
    lines.append(_row(f"real SemanticKITTI frames >= {100 * REAL_MIOU:g} %", cells))
    for key, label in (("real_crop_90", "+-90"), ("real_crop_45", "+-45")):
        lines.append(_row(f"real frames cropped to {label} deg", [percent(v[key]) for v in summary.values()]))
    lines.append("")

    if sim:
        lines += ["## Sweeps on the simulated validation scans", ""]
        for sweep in SIM_SWEEPS:
            table = _sweep_table(sweep, sim)
            if not table:
                continue
            png = folder / f"compare-{sweep}.png"
            _plot(sweep, {n: r for n, r in sim.items() if sweep in r["sweeps"]}, png)
            lines += [f"### {sweep}", "", f"![{sweep}](robustness/{png.name})", "", *table, ""]
        lines += [*_class_table(sim, "simulated, per class"), ""]
    if real:
        lines += ["## Sweeps on the real SemanticKITTI frames", ""]
        for sweep in REAL_SWEEPS:
            table = _sweep_table(sweep, real)
            if table:
                lines += [f"### {sweep} (real)", "", *table, ""]
        lines += [*_class_table(real, "real, per class"), ""]

    ceilings = [(k, c) for k in ("sim", "real") if (c := _load(folder / "ceiling" / k / "ceiling.json"))]
    if ceilings:
        lines += [
            "## Ceiling: oracle cell labels at each bandwidth",
            "",
            "Written by `sphnet ceiling` into `docs/robustness/ceiling/<sim|real>`: every cell labelled with "
            "its closest point's true class, decoded to the points as inference does (point mIoU, percent).",
            "",
            "| scans | projection | cell | kNN | bilinear |",
            "|---|---|---:|---:|---:|",
        ]
        for k, c in ceilings:
            for row in c["rows"]:
                d = row["decoders"]
                cells = [percent(d[k]["miou"]) if k in d else "–" for k in ("cell", "knn", "bilinear")]
                lines.append(_row(f"{k} ({row['data']})", [row["projection"], *cells]))
        lines.append("")

    md = folder.parent / "robustness.md"
    with atomic_open(md, "w") as fh:
        fh.write("\n".join(lines).rstrip() + "\n")
    with atomic_open(folder.parent / "robustness.json", "w") as fh:
        json.dump(summary, fh, indent=1)
    print(f"wrote {md}")


if __name__ == "__main__":
    main()
