"""sphnet.nn: spherical CNN layers.

- :class:`S2Conv` lifts S2 signals `[batch, channel, beta, alpha]` to SO(3) signals
  `[batch, channel, beta, alpha, gamma]`; :class:`SO3Conv` correlates SO(3) signals; both with weights on
  ring grids near the identity (:mod:`sphnet.nn.kernel_grids`) and evaluated in the spectral domain.
- :class:`SO3Resample`: exact degree truncation (pooling) or zero-padding (unpooling) with resampling.
- :class:`SO3ToS2` / :func:`integrate_gamma`: mean (exact integral) or max over gamma.
- :class:`S2ZonalConv` (isotropic, exactly equivariant) and :class:`S2GridConv` (local, z-roll equivariant):
  S2 -> S2 layers cheap enough for the input bandwidth of a 64-beam scan.
- :class:`PointHead`: logits per point from cell features and the point's place among its 4 cells.
- :func:`real_arithmetic`: a context in which every spectral layer runs in real arithmetic (matrix products
  instead of complex tensors and ``torch.fft``), the same function to rounding, for exporters (ONNX,
  TorchScript tracing); outside it the layers use the fast complex transforms.
- :mod:`sphnet.nn.testing`: equivariance checks of layers and models (exact alpha rolls, spectral
  rotations of band-limited signals, relative errors and argmax agreement).

Grids are the SOFT grids of :mod:`sphnet.harmonics` (beta_j = pi (2j+1) / 4b, alpha_k = gamma_k = 2 pi k / 2b,
ZYZ Euler angles, g = Rz(alpha) Ry(beta) Rz(gamma)).
"""

from sphnet.nn._arithmetic import real_arithmetic, real_arithmetic_enabled
from sphnet.nn.integrate import GammaReduction, SO3ToS2, integrate_gamma, integrate_gamma_coefficients
from sphnet.nn.kernel_grids import S2KernelGrid, SO3KernelGrid, s2_near_identity_grid, so3_near_identity_grid
from sphnet.nn.point_head import PointHead, PointQueries
from sphnet.nn.resample import SO3Resample, so3_resample
from sphnet.nn.s2conv import S2Conv
from sphnet.nn.s2local import S2GridConv, S2ZonalConv, pad_sphere
from sphnet.nn.so3conv import SO3Conv

__all__ = [
    "GammaReduction",
    "PointHead",
    "PointQueries",
    "S2Conv",
    "S2GridConv",
    "S2KernelGrid",
    "S2ZonalConv",
    "SO3Conv",
    "SO3KernelGrid",
    "SO3Resample",
    "SO3ToS2",
    "integrate_gamma",
    "integrate_gamma_coefficients",
    "pad_sphere",
    "real_arithmetic",
    "real_arithmetic_enabled",
    "s2_near_identity_grid",
    "so3_near_identity_grid",
    "so3_resample",
]
