"""Point-cloud and label file formats (readers and writers).

Seeded with the SemanticKITTI writers the simulator needs; the full reader set lands with the
formats issue.
"""

from __future__ import annotations

import os

import numpy as np

from sphnet._io import atomic_open


def write_kitti_bin(path: str | os.PathLike[str], points: np.ndarray, intensity: np.ndarray) -> None:
    """Write a KITTI-style scan: N records of float32 (x, y, z, intensity), little-endian.

    Args:
        points: `[N, 3]` coordinates in metres (sensor frame).
        intensity: `[N]` remission, usually in [0, 1].
    """
    points = np.asarray(points)
    intensity = np.asarray(intensity)
    if points.ndim != 2 or points.shape[1] != 3 or intensity.shape != (points.shape[0],):
        raise ValueError(f"expected points [N, 3] and intensity [N], got {points.shape} and {intensity.shape}")
    rec = np.empty((points.shape[0], 4), dtype="<f4")
    rec[:, :3] = points
    rec[:, 3] = intensity
    with atomic_open(path, "wb") as fh:
        fh.write(rec.tobytes())


def write_kitti_label(path: str | os.PathLike[str], semantic: np.ndarray,
                      instance: np.ndarray | None = None) -> None:
    """Write a SemanticKITTI ``.label`` file: uint32 per point, semantic id in the lower 16 bits,
    instance id in the upper 16 bits.

    Args:
        semantic: `[N]` raw semantic ids (< 2**16).
        instance: `[N]` instance ids (< 2**16), or None for 0.
    """
    semantic = np.asarray(semantic).astype(np.int64)
    if semantic.ndim != 1 or semantic.size and (semantic.min() < 0 or semantic.max() >= 1 << 16):
        raise ValueError("semantic ids must be a 1-D array of values in [0, 65535]")
    inst = np.zeros_like(semantic) if instance is None else np.asarray(instance).astype(np.int64)
    if inst.shape != semantic.shape or inst.size and (inst.min() < 0 or inst.max() >= 1 << 16):
        raise ValueError("instance ids must match the semantic ids in shape and lie in [0, 65535]")
    packed = (semantic | (inst << 16)).astype("<u4")
    with atomic_open(path, "wb") as fh:
        fh.write(packed.tobytes())
