r"""A learned per-point head: logits for every point of a scan from the network's cell features.

A grid network labels cells; a scan's points are many more than its occupied cells (at bandwidth 32 under 3 %
of a 64-beam scan's points win a cell). The head gives each point its own logits from

- the output features of the 4 cells around the point's exact direction (its continuous grid coordinates
  (u, v), cell (i, j) centred at (i, j); rows clamped, columns wrapping),
- how the point compares with those cells: the difference between each cell's input channels (its winner's
  normalised range, occupancy, ...) and the point's own, and the bilinear weight of the cell,
- the point's own input channels,

by a learned range-gated interpolation over the 4 cells followed by a small MLP:

.. math::

    a_i = u \cdot [\Delta_i,\ |\Delta_i|] + t \log(w_i + 10^{-3}), \quad \Delta_i = x_i - x_p, \quad
    \alpha = \mathrm{softmax}_i(a),

    \mathrm{logits}_p = \mathrm{MLP}([\textstyle\sum_i \alpha_i F_i,\ \sum_i \alpha_i \Delta_i,\
    \sum_i \alpha_i |\Delta_i|,\ x_p])

(F_i the cell features, x_i the cell input, x_p the point's input, w_i the bilinear weight). The attention is
linear in its inputs on purpose: exp(a_i) = w_i^t exp(u . [Delta_i, |Delta_i|]) is a bilinear interpolation
sharpened by t and gated by the range difference (the non-learned ``bilinear`` decoder with its gate and
temperature learned), and it costs a few operations per point and cell. A wall point
hidden behind a pole's cell can so take its label from the wall cell beside it, at its own range. With the
columns rolled by whole cells, the logits of every point are unchanged (the head is exactly z-roll
equivariant).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from sphnet._checks import check_positive_ints
from sphnet._interpolate import bilinear_cells

__all__ = ["PointHead", "PointQueries"]


@dataclass(frozen=True, eq=False)
class PointQueries:
    """The points a head labels, over a batch of images.

    Attributes:
        uv: `[M, 2]` float32 continuous (row, col) image coordinates, cell (i, j) centred at (i, j).
        features: `[M, C_in]` float32 each point's own input channels (normalised as the network input).
        batch: `[M]` int64 index of the image each point belongs to.
    """

    uv: torch.Tensor
    features: torch.Tensor
    batch: torch.Tensor

    def __len__(self) -> int:
        return int(self.batch.numel())

    def to(self, device: torch.device | str) -> PointQueries:
        """The same queries on ``device``."""
        return PointQueries(self.uv.to(device), self.features.to(device), self.batch.to(device))

    @staticmethod
    def concat(parts: list[tuple[torch.Tensor, torch.Tensor]]) -> PointQueries:
        """Queries of several images from their (uv `[M_b, 2]`, features `[M_b, C]`), image b = position."""
        batch = torch.cat(
            [torch.full((uv.shape[0],), b, dtype=torch.int64) for b, (uv, _) in enumerate(parts)]
        )
        return PointQueries(torch.cat([p[0] for p in parts]), torch.cat([p[1] for p in parts]), batch)


class PointHead(nn.Module):
    """Logits of points from cell features `[batch, C, H, W]` and cell inputs (module docstring).

    Args:
        feature_channels: C of the cell features.
        input_channels: C_in of the network input (and of the points' own features).
        num_classes: K.
        hidden: width of both MLPs.
    """

    def __init__(
        self, feature_channels: int, input_channels: int, num_classes: int, hidden: int = 32
    ) -> None:
        super().__init__()
        check_positive_ints(
            "PointHead",
            feature_channels=feature_channels,
            input_channels=input_channels,
            num_classes=num_classes,
            hidden=hidden,
        )
        self.feature_channels, self.input_channels = feature_channels, input_channels
        self.attention = nn.Linear(2 * input_channels + 1, 1)
        self.classifier = nn.Sequential(
            nn.Linear(feature_channels + 3 * input_channels, hidden),
            nn.ReLU(),
            nn.Linear(hidden, num_classes),
        )

    def forward(self, features: torch.Tensor, inputs: torch.Tensor, queries: PointQueries) -> torch.Tensor:
        """features `[B, C, H, W]`, inputs `[B, C_in, H, W]`, queries of M points -> logits `[M, K]`."""
        batch, _, height, width = features.shape
        cells, weights = bilinear_cells(queries.uv, height, width)  # [M, 4]
        flat = (cells + (queries.batch * (height * width))[:, None]).reshape(-1)
        # index_select on contiguous rows: several times faster than advanced indexing on the CPU
        f = features.permute(0, 2, 3, 1).reshape(batch * height * width, -1).index_select(0, flat)
        x = inputs.permute(0, 2, 3, 1).reshape(batch * height * width, -1).index_select(0, flat)
        # -1 rather than len(queries): an exported graph keeps M symbolic
        f, x = f.view(-1, 4, f.shape[-1]), x.view(-1, 4, x.shape[-1])  # [M, 4, C], [M, 4, C_in]
        dx = x - queries.features[:, None, :]
        geometry = torch.cat([dx, dx.abs()], dim=-1)  # [M, 4, 2 C_in]
        attention = torch.cat([geometry, torch.log(weights + 1e-3)[..., None]], dim=-1)
        alpha = torch.softmax(self.attention(attention).squeeze(-1), dim=1)[:, None, :]  # [M, 1, 4]
        mixed = torch.bmm(alpha, torch.cat([f, geometry], dim=-1)).squeeze(1)  # [M, C + 2 C_in]
        return self.classifier(torch.cat([mixed, queries.features], dim=1))

    def extra_repr(self) -> str:
        return f"features={self.feature_channels}, inputs={self.input_channels}"
