"""ROS1 and ROS2 bags of ``sensor_msgs/PointCloud2`` messages, read and written with the optional pure-Python
``rosbags`` (``pip install 'sphnet[ros]'``).

A bag is a container of many scans, not one: a ROS1 ``.bag`` file, a ROS2 bag folder (``metadata.yaml``
beside its ``.db3`` / ``.mcap`` files) or a lone ROS2 ``.db3`` / ``.mcap`` storage file (:func:`is_bag`).
Its scans are the messages of one PointCloud2 topic, in log-time order, numbered from 0
(:func:`iter_bag_clouds`, :func:`read_bag_scans`).

A message's points are its ``height x width`` rows in their order (an organised cloud row by row), fields
``x y z`` (any PointField type), ``intensity`` a feature, a ``label`` / ``instance`` field the labels (as in
PCD, ``_common.LABEL_FIELDS``), every other field a feature; any field order, ``point_step`` (padding
included), ``row_step`` and endianness the message declares. Rows with non-finite coordinates are dropped
by :func:`~sphnet.data.formats.finish_scan` like those of any other format.

:func:`write_labelled_bag` copies a bag and adds a topic whose messages are those of the source topic
with one more field, ``label`` (uint32), per row.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sphnet.data.formats._common import DecodedScan, PathLike, split_fields
from sphnet.errors import ConfigError, InputFileError, OptionalDependencyError

if TYPE_CHECKING:
    from sphnet.data.formats.core import Scan

__all__ = [
    "BAG_SUFFIXES",
    "POINTCLOUD2",
    "BagCloud",
    "bag_message_count",
    "decode_pointcloud2",
    "is_bag",
    "iter_bag_clouds",
    "labelled_bag_path",
    "labelled_topic",
    "pointcloud_topics",
    "read_bag_scans",
    "write_labelled_bag",
]

#: File suffixes of bags: ROS1 ``.bag``, ROS2 storage files ``.db3`` (sqlite3) and ``.mcap``.
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
#: The message type read (rosbags' name for ROS1's ``sensor_msgs/PointCloud2`` too).
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"

# sensor_msgs/PointField datatype -> numpy type (without byte order)
_POINTFIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_UINT32 = 6


def is_bag(path: PathLike) -> bool:
    """Whether ``path`` is a bag: a file ending in one of :data:`BAG_SUFFIXES`, or a ROS2 bag folder."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.is_file() and p.suffix.lower() in BAG_SUFFIXES


def _is_ros1(path: Path) -> bool:
    return path.suffix.lower() == ".bag"


def _rosbags(feature: str) -> Any:
    """The ``rosbags`` package's reader, writers and type stores; OptionalDependencyError when missing."""
    try:
        from rosbags import highlevel, rosbag1, rosbag2, typesys
    except ImportError as err:
        raise OptionalDependencyError("rosbags", "ros", feature) from err
    return highlevel, rosbag1, rosbag2, typesys


@contextlib.contextmanager
def _open(path: Path) -> Iterator[Any]:
    """An open ``rosbags.highlevel.AnyReader`` of the bag; InputFileError naming it when it cannot be read."""
    highlevel, _, _, typesys = _rosbags(f"reading {path} (ROS bag)")
    # bags without message definitions (ROS2 before Iron) are read with the standard ones
    store = typesys.Stores.ROS1_NOETIC if _is_ros1(path) else typesys.Stores.ROS2_HUMBLE
    try:
        reader = highlevel.AnyReader([path], default_typestore=typesys.get_typestore(store))
        reader.open()
    except (highlevel.AnyReaderError, OSError, ValueError) as err:
        raise InputFileError(
            path, f"cannot be read as a ROS bag ({' '.join(map(str, err.args)) or err})"
        ) from err
    try:
        yield reader
    finally:
        reader.close()


def pointcloud_topics(path: PathLike) -> dict[str, int]:
    """The bag's PointCloud2 topics and their message counts, sorted by topic.

    Raises:
        InputFileError: not a readable bag. OptionalDependencyError: rosbags is not installed.
    """
    with _open(Path(path)) as reader:
        return _topics(reader)


def _topics(reader: Any) -> dict[str, int]:
    counts: dict[str, int] = {}
    for c in reader.connections:
        if c.msgtype == POINTCLOUD2:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
    return dict(sorted(counts.items()))


def _topic(path: Path, reader: Any, topic: str | None) -> str:
    """``topic``, checked to be a PointCloud2 topic of the bag; None: the bag's only one."""
    clouds = _topics(reader)
    listed = ", ".join(f"{t} ({n} message{'' if n == 1 else 's'})" for t, n in clouds.items()) or "none"
    if topic is None:
        if len(clouds) == 1:
            return next(iter(clouds))
        raise ConfigError(
            f"{path}: choose the point cloud topic with --topic (topic=); PointCloud2 topics: {listed}"
        )
    if topic not in clouds:
        others = sorted({c.topic for c in reader.connections} - set(clouds))
        kind = "is not a PointCloud2 topic" if topic in others else "is not in the bag"
        raise ConfigError(f"{path}: topic {topic} {kind}; PointCloud2 topics: {listed}")
    return topic


def bag_message_count(path: PathLike, topic: str | None = None) -> int:
    """Messages of ``topic`` (None: the only PointCloud2 topic) in the bag.

    Raises:
        InputFileError: not a readable bag.
        ConfigError: no such PointCloud2 topic, or several and none chosen.
    """
    p = Path(path)
    with _open(p) as reader:
        return _topics(reader)[_topic(p, reader, topic)]


@dataclass(frozen=True)
class BagCloud:
    """One PointCloud2 message of a bag, not yet decoded (:meth:`decode`).

    Attributes:
        bag: the bag. topic: its topic. index: its position among the topic's messages (0, 1, ...).
        timestamp: the bag's log time of the message, ns. stamp: its header stamp, ns. frame_id: its frame.
        message: the deserialised message.
    """

    bag: Path
    topic: str
    index: int
    timestamp: int
    stamp: int
    frame_id: str
    message: Any

    @property
    def name(self) -> str:
        """``BAG#INDEX``: how messages and their outputs are named in messages."""
        return f"{self.bag}#{self.index:06d}"

    def decode(self) -> DecodedScan:
        """:func:`decode_pointcloud2` of the message, with metadata ``topic``, ``message``, ``timestamp``,
        ``stamp`` and ``frame_id``."""
        decoded = decode_pointcloud2(self.message, self.name)
        meta = {
            **decoded.metadata,
            "topic": self.topic,
            "message": self.index,
            "timestamp": self.timestamp,
            "stamp": self.stamp,
            "frame_id": self.frame_id,
        }
        return DecodedScan(decoded.points, decoded.features, decoded.labels, decoded.instances, meta)

    def scan(self) -> Scan:
        """The message as a :class:`~sphnet.data.formats.Scan` (rows filtered by ``finish_scan``)."""
        from sphnet.data.formats.core import finish_scan  # core imports the registry, which imports us

        meta = {"path": str(self.bag), "format": "rosbag", "label_path": None, "sensor": None}
        decoded = self.decode()
        decoded = DecodedScan(
            decoded.points, decoded.features, decoded.labels, decoded.instances, {**meta, **decoded.metadata}
        )
        return finish_scan(self.name, decoded)


def iter_bag_clouds(path: PathLike, topic: str | None = None) -> Iterator[BagCloud]:
    """The messages of ``topic`` (None: the bag's only PointCloud2 topic) in log-time order.

    Raises:
        InputFileError: not a readable bag, or a message that cannot be deserialised.
        ConfigError: no such PointCloud2 topic, or several and none chosen.
        OptionalDependencyError: rosbags is not installed.
    """
    p = Path(path)
    with _open(p) as reader:
        chosen = _topic(p, reader, topic)
        connections = [c for c in reader.connections if c.topic == chosen]
        for index, (connection, timestamp, raw) in enumerate(reader.messages(connections=connections)):
            try:
                message = reader.deserialize(raw, connection.msgtype)
            except Exception as err:  # rosbags raises its own error types for malformed messages
                raise InputFileError(f"{p}#{index:06d}", f"message cannot be deserialised ({err})") from err
            stamp = message.header.stamp
            yield BagCloud(
                p,
                chosen,
                index,
                int(timestamp),
                stamp.sec * 10**9 + stamp.nanosec,
                message.header.frame_id,
                message,
            )


def read_bag_scans(path: PathLike, topic: str | None = None) -> Iterator[Scan]:
    """Every message of ``topic`` as a :class:`~sphnet.data.formats.Scan` (see :func:`iter_bag_clouds`)."""
    for cloud in iter_bag_clouds(path, topic):
        yield cloud.scan()


def _records(message: Any, where: str) -> np.ndarray:
    """The message's rows as bytes `[height * width, point_step]` (row padding dropped)."""
    height, width, step, row_step = (
        int(message.height),
        int(message.width),
        int(message.point_step),
        int(message.row_step),
    )
    data = np.frombuffer(memoryview(message.data), dtype=np.uint8)
    if row_step < width * step:
        raise InputFileError(where, f"PointCloud2 row_step {row_step} < width {width} x point_step {step}")
    if data.size < height * row_step:
        raise InputFileError(
            where, f"PointCloud2 data has {data.size} bytes, expected height {height} x row_step {row_step}"
        )
    rows = data[: height * row_step].reshape(height, row_step)[:, : width * step]
    return np.ascontiguousarray(rows).reshape(height * width, step)


def decode_pointcloud2(message: Any, where: str) -> DecodedScan:
    """Points `[height * width, 3]`, labels and features of a ``sensor_msgs/PointCloud2`` (module docstring);
    ``where`` names the message in errors. Metadata ``pointcloud2_fields`` (the field names in order).

    Raises:
        InputFileError: no x, y or z field, an unknown field type, a field beyond the point step, a data
            array shorter than the message says.
    """
    order = ">" if message.is_bigendian else "<"
    step = int(message.point_step)
    names, formats, offsets = [], [], []
    for f in message.fields:
        kind = _POINTFIELD_TYPES.get(int(f.datatype))
        if kind is None:
            raise InputFileError(where, f"PointCloud2 field '{f.name}' has an unknown datatype {f.datatype}")
        count = max(int(f.count), 1)
        size = np.dtype(kind).itemsize * count
        if int(f.offset) + size > step:
            raise InputFileError(
                where,
                f"PointCloud2 field '{f.name}' (offset {f.offset}, {size} bytes) exceeds point_step {step}",
            )
        if f.name in names or not f.name:
            continue  # a repeated or unnamed field (padding): the first one counts
        names.append(f.name)
        formats.append((order + kind, (count,)) if count > 1 else order + kind)
        offsets.append(int(f.offset))
    missing = [a for a in "xyz" if a not in names]
    if missing:
        raise InputFileError(
            where, f"PointCloud2 has no field(s) {', '.join(missing)} (fields: {', '.join(names) or 'none'})"
        )
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    records = _records(message, where).view(dtype).reshape(-1)
    arrays = {name: records[name].astype(records[name].dtype.newbyteorder("=")) for name in names}
    return split_fields(Path(where), arrays, "PointCloud2", {"pointcloud2_fields": names})


# --------------------------------------------------------------------------------------------------------
# the labelled copy


def labelled_topic(topic: str) -> str:
    """The topic of the labelled clouds in a copy: ``/points`` -> ``/points/labelled``."""
    return topic.rstrip("/") + "/labelled"


def labelled_bag_path(bag: PathLike, folder: PathLike) -> Path:
    """Where the labelled copy of ``bag`` goes in ``folder``: ``run.bag`` -> ``run_labelled.bag`` (ROS1),
    ``run`` / ``run.mcap`` / ``run.db3`` -> the ROS2 bag folder ``run_labelled``."""
    p = Path(bag)
    stem = p.name if p.is_dir() else p.stem
    return Path(folder) / (f"{stem}_labelled.bag" if _is_ros1(p) else f"{stem}_labelled")


def _with_labels(message: Any, labels: np.ndarray, point_field: type) -> Any:
    """The message with a uint32 field ``label`` appended to every row."""
    records = _records(message, "labelled copy")
    order = ">" if message.is_bigendian else "<"
    words = np.ascontiguousarray(labels, dtype=order + "u4").view(np.uint8).reshape(-1, 4)
    step = records.shape[1] + 4
    field = point_field(name="label", offset=records.shape[1], datatype=_UINT32, count=1)
    return type(message)(
        header=message.header,
        height=message.height,
        width=message.width,
        fields=[*message.fields, field],
        is_bigendian=message.is_bigendian,
        point_step=step,
        row_step=int(message.width) * step,
        data=np.concatenate([records, words], axis=1).reshape(-1),
        is_dense=message.is_dense,
    )


def _storage(bag: Path, rosbag2: Any) -> Any:
    """The ROS2 storage plugin of the source (MCAP when it has ``.mcap`` files), for the copy."""
    files = [bag] if bag.is_file() else list(bag.iterdir())
    mcap = any(f.suffix.lower() == ".mcap" for f in files)
    return rosbag2.StoragePlugin.MCAP if mcap else rosbag2.StoragePlugin.SQLITE3


def _add_like(writer: Any, source: Any, topic: str, ros1: bool, typestore: Any) -> Any:
    """A connection of the writer with the source connection's type, definition and options."""
    known = source.msgdef.format.name != "NONE" and source.digest
    definition = {"msgdef": source.msgdef.data} if known else {"typestore": typestore}
    if ros1:
        digest = {"md5sum": source.digest} if known else {}
        ext = {"callerid": source.ext.callerid, "latching": source.ext.latching}
    else:
        digest = {"rihs01": source.digest} if known else {}
        ext = {
            "serialization_format": source.ext.serialization_format,
            "offered_qos_profiles": source.ext.offered_qos_profiles,
        }
    return writer.add_connection(topic, source.msgtype, **definition, **digest, **ext)


def write_labelled_bag(
    bag: PathLike,
    target: PathLike,
    topic: str,
    labels: Callable[[int], np.ndarray | None],
    *,
    topic_out: str | None = None,
) -> int:
    """Copy ``bag`` to ``target`` (every connection and message as they are) with one more topic
    ``topic_out`` (default :func:`labelled_topic`): each message of ``topic`` whose ``labels(index)`` is not
    None, with the field ``label`` (uint32) appended to its ``height x width`` rows. Returns the number of
    labelled messages.

    The copy is written beside ``target`` under a temporary name and renamed onto it (an earlier copy is
    replaced); a ROS1 source gives a ROS1 bag, a ROS2 one a ROS2 bag folder of the same storage (MCAP or
    sqlite3).

    Raises:
        InputFileError: unreadable bag, or a labels array whose length is not the message's rows.
        ConfigError: ``topic`` is not a PointCloud2 topic of the bag.
    """
    from sphnet._io import _temporary

    src, out = Path(bag), Path(target)
    _, rosbag1, rosbag2, typesys = _rosbags(f"writing {out} (ROS bag)")
    ros1 = _is_ros1(src)
    tmp = _temporary(out)
    written = 0
    try:
        with _open(src) as reader:
            chosen = _topic(src, reader, topic)
            store = typesys.get_typestore(typesys.Stores.ROS1_NOETIC if ros1 else typesys.Stores.ROS2_HUMBLE)
            writer = (
                rosbag1.Writer(tmp)
                if ros1
                else rosbag2.Writer(tmp, version=8, storage_plugin=_storage(src, rosbag2))
            )
            with writer:
                copies = {c.id: _add_like(writer, c, c.topic, ros1, store) for c in reader.connections}
                sources = [c for c in reader.connections if c.topic == chosen]
                labelled = _add_like(writer, sources[0], topic_out or labelled_topic(chosen), ros1, store)
                serialize = reader.typestore.serialize_ros1 if ros1 else reader.typestore.serialize_cdr
                point_field = reader.typestore.types["sensor_msgs/msg/PointField"]
                index = 0
                for connection, timestamp, raw in reader.messages():
                    writer.write(copies[connection.id], timestamp, raw)
                    if connection.topic != chosen:
                        continue
                    row_labels = labels(index)
                    if row_labels is not None:
                        message = reader.deserialize(raw, connection.msgtype)
                        rows = int(message.height) * int(message.width)
                        if row_labels.shape != (rows,):
                            raise InputFileError(
                                f"{src}#{index:06d}", f"{row_labels.shape[0]} labels for {rows} rows"
                            )
                        message = _with_labels(message, row_labels, point_field)
                        writer.write(labelled, timestamp, serialize(message, connection.msgtype))
                        written += 1
                    index += 1
        if out.is_dir() and not out.is_symlink():
            shutil.rmtree(out)  # an earlier copy (a ROS2 bag is a folder, which os.replace cannot replace)
        elif out.is_dir() or out.exists():
            out.unlink()
        os.replace(tmp, out)
    finally:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return written
