"""Small ROS1 / ROS2 bags of PointCloud2 messages for the tests, written with rosbags."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# PointField datatypes
F4, F8, U2 = 7, 8, 4


@dataclass
class Cloud:
    """One message: named columns, their (offset, PointField type) in a record, the record's layout."""

    columns: dict[str, np.ndarray]
    layout: dict[str, tuple[int, int]]
    point_step: int
    height: int = 1
    row_padding: int = 0
    big_endian: bool = False
    stamp_ns: int = 0
    extra: dict = field(default_factory=dict)

    def data(self) -> tuple[np.ndarray, int, int]:
        """(bytes of the message, width, row_step)."""
        n = len(next(iter(self.columns.values())))
        width = n // self.height
        order = ">" if self.big_endian else "<"
        kinds = {F4: "f4", F8: "f8", U2: "u2"}
        records = np.zeros((n, self.point_step), np.uint8)
        for name, values in self.columns.items():
            offset, kind = self.layout[name]
            raw = np.ascontiguousarray(values, dtype=order + kinds[kind]).view(np.uint8).reshape(n, -1)
            records[:, offset : offset + raw.shape[1]] = raw
        row_step = width * self.point_step + self.row_padding
        rows = np.zeros((self.height, row_step), np.uint8)
        rows[:, : width * self.point_step] = records.reshape(self.height, -1)
        return rows.reshape(-1), width, row_step


def write_bag(
    path: Path, clouds: list[Cloud], topic: str = "/points", chatter: bool = True, mcap: bool = False
) -> Path:
    """A ROS1 bag (``path`` ends in .bag) or a ROS2 bag folder (sqlite3, or MCAP with ``mcap``) with
    ``clouds`` on ``topic`` (10 ms apart) and, with ``chatter``, a std_msgs/String topic /chatter between
    them."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    ros1 = path.suffix == ".bag"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = store.types
    pc2, pf = types["sensor_msgs/msg/PointCloud2"], types["sensor_msgs/msg/PointField"]
    header_t, time_t = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    string_t = types["std_msgs/msg/String"]
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
    writer = Writer1(path) if ros1 else Writer2(path, version=8, storage_plugin=plugin)
    with writer:
        conn = writer.add_connection(topic, pc2.__msgtype__, typestore=store)
        talk = writer.add_connection("/chatter", string_t.__msgtype__, typestore=store) if chatter else None
        for i, cloud in enumerate(clouds):
            data, width, row_step = cloud.data()
            stamp = time_t(sec=cloud.stamp_ns // 10**9, nanosec=cloud.stamp_ns % 10**9)
            header = (
                header_t(seq=i, stamp=stamp, frame_id="lidar")
                if ros1
                else header_t(stamp=stamp, frame_id="lidar")
            )
            fields = [
                pf(name=name, offset=offset, datatype=kind, count=1)
                for name, (offset, kind) in cloud.layout.items()
            ]
            msg = pc2(
                header=header,
                height=cloud.height,
                width=width,
                fields=fields,
                is_bigendian=cloud.big_endian,
                point_step=cloud.point_step,
                row_step=row_step,
                data=data,
                is_dense=False,
            )
            t = 10**9 + i * 10**7
            writer.write(conn, t, serialize(msg, pc2.__msgtype__))
            if talk is not None:
                writer.write(talk, t + 1, serialize(string_t(data=f"hello {i}"), string_t.__msgtype__))
    return path


def plain_cloud(points: np.ndarray, intensity: np.ndarray, stamp_ns: int = 0) -> Cloud:
    """x y z intensity float32 little-endian, 16 bytes a point, one row."""
    columns = {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2], "intensity": intensity}
    layout = {"x": (0, F4), "y": (4, F4), "z": (8, F4), "intensity": (12, F4)}
    return Cloud(columns, layout, 16, stamp_ns=stamp_ns)


def odd_cloud(points: np.ndarray, intensity: np.ndarray, stamp_ns: int = 0) -> Cloud:
    """Big-endian, intensity first, a uint16 ring, float64 coordinates, padding in the record and at the
    end of each of 2 rows (an organised cloud)."""
    ring = (np.arange(len(points)) % 16).astype(np.uint16)
    columns = {"intensity": intensity, "ring": ring, "z": points[:, 2], "x": points[:, 0], "y": points[:, 1]}
    layout = {"intensity": (0, F4), "ring": (4, U2), "z": (8, F8), "x": (16, F8), "y": (24, F8)}
    return Cloud(columns, layout, 40, height=2, row_padding=7, big_endian=True, stamp_ns=stamp_ns)
