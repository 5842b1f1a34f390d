"""Range-image baselines of the SphNet paper, written anew from their papers (one module per family).

Importing this package registers ``squeezeseg``, ``squeezesegv2``, ``rangenet_darknet21``,
``rangenet_darknet53``, ``mininet3d`` (+ ``_small``, ``_tiny``) and ``salsanext`` in the model registry.
All map ``[batch, in_channels, H, W]`` range images (``sphnet.projection.range_image``) to logits
``[batch, num_classes, H, W]``; defaults are range only (``in_channels=1``) and sphnet's 6 classes.
"""

from sphnet.models.baselines._blocks import RangeImageModel, count_parameters
from sphnet.models.baselines.mininet3d import MiniNet3D, mininet3d, mininet3d_small, mininet3d_tiny
from sphnet.models.baselines.rangenet import DarkNetSeg, rangenet_darknet21, rangenet_darknet53
from sphnet.models.baselines.salsanext import SalsaNext, salsanext
from sphnet.models.baselines.squeezeseg import SqueezeSegNet, squeezeseg, squeezesegv2

__all__ = [
    "DarkNetSeg",
    "MiniNet3D",
    "RangeImageModel",
    "SalsaNext",
    "SqueezeSegNet",
    "count_parameters",
    "mininet3d",
    "mininet3d_small",
    "mininet3d_tiny",
    "rangenet_darknet21",
    "rangenet_darknet53",
    "salsanext",
    "squeezeseg",
    "squeezesegv2",
]
