"""Built-in LiDAR simulator: procedural labelled scenes scanned by the sensors of sphnet's profiles.

``generate_scene(kind, seed)`` builds a scene of analytic primitives, ``scan_scene(scene, sensor, mount)``
casts one sweep, ``scan_rig`` merges several sensors, and ``write_dataset`` writes a SemanticKITTI-layout
dataset (``sequences/NN/{velodyne,labels}``, ``sensor.yaml``). See the module docstrings for frames and
formulas.
"""

from sphnet.data.simulate.raycast import (
    RayBundle,
    RigScan,
    Scan,
    SimulationOptions,
    cast_grid,
    make_rays,
    scan_rig,
    scan_scene,
    sensor_seed,
)
from sphnet.data.simulate.scene import SCENE_KINDS, Label, Scene, generate_scene
from sphnet.data.simulate.writer import simulate_dataset, write_dataset

__all__ = [
    "SCENE_KINDS",
    "Label",
    "RayBundle",
    "RigScan",
    "Scan",
    "Scene",
    "SimulationOptions",
    "cast_grid",
    "generate_scene",
    "make_rays",
    "scan_rig",
    "scan_scene",
    "sensor_seed",
    "simulate_dataset",
    "write_dataset",
]
