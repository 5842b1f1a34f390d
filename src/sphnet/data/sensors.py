"""LiDAR sensor profiles, mount poses and rigs of several sensors.

Conventions:
    * Frames are right-handed, z up, lengths in metres. The *vehicle frame* has its origin on the ground
      under the vehicle, x forward, y left. The *sensor frame* has its origin at the optical centre,
      x forward, z along the spin axis.
    * A beam with elevation ``e`` (degrees, positive up) fired at column ``c`` of ``W`` points along
      ``d = (cos e cos a, cos e sin a, sin e)`` with azimuth ``a = 2 pi c / W + azimuth_offset``
      (counter-clockwise from +x). Convention: beam e = 0 at column 0 points along +x.
    * ``Mount(x, y, z, roll, pitch, yaw)`` places the sensor in the vehicle frame: a point ``p_s`` in the
      sensor frame is ``p_v = R p_s + t`` in the vehicle frame, ``R = Rz(yaw) Ry(pitch) Rx(roll)``
      (:func:`sphnet.projection.rotations.rotation_matrix_rpy`), ``t = (x, y, z)``. Mount angles are in
      **degrees**.

Profiles are YAML files shipped in ``sphnet/data/sensor_profiles/``; :func:`load_sensor` takes a profile
name or the path of such a file, :func:`list_sensors` names the shipped ones.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sphnet.errors import ConfigError, InputFileError
from sphnet.projection.rotations import rotation_matrix_rpy

__all__ = [
    "Mount",
    "Rig",
    "ScanSensor",
    "SensorProfile",
    "list_sensors",
    "load_sensor",
    "profiles_dir",
    "read_scan_sensors",
    "read_sensor_yaml",
    "scan_sensors_text",
    "sensor_yaml_text",
]

_PROFILES_DIR = Path(__file__).with_name("sensor_profiles")


def profiles_dir() -> Path:
    """Folder of the shipped sensor profiles (``*.yaml``)."""
    return _PROFILES_DIR


@dataclass(frozen=True)
class SensorProfile:
    """Intrinsics of a spinning LiDAR.

    Attributes:
        name: profile name (the YAML file stem for shipped profiles).
        elevation_deg: `[beams]` elevation of each beam in degrees, in the sensor's ring order (any order).
        columns: firings per revolution (range-image width).
        azimuth_offset_deg: `[beams]` azimuth offset of each beam in degrees (0 where unknown).
        min_range, max_range: valid returns lie in [min_range, max_range] metres.
        range_noise: standard deviation of the range error, metres.
        range_resolution: quantisation step of reported ranges, metres (0: none).
        mount_height: usual height of the sensor above the ground, metres.
        rate_hz: revolutions per second (sweep time = 1 / rate_hz).
        description, dataset: free text.
    """

    name: str
    elevation_deg: tuple[float, ...]
    columns: int
    azimuth_offset_deg: tuple[float, ...] = ()
    min_range: float = 1.0
    max_range: float = 120.0
    range_noise: float = 0.02
    range_resolution: float = 0.0
    mount_height: float = 1.73
    rate_hz: float = 10.0
    description: str = ""
    dataset: str = ""

    def __post_init__(self) -> None:
        where = f"sensor profile {self.name!r}"
        if len(self.elevation_deg) < 1:
            raise ConfigError(f"{where}: elevation_deg must list at least one beam")
        if any(not (-90.0 < e < 90.0) for e in self.elevation_deg):
            raise ConfigError(f"{where}: elevation_deg values must lie in (-90, 90) degrees")
        if not self.azimuth_offset_deg:
            object.__setattr__(self, "azimuth_offset_deg", (0.0,) * len(self.elevation_deg))
        if len(self.azimuth_offset_deg) != len(self.elevation_deg):
            raise ConfigError(
                f"{where}: azimuth_offset_deg has {len(self.azimuth_offset_deg)} entries, "
                f"expected one per beam ({len(self.elevation_deg)})"
            )
        if self.columns < 1:
            raise ConfigError(f"{where}: columns must be a positive integer, got {self.columns}")
        if not (0.0 <= self.min_range < self.max_range):
            raise ConfigError(
                f"{where}: need 0 <= min_range < max_range, got {self.min_range}, {self.max_range}"
            )
        if self.range_noise < 0 or self.range_resolution < 0 or self.rate_hz <= 0:
            raise ConfigError(f"{where}: range_noise and range_resolution must be >= 0 and rate_hz > 0")

    @property
    def beams(self) -> int:
        """Number of beams (range-image height)."""
        return len(self.elevation_deg)

    @property
    def fov_up_deg(self) -> float:
        """Elevation of the highest beam, degrees."""
        return max(self.elevation_deg)

    @property
    def fov_down_deg(self) -> float:
        """Elevation of the lowest beam, degrees (negative below the horizon)."""
        return min(self.elevation_deg)

    @property
    def vertical_fov_deg(self) -> float:
        """fov_up_deg - fov_down_deg."""
        return self.fov_up_deg - self.fov_down_deg

    @property
    def sweep_time(self) -> float:
        """Seconds per revolution, 1 / rate_hz."""
        return 1.0 / self.rate_hz

    def elevation_rad(self) -> np.ndarray:
        """`[beams]` beam elevations in radians, ring order."""
        return np.deg2rad(np.asarray(self.elevation_deg, dtype=np.float64))

    def azimuth_offset_rad(self) -> np.ndarray:
        """`[beams]` beam azimuth offsets in radians, ring order."""
        return np.deg2rad(np.asarray(self.azimuth_offset_deg, dtype=np.float64))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict with the YAML keys (round-trips through :func:`sensor_from_dict`)."""
        return {
            "name": self.name,
            "description": self.description,
            "dataset": self.dataset,
            "columns": self.columns,
            "rate_hz": self.rate_hz,
            "min_range": self.min_range,
            "max_range": self.max_range,
            "range_noise": self.range_noise,
            "range_resolution": self.range_resolution,
            "mount_height": self.mount_height,
            "elevation_deg": list(self.elevation_deg),
            "azimuth_offset_deg": list(self.azimuth_offset_deg),
        }


_FLOAT_KEYS = ("min_range", "max_range", "range_noise", "range_resolution", "mount_height", "rate_hz")


def sensor_from_dict(data: dict[str, Any], name: str | None = None) -> SensorProfile:
    """Build a :class:`SensorProfile` from a dict with the YAML keys; ``ConfigError`` names a bad key."""
    if not isinstance(data, dict):
        raise ConfigError(f"sensor profile {name!r}: expected a mapping of keys, got {type(data).__name__}")
    allowed = {
        "name",
        "description",
        "dataset",
        "columns",
        "elevation_deg",
        "azimuth_offset_deg",
        *_FLOAT_KEYS,
    }
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(f"sensor profile {name!r}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    pname = str(data.get("name", name or "custom"))
    for key in ("elevation_deg", "columns"):
        if key not in data:
            raise ConfigError(f"sensor profile {pname!r}: missing key '{key}'")
    kwargs: dict[str, Any] = {}
    try:
        kwargs["elevation_deg"] = tuple(float(e) for e in data["elevation_deg"])
        kwargs["azimuth_offset_deg"] = tuple(float(e) for e in data.get("azimuth_offset_deg") or ())
        kwargs["columns"] = int(data["columns"])
        for key in _FLOAT_KEYS:
            if key in data:
                kwargs[key] = float(data[key])
    except (TypeError, ValueError) as err:
        raise ConfigError(
            f"sensor profile {pname!r}: a value has the wrong type ({err}); "
            "elevation_deg/azimuth_offset_deg are lists of numbers, columns an integer"
        ) from None
    return SensorProfile(
        name=pname,
        description=str(data.get("description", "")),
        dataset=str(data.get("dataset", "")),
        **kwargs,
    )


def list_sensors() -> list[str]:
    """Names of the shipped sensor profiles, sorted."""
    return sorted(p.stem for p in _PROFILES_DIR.glob("*.yaml"))


def load_sensor(name_or_path: str | os.PathLike[str] | SensorProfile) -> SensorProfile:
    """Load a shipped profile by name (``"hdl64e"``) or a profile YAML file by path.

    A :class:`SensorProfile` is returned unchanged. Unknown names raise ``ConfigError`` that suggests the
    closest shipped name; unreadable files raise ``InputFileError``.
    """
    if isinstance(name_or_path, SensorProfile):
        return name_or_path
    text = str(name_or_path)
    path = Path(text)
    is_path = text.endswith((".yaml", ".yml")) or os.sep in text
    if not is_path:
        path = _PROFILES_DIR / f"{text}.yaml"
        if not path.is_file():
            names = list_sensors()
            close = difflib.get_close_matches(text.lower(), names, n=1, cutoff=0.4)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError(
                f"unknown sensor '{text}'{hint} Known sensors: {', '.join(names)} "
                "(or give the path of a profile .yaml file)"
            )
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise InputFileError(path, "sensor profile file not found") from None
    except (OSError, yaml.YAMLError) as err:
        raise InputFileError(path, f"cannot read sensor profile: {err}") from None
    try:
        return sensor_from_dict(data, name=path.stem)
    except ConfigError as err:
        raise InputFileError(path, str(err)) from None


@dataclass(frozen=True)
class Mount:
    """Pose of a sensor in the vehicle frame: translation in metres, roll/pitch/yaw in degrees.

    ``p_vehicle = R p_sensor + t`` with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` and ``t = (x, y, z)``.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 1.73
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for key in ("x", "y", "z", "roll", "pitch", "yaw"):
            value = getattr(self, key)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"mount {key} must be a finite number, got {value!r}")

    @classmethod
    def for_sensor(cls, profile: SensorProfile, **overrides: float) -> Mount:
        """Straight mount at the profile's usual height; keyword arguments override fields."""
        return cls(**{"z": profile.mount_height, **overrides})

    def rotation(self) -> np.ndarray:
        """`[3, 3]` sensor-to-vehicle rotation R."""
        return rotation_matrix_rpy(math.radians(self.roll), math.radians(self.pitch), math.radians(self.yaw))

    def translation(self) -> np.ndarray:
        """`[3]` sensor origin in the vehicle frame."""
        return np.array([self.x, self.y, self.z], dtype=np.float64)

    def sensor_to_vehicle(self, points: np.ndarray) -> np.ndarray:
        """points `[N, 3]` in the sensor frame -> `[N, 3]` in the vehicle frame, p_v = R p_s + t."""
        return np.asarray(points, dtype=np.float64) @ self.rotation().T + self.translation()

    def vehicle_to_sensor(self, points: np.ndarray) -> np.ndarray:
        """points `[N, 3]` in the vehicle frame -> `[N, 3]` in the sensor frame, p_s = R^T (p_v - t)."""
        return (np.asarray(points, dtype=np.float64) - self.translation()) @ self.rotation()

    def to_dict(self) -> dict[str, float]:
        """The ``mount`` mapping of ``sensor.yaml``: x, y, z, roll_deg, pitch_deg, yaw_deg."""
        return {
            "x": float(self.x),
            "y": float(self.y),
            "z": float(self.z),
            "roll_deg": float(self.roll),
            "pitch_deg": float(self.pitch),
            "yaw_deg": float(self.yaw),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Mount:
        """Inverse of :meth:`to_dict` (also accepts roll/pitch/yaw without the ``_deg`` suffix)."""
        try:
            return cls(
                x=float(data.get("x", 0.0)),
                y=float(data.get("y", 0.0)),
                z=float(data.get("z", 0.0)),
                roll=float(data.get("roll_deg", data.get("roll", 0.0))),
                pitch=float(data.get("pitch_deg", data.get("pitch", 0.0))),
                yaw=float(data.get("yaw_deg", data.get("yaw", 0.0))),
            )
        except (TypeError, ValueError, AttributeError) as err:
            raise ConfigError(
                f"mount: expected a mapping of numbers x, y, z, roll_deg, pitch_deg, yaw_deg ({err})"
            ) from None


@dataclass(frozen=True)
class Rig:
    """Several sensors on one vehicle; scanning a rig gives one cloud in the vehicle frame.

    Attributes:
        sensors: profiles, one per sensor (names or profile paths are loaded with :func:`load_sensor`).
        mounts: one :class:`Mount` per sensor (same order); empty: straight at each profile's height.
    """

    sensors: tuple[SensorProfile, ...]
    mounts: tuple[Mount, ...] = field(default=())

    def __post_init__(self) -> None:
        sensors = tuple(load_sensor(s) for s in self.sensors)
        object.__setattr__(self, "sensors", sensors)
        mounts = tuple(self.mounts) or tuple(Mount.for_sensor(s) for s in sensors)
        if len(mounts) != len(sensors):
            raise ConfigError(
                f"rig: {len(sensors)} sensors but {len(mounts)} mounts; give one mount per sensor"
            )
        object.__setattr__(self, "mounts", mounts)

    def __len__(self) -> int:
        return len(self.sensors)


def sensor_yaml_text(
    sensor: str,
    scene: str,
    seed: int,
    mount: Mount | None,
    *,
    frame: str = "sensor",
    extra: Mapping[str, Any] | None = None,
) -> str:
    """Content of a simulated sequence's ``sensor.yaml``: profile name, scene, seed, mount (omitted where
    each scan has its own, see :func:`read_scan_sensors`), ``extra`` entries (one flow-style YAML line
    each) and the frame of the points (``sensor``, or ``vehicle`` for the merged clouds of a rig)."""
    lines = [f"sensor: {sensor}      # profile name", f"scene: {scene}", f"seed: {int(seed)}"]
    if mount is not None:
        mount_txt = ", ".join(f"{k}: {float(v)!r}" for k, v in mount.to_dict().items())
        lines.append(f"mount: {{{mount_txt}}}")
    for key, value in (extra or {}).items():
        dumped = yaml.safe_dump({key: value}, default_flow_style=True, sort_keys=False, width=1 << 20)
        lines.append(dumped.strip()[1:-1])  # drop the outer braces: one 'key: value' line
    lines.append(f"frame: {frame}       # points in the .bin files are in the {frame} frame")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class ScanSensor:
    """One sensor of one scan of a randomised or rig sequence (an entry of ``sensors/XXXXXX.yaml``).

    Attributes:
        profile: the sensor's intrinsics.  mount: its pose in the vehicle frame.
        points: how many points of the scan's file are this sensor's (sensor k's follow sensor k-1's).
    """

    profile: SensorProfile
    mount: Mount
    points: int

    def to_dict(self) -> dict[str, Any]:
        """The record's mapping: points, mount (``Mount.to_dict``), profile (``SensorProfile.to_dict``)."""
        return {"points": int(self.points), "mount": self.mount.to_dict(), "profile": self.profile.to_dict()}


def scan_sensors_text(sensors: Sequence[ScanSensor]) -> str:
    """Content of a scan's ``sensors/XXXXXX.yaml``: the profile, mount and point count of each sensor."""
    head = "# the sensors of this scan, in file order (points of sensor k follow those of sensor k - 1)\n"
    body = yaml.safe_dump(
        {"sensors": [s.to_dict() for s in sensors]}, default_flow_style=None, sort_keys=False, width=1 << 20
    )
    return head + body


def _load_yaml(path: Path, what: str) -> Any:
    """The YAML document of ``path``; InputFileError naming the file when it is missing or unreadable."""
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputFileError(path, f"{what} not found") from None
    except (OSError, yaml.YAMLError) as err:
        raise InputFileError(path, f"{what} cannot be read as YAML ({err})") from None


def read_scan_sensors(path: str | os.PathLike[str]) -> tuple[ScanSensor, ...]:
    """Parse a scan's ``sensors/XXXXXX.yaml`` (see :func:`scan_sensors_text`); errors name the file."""
    path = Path(path)
    data = _load_yaml(path, "per-scan sensor record")
    entries = data.get("sensors") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise InputFileError(path, "expected a mapping with a non-empty 'sensors' list")
    try:
        return tuple(
            ScanSensor(
                profile=sensor_from_dict(e["profile"]),
                mount=Mount.from_dict(e["mount"]),
                points=int(e["points"]),
            )
            for e in entries
        )
    except (KeyError, TypeError, ValueError, ConfigError) as err:
        raise InputFileError(
            path, f"each 'sensors' entry needs 'points', 'mount' and 'profile' mappings ({err})"
        ) from None


def read_sensor_yaml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse a sequence's ``sensor.yaml`` (the file or its sequence folder) into a plain mapping.

    The mapping must name the profile (``sensor: <name>``); ``mount`` stays a mapping (``Mount.from_dict``
    turns it into a :class:`Mount`).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "sensor.yaml"
    data = _load_yaml(path, "sensor.yaml")
    if not isinstance(data, dict) or not isinstance(data.get("sensor"), str) or not data["sensor"]:
        raise InputFileError(path, "sensor.yaml must be a mapping with a 'sensor: <profile name>' entry")
    if not isinstance(data.get("mount", {}), dict):
        raise InputFileError(path, "'mount' must be a mapping of x, y, z, roll_deg, pitch_deg, yaw_deg")
    return data
