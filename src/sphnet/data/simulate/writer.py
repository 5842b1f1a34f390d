"""Write simulated scans as a dataset in the SemanticKITTI layout.

Layout (one sequence per sensor, numbered from ``first_sequence``; a rig is one sequence)::

    OUT/sequences/NN/velodyne/000000.bin    float32 x, y, z, intensity per point (sensor frame)
    OUT/sequences/NN/labels/000000.label    uint32 per point: semantic | instance << 16
    OUT/sequences/NN/sensor.yaml            profile name, scene, seed, mount, frame
    OUT/sequences/NN/sensors/000000.yaml    randomised and rig sequences only: the profile, mount and
                                            point count of each sensor of that scan

Scan ``i`` of every sequence shows the same scene, ``generate_scene(scene, (seed, i))``, so sequences of
different sensors are directly comparable. The noise of sensor ``name`` in scan ``i`` comes from
``np.random.default_rng(sensor_seed((seed, i), name))``. Files are written atomically; an interrupted
run is resumed by calling again with the same arguments (complete scans are skipped).

Randomised sequences (a sensor named :data:`~sphnet.data.simulate.randomize.RANDOM_SENSOR`, or mounts
drawn per scan by a :class:`~sphnet.data.simulate.randomize.Randomization`) draw the setup of scan ``i``
of the ``j``-th sequence with :func:`~sphnet.data.simulate.randomize.sample_setup` from ``(seed, i, j)``
and its noise from ``sensor_seed((seed, i, j), name)`` (rig member ``k``: ``(seed, i, j, k)``). Their
``sensor.yaml`` names the sensor ``random`` (a named sensor on random mounts keeps its name: its points
are still in its own frame) and holds the ranges instead of a mount; a rig's is named ``rig`` (``random``
if a member is random) and its points are merged in the vehicle frame (``frame: vehicle``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from sphnet._io import atomic_open
from sphnet._progress import Progress
from sphnet.data.formats import write_kitti_bin, write_kitti_label
from sphnet.data.sensors import (
    Mount,
    Rig,
    ScanSensor,
    SensorProfile,
    load_sensor,
    scan_sensors_text,
    sensor_yaml_text,
)
from sphnet.data.simulate.generate import SCENE_KINDS, generate_scene
from sphnet.data.simulate.randomize import (
    RANDOM_SENSOR,
    MountRanges,
    Randomization,
    SensorRanges,
    sample_setup,
)
from sphnet.data.simulate.raycast import SimulationOptions, scan_rig, scan_scene, sensor_seed
from sphnet.data.simulate.scene import Scene
from sphnet.errors import ConfigError

__all__ = ["RIG_SENSOR", "simulate_dataset", "write_dataset"]

#: Sensor name of a rig sequence of named sensors (merged clouds in the vehicle frame).
RIG_SENSOR = "rig"


def _complete(*paths: Path) -> bool:
    """The scan's .bin and .label files (and its sensor record, if given) exist with matching sizes."""
    bin_path, label_path, *record = paths
    try:
        nb, nl = bin_path.stat().st_size, label_path.stat().st_size
    except FileNotFoundError:
        return False
    return nb % 16 == 0 and nl * 4 == nb and all(r.is_file() for r in record)


def _member_name(member: SensorProfile | str) -> str:
    return member if isinstance(member, str) else member.name


@dataclass(frozen=True)
class _Sequence:
    """One sequence folder: its sensors (profiles or RANDOM_SENSOR) and mounts (None only for random
    sensors: straight at the drawn profile's height), whether they form a rig, and what varies per scan."""

    folder: Path
    index: int  # position among the sequences of this call: part of a randomised scan's entropy
    members: tuple[SensorProfile | str, ...]
    mounts: tuple[Mount | None, ...]
    rig: bool
    randomize: Randomization | None  # None: the same sensor and mount in every scan

    @property
    def varies(self) -> bool:
        """Scans differ in their sensors or mounts (or merge a rig): each gets a sensor record."""
        return self.rig or self.randomize is not None

    @property
    def name(self) -> str:
        """The sensor name of ``sensor.yaml`` (what the dataset readers report)."""
        if RANDOM_SENSOR in self.members:
            return RANDOM_SENSOR
        return RIG_SENSOR if self.rig else _member_name(self.members[0])

    def yaml_text(self, scene: str, seed: int) -> str:
        extra: dict[str, object] = {}
        drawn = self.randomize is not None and self.randomize.mount is not None
        if self.rig:
            extra["rig"] = [
                {"sensor": _member_name(m), "mount": None if drawn or mount is None else mount.to_dict()}
                for m, mount in zip(self.members, self.mounts, strict=True)
            ]
        if self.randomize is not None:
            draws = self.randomize.to_dict()
            if RANDOM_SENSOR not in self.members:
                del draws["sensor"]  # named sensors: only their mounts are drawn
            extra["randomize"] = draws
        mount = None if self.varies else self.mounts[0]
        return sensor_yaml_text(
            self.name, scene, seed, mount, frame="vehicle" if self.rig else "sensor", extra=extra
        )

    def paths(self, name: str) -> tuple[Path, ...]:
        """The files of scan ``name``: .bin, .label (and the sensor record where scans vary)."""
        files = (self.folder / "velodyne" / f"{name}.bin", self.folder / "labels" / f"{name}.label")
        return (*files, self.folder / "sensors" / f"{name}.yaml") if self.varies else files

    def write_scan(self, world: Scene, seed: int, i: int, options: SimulationOptions | None) -> None:
        """Simulate and write scan ``i`` (the record first: a complete .label implies a record)."""
        paths = self.paths(f"{i:06d}")
        if not self.varies:
            profile = self.members[0]
            scan = scan_scene(
                world, profile, self.mounts[0], options, sensor_seed((seed, i), _member_name(profile))
            )
            write_kitti_bin(paths[0], scan.points, scan.intensity)
            write_kitti_label(paths[1], scan.semantic, scan.instance)
            return
        # a drawn sensor can look past the whole scene (a narrow field pitched up at the sky): draw again,
        # deterministically, until the scan has points (the first draw keeps the entropy it always had)
        for attempt in range(_MAX_DRAWS):
            entropy = (seed, i, self.index) if attempt == 0 else (seed, i, self.index, _REDRAW, attempt)
            setup = sample_setup(self.members, self.mounts, self.randomize or Randomization(), entropy)
            rig = Rig(tuple(p for p, _ in setup), tuple(m for _, m in setup))
            if self.rig:
                seeds = [sensor_seed((*entropy, k), p.name) for k, (p, _) in enumerate(setup)]
                merged = scan_rig(world, rig, options, seeds)
                cloud, scans = merged, merged.scans
            else:
                ((profile, mount),) = setup
                cloud = scan_scene(world, profile, mount, options, sensor_seed(entropy, profile.name))
                scans = (cloud,)
            if len(cloud) >= MIN_RANDOMISED_POINTS:
                break
        else:
            raise ConfigError(
                f"{paths[0]}: {_MAX_DRAWS} drawn sensor setups all saw fewer than {MIN_RANDOMISED_POINTS} "
                "points of the scene; widen the sensor or mount ranges"
            )
        record = [ScanSensor(p, m, len(s)) for (p, m), s in zip(setup, scans, strict=True)]
        with atomic_open(paths[2], "w") as fh:
            fh.write(scan_sensors_text(record))
        write_kitti_bin(paths[0], cloud.points, cloud.intensity)
        write_kitti_label(paths[1], cloud.semantic, cloud.instance)


MIN_RANDOMISED_POINTS = 1000
"""A randomised scan with fewer points is drawn again (up to ``_MAX_DRAWS`` times): training needs points."""
_MAX_DRAWS = 16
_REDRAW = 7919  # marks the entropy of a redraw apart from the first draw and the rig members


def write_dataset(
    out: str | os.PathLike[str],
    sensors: Sequence[str | SensorProfile] | str,
    scene: str = "urban",
    scans: int = 10,
    seed: int = 0,
    mounts: Sequence[Mount | None] | None = None,
    options: SimulationOptions | None = None,
    first_sequence: int = 0,
    progress: bool = True,
    randomize: Randomization | None = None,
    rig: bool = False,
) -> list[Path]:
    """Simulate ``scans`` scans per sensor and write them under ``out`` (SemanticKITTI layout).

    Args:
        out: dataset root; ``out/sequences/NN`` is created per sensor.
        sensors: profile names, profile paths or profiles (one sequence each); ``"random"``: a sensor drawn
            per scan from ``randomize.sensor``.
        scene: scene kind, one of ``SCENE_KINDS``.
        scans: scans per sequence (>= 1).
        seed: base seed (int >= 0).
        mounts: one mount per sensor (None entries: straight at the profile's height); ignored where
            ``randomize.mount`` draws the mounts.
        options: sensor-model options (default: realistic).
        first_sequence: number of the first sequence folder.
        progress: report progress on stderr (a bar on a terminal, else a line every 30 s and at the end;
            :mod:`sphnet._progress`).
        randomize: what is drawn anew per scan (random sensors' ranges, mount ranges); None: only the
            ``"random"`` sensors are drawn, from the default ranges.
        rig: all ``sensors`` form one rig: one sequence whose scans merge them in the vehicle frame.

    Returns:
        The sequence folders, in the order of ``sensors`` (one folder for a rig).

    Raises:
        ConfigError: bad arguments, or a sequence folder that already holds a different simulation.
    """
    if isinstance(sensors, str | SensorProfile):
        sensors = [sensors]
    entries = [RANDOM_SENSOR if s == RANDOM_SENSOR else load_sensor(s) for s in sensors]
    if not entries:
        raise ConfigError("write_dataset: give at least one sensor")
    if scene not in SCENE_KINDS:
        raise ConfigError(f"unknown scene '{scene}'; choose one of {', '.join(SCENE_KINDS)}")
    if isinstance(scans, bool) or not isinstance(scans, int) or scans < 1:
        raise ConfigError(f"scans must be a positive integer, got {scans!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    n_seq = 1 if rig else len(entries)
    if not isinstance(first_sequence, int) or first_sequence < 0 or first_sequence + n_seq > 100:
        raise ConfigError(f"sequence numbers must stay in 00..99, got first_sequence={first_sequence!r}")
    mounts = list(mounts) if mounts is not None else [None] * len(entries)
    if len(mounts) != len(entries):
        raise ConfigError(f"got {len(entries)} sensors but {len(mounts)} mounts; give one mount per sensor")
    if randomize is None and RANDOM_SENSOR in entries:
        randomize = Randomization()
    root = Path(out)
    groups = [list(range(len(entries)))] if rig else [[j] for j in range(len(entries))]
    sequences = []
    for j, group in enumerate(groups):
        members = tuple(entries[k] for k in group)
        varying = randomize is not None and (RANDOM_SENSOR in members or randomize.mount is not None)
        fixed = tuple(
            Mount.for_sensor(e) if m is None and isinstance(e, SensorProfile) else m
            for e, m in ((entries[k], mounts[k]) for k in group)
        )
        sequences.append(
            _Sequence(
                folder=root / "sequences" / f"{first_sequence + j:02d}",
                index=j,
                members=members,
                mounts=fixed,
                rig=rig,
                randomize=randomize if varying else None,
            )
        )
    for seq in sequences:
        text = seq.yaml_text(scene, seed)
        meta = seq.folder / "sensor.yaml"
        if meta.exists():
            old = meta.read_text()
            if old != text:
                differ = [
                    line.split("#")[0].strip() for line in old.splitlines() if line not in text.splitlines()
                ]
                raise ConfigError(
                    f"{meta} belongs to another simulation ({'; '.join(differ)}); resume with the "
                    "same sensor, scene, seed and mount, or choose another output folder"
                )
        else:
            with atomic_open(meta, "w") as fh:
                fh.write(text)
    bar = None
    if progress:
        bar = Progress(total=scans * len(sequences), desc="simulate")
    try:
        for i in range(scans):
            todo = [seq for seq in sequences if not _complete(*seq.paths(f"{i:06d}"))]
            if bar is not None:
                bar.update(len(sequences) - len(todo))
            if not todo:
                continue
            world = generate_scene(scene, (seed, i))
            for seq in todo:
                seq.write_scan(world, seed, i, options)
                if bar is not None:
                    bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return [seq.folder for seq in sequences]


def simulate_dataset(
    out: str | os.PathLike[str],
    sensors: Sequence[str],
    scene: str = "urban",
    scans: int = 10,
    seed: int = 0,
    height: float | None = None,
    x: float = 0.0,
    y: float = 0.0,
    roll_deg: float = 0.0,
    pitch_deg: float = 0.0,
    yaw_deg: float = 0.0,
    ego_speed: float = 0.0,
    progress: bool = True,
    randomize: str | Sequence[str] = (),
    rig: bool = False,
    sensor_ranges: SensorRanges | None = None,
    mount_ranges: MountRanges | None = None,
) -> list[Path]:
    """:func:`write_dataset` with one mount pose for every sensor (the ``sphnet simulate`` command).

    Args:
        sensors: names or profile paths (``random``: drawn per scan); entries may hold several
            comma-separated names. May be empty with ``randomize`` ``sensor``: one random sensor.
        height: mount z in metres (default: each profile's mount_height).
        x, y, roll_deg, pitch_deg, yaw_deg: the rest of the mount pose (degrees for angles).
        ego_speed: forward speed of the vehicle during each sweep, m/s (0: static).
        randomize: what to draw per scan, ``sensor`` and/or ``mount`` (comma-separated or a list):
            ``sensor`` makes every sensor random, ``mount`` draws every mount (then the fixed pose
            arguments must keep their defaults).
        rig: merge all sensors into one sequence in the vehicle frame.
        sensor_ranges, mount_ranges: the ranges of the draws (default: :class:`SensorRanges`,
            :class:`MountRanges`).
    """
    names = [n.strip() for entry in sensors for n in str(entry).split(",") if n.strip()]
    parts = [randomize] if isinstance(randomize, str) else list(randomize)
    what = {w.strip() for part in parts for w in str(part).split(",") if w.strip()}
    if what - {"sensor", "mount"}:
        raise ConfigError(f"--randomize takes 'sensor' and/or 'mount', got {', '.join(sorted(what))}")
    if "sensor" in what:
        if any(n != RANDOM_SENSOR for n in names):
            raise ConfigError(
                f"--randomize sensor draws every sensor; give no --sensor or '--sensor {RANDOM_SENSOR}' "
                f"(got {', '.join(names)})"
            )
        names = names or [RANDOM_SENSOR]
    if not names:
        raise ConfigError("give at least one sensor (e.g. --sensor hdl64e, or --sensor random)")
    profiles = [n if n == RANDOM_SENSOR else load_sensor(n) for n in names]
    if height is not None and not (0.0 < float(height) < 100.0):
        raise ConfigError(f"mount height must be in (0, 100) m, got {height}")
    pose = {"x": x, "y": y, "roll": roll_deg, "pitch": pitch_deg, "yaw": yaw_deg}
    if "mount" in what and (height is not None or any(v != 0 for v in pose.values())):
        raise ConfigError("--randomize mount draws every mount pose; drop the fixed pose options")
    if height is not None:
        pose["z"] = float(height)
    mounts = [
        None if p == RANDOM_SENSOR and height is None and not any(pose.values()) else _mount(p, pose)
        for p in profiles
    ]
    options = SimulationOptions(ego_velocity=(float(ego_speed), 0.0, 0.0))
    draws = Randomization(
        sensor=sensor_ranges, mount=(mount_ranges or MountRanges()) if "mount" in what else None
    )
    return write_dataset(
        out,
        profiles,
        scene=scene,
        scans=scans,
        seed=seed,
        mounts=mounts,
        options=options,
        progress=progress,
        randomize=draws if (what or RANDOM_SENSOR in names) else None,
        rig=rig,
    )


def _mount(profile: SensorProfile | str, pose: dict[str, float]) -> Mount:
    """The fixed pose for ``profile`` (a random sensor without a height gets the KITTI height 1.73 m)."""
    return Mount(**pose) if isinstance(profile, str) else Mount.for_sensor(profile, **pose)
