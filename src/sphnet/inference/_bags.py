"""Segment the PointCloud2 messages of ROS bags: ``sphnet segment run.bag --topic /points --out OUT``.

A bag (:func:`sphnet.data.formats.rosbag.is_bag`) is one entry of :func:`~sphnet.inference.find_scans`,
with the output stem of a file (``run.bag`` -> ``run``); :func:`~sphnet.inference.iter_segment_files` then
segments every message of the topic as a scan of its own. Outputs of the bag with stem ``S``:

    OUT/S/<index>.label, .ply, .png   per message, index = 000000, 000001, ... its position on the topic;
                                      the .label holds one id per row of the message (height x width)
    OUT/S/messages.txt                one line per message segmented: index, log time [ns], header stamp
                                      [ns], frame id
    OUT/S_labelled.bag (ROS1) or      with ``labelled_bag``: the bag copied, with the topic TOPIC/labelled
    OUT/S_labelled/ (ROS2)            (the clouds with a uint32 field ``label``, the ids of the .label files)

A message is named ``BAG#INDEX`` in messages and failures (``SegmentedFile.source`` is that name too).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sphnet._io import atomic_open
from sphnet.data.formats import read_labels
from sphnet.data.formats.core import to_sensor_frame
from sphnet.data.formats.rosbag import (
    bag_message_count,
    is_bag,
    iter_bag_clouds,
    labelled_bag_path,
    write_labelled_bag,
)
from sphnet.errors import ConfigError, InputFileError
from sphnet.evaluation.score import SCAN_ERRORS, ScoreLoop
from sphnet.inference._segmenter import Segmenter

if TYPE_CHECKING:
    from sphnet.inference._files import SegmentedFile

__all__ = ["check_bag_topics", "count_scans", "segment_bag"]


def _messages(bag: Path, topic: str | None) -> int:
    """The topic's messages in the bag; 1 for a bag that cannot be read (its failure is one scan's)."""
    try:
        return bag_message_count(bag, topic)
    except InputFileError:
        return 1


def count_scans(scans: Sequence[tuple[Path, Path]], topic: str | None) -> int:
    """Scans of :func:`~sphnet.inference.find_scans`' list: 1 per file, the topic's messages per bag."""
    return sum(_messages(path, topic) if is_bag(path) else 1 for path, _ in scans)


def check_bag_topics(scans: Sequence[tuple[Path, Path]], topic: str | None) -> None:
    """Refuse before any work a topic that a bag lacks, a bag with several PointCloud2 topics and no
    ``topic``, and a ``topic`` without any bag among the inputs. A bag that cannot be read is left for
    the run, which lists it with the other scans that failed.

    Raises:
        ConfigError: as above.
    """
    bags = [path for path, _ in scans if is_bag(path)]
    if topic is not None and not bags:
        raise ConfigError(f"--topic {topic}: no ROS bag among the inputs (the topic selects a bag's clouds)")
    for bag in bags:
        _messages(bag, topic)


def _label_ids(path: Path) -> np.ndarray:
    return read_labels(path).semantic.astype(np.uint32)


def segment_bag(
    segmenter: Segmenter,
    bag: Path,
    base: Path,
    segment_one: Callable[..., SegmentedFile | None],
    progress: Any,
    *,
    topic: str | None,
    ids: Any,
    kind: str,
    ply: bool,
    png: bool,
    loop: ScoreLoop,
    labelled_bag: bool,
    sensor_origin: Sequence[float] | None = None,
) -> Iterator[SegmentedFile]:
    """Segment every message of ``topic`` into ``base/<index>.*`` (module docstring), yielding each result.

    ``segment_one`` writes one scan's outputs (``sphnet.inference._files._segment_one``) with ``.label``
    ids of ``kind`` chosen by ``ids`` (its ``_LabelIds``); ``progress`` counts the messages. Each cloud is
    taken to the sensor frame like a file's (:func:`~sphnet.data.formats.core.to_sensor_frame`, with
    ``sensor_origin``): a cloud far from the frame's origin (a map-frame topic) is a failed message. A bag
    that cannot be read, or a message that cannot be deserialised, is listed in ``loop`` (the messages
    before it keep their outputs).
    """
    stamps: list[str] = []
    written: dict[int, Path] = {}
    try:
        for cloud in iter_bag_clouds(bag, topic):
            t0 = time.perf_counter()

            def read(cloud: Any = cloud, t0: float = t0) -> Any:
                scan = to_sensor_frame(cloud.scan(), sensor_origin)
                return segmenter.segment_scan(scan, reading=time.perf_counter() - t0)

            name = Path(cloud.name)
            result = segment_one(
                segmenter, name, base / f"{cloud.index:06d}", None, ids, kind, ply, png, loop, None, read=read
            )
            if progress is not None:
                progress.update(1)
            if result is not None:
                written[cloud.index] = result.label_path
                stamps.append(f"{cloud.index:06d} {cloud.timestamp} {cloud.stamp} {cloud.frame_id}")
                yield result
    except SCAN_ERRORS as err:
        loop.fail(err, str(bag))
    if not written:
        return
    with atomic_open(base / "messages.txt", "w") as fh:
        fh.write("# index log_time_ns header_stamp_ns frame_id\n" + "\n".join(stamps) + "\n")
    if labelled_bag:
        target = labelled_bag_path(bag, base.parent)
        write_labelled_bag(bag, target, topic, lambda i: _label_ids(written[i]) if i in written else None)
