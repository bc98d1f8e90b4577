"""The shape network: one base outline sculpted toward the caption (Dynamic Typography's base field).

A per-point MLP on a Fourier encoding of each control point's rest position outputs an offset.
Its last layer starts at zero, so sculpting begins exactly at the source glyph when it joins.
"""
from __future__ import annotations

import math

import torch
from torch import nn

FREQUENCIES = 8
WIDTH = 128


class ShapeNetwork(nn.Module):
    def __init__(self, canvas: float, frequencies: int = FREQUENCIES, width: int = WIDTH):
        super().__init__()
        self.canvas = canvas
        self.register_buffer("bands", (2.0 ** torch.arange(frequencies)) * math.pi)
        self.mlp = nn.Sequential(nn.Linear(4 * frequencies + 2, width), nn.ReLU(),
                                 nn.Linear(width, width), nn.ReLU(), nn.Linear(width, 2))
        nn.init.zeros_(self.mlp[-1].weight)
        nn.init.zeros_(self.mlp[-1].bias)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """Offsets `[Q, 2]` in canvas px for rest positions `[Q, 2]` in canvas px."""
        x = points / self.canvas
        angles = x[..., None] * self.bands  # [Q, 2, L]
        encoding = torch.cat([x, torch.sin(angles).flatten(-2), torch.cos(angles).flatten(-2)], dim=-1)
        return self.mlp(encoding) * self.canvas
