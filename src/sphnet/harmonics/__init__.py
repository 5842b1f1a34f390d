"""sphnet.harmonics (being written): grids and quadrature so far."""

from sphnet.harmonics._grids import dh_grid, dh_weights, so3_grid, so3_weights

__all__ = ["dh_grid", "dh_weights", "so3_grid", "so3_weights"]
