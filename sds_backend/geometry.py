"""Outline control points ↔ cubic segments, and the torch form of the modal drive.

The protocol sends each closed contour as 3 control points per segment; the rasterizer wants
segments `[S, 4, 2]`. One gather turns a batch of point sets `[F, Q, 2]` into `[F, S, 4, 2]`.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from .raster import Topology


def segment_index(contour_sizes: list[int]) -> tuple[torch.Tensor, Topology]:
    """Indices `[S, 4]` into the flat point list, and the contours' topology."""
    rows, offset = [], 0
    for n in contour_sizes:
        k = np.arange(0, n, 3)
        rows.append(offset + np.stack([k, k + 1, k + 2, (k + 3) % n], axis=1))
        offset += n
    return torch.as_tensor(np.concatenate(rows)), Topology(tuple(n // 3 for n in contour_sizes))


def split_contours(points, contour_sizes: list[int]) -> list[list[list[float]]]:
    """A flat `[Q, 2]` point array back into the protocol's list of contours."""
    points = np.asarray(points, dtype=float)
    bounds = np.cumsum([0, *contour_sizes])
    return [points[a:b].tolist() for a, b in zip(bounds[:-1], bounds[1:])]


def harmonic_coefficients(amplitudes: torch.Tensor, phases: torch.Tensor, phase_group: torch.Tensor,
                          times: torch.Tensor, a_max: float, speed: int) -> torch.Tensor:
    """α `[F, M]`: the paper's Eq. 4, the same function as `modal_core.drive.periodic.Drive.coefficients`."""
    harmonics = amplitudes.shape[1]
    k = torch.arange(1, harmonics + 1, dtype=amplitudes.dtype, device=amplitudes.device)
    angle = 2 * math.pi * speed * k * times[:, None, None] + phases[phase_group][None, :, None]
    raw = (amplitudes[None] * torch.sin(angle)).sum(dim=2)
    return a_max * torch.tanh(raw / (a_max * math.sqrt(harmonics)))
