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


def once_coefficients(periodic: torch.Tensor, end: torch.Tensor, frames: int) -> torch.Tensor:
    """α `[F, M]` of a once-drive over `frames` frames from rest to the pose `end` (px): the formula of
    `modal_core.drive.once` for an exit with smooth easing, u = i / (frames − 1) from the first frame
    (rest) to the last (the pose): end · smoothstep(u) + sin²(πu) · periodic."""
    u = torch.arange(frames, dtype=periodic.dtype, device=periodic.device) / max(frames - 1, 1)
    ramp = u * u * (3 - 2 * u)
    envelope = 0.5 - 0.5 * torch.cos(2 * math.pi * u)
    return ramp[:, None] * end[None] + envelope[:, None] * periodic


def turned_frames(alpha: torch.Tensor, basis: torch.Tensor, turned: list[int], rates: torch.Tensor,
                  spins: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
    """Σ_m α_m Φ_m `[F, Q, 2]` with the `turned` rotate modes played as real turns, the formula of
    `modal_core.drive.turns`: θ = rate·α + 2π·spin·t, and the mode moves its points by
    (sin θ / rate) Φ + ((1 − cos θ) / rate) JΦ (J a quarter turn on the y-down canvas)."""
    linear = torch.ones(alpha.shape[1], dtype=alpha.dtype, device=alpha.device)
    linear[turned] = 0.0
    out = torch.einsum("fm,mqd->fqd", alpha * linear, basis)
    field = basis[turned]  # [T, Q, 2]
    quarter = torch.stack([-field[..., 1], field[..., 0]], dim=-1)
    angle = alpha[:, turned] * rates + 2 * math.pi * spins * times[:, None]
    out = out + torch.einsum("ft,tqd->fqd", torch.sin(angle) / rates, field)
    return out + torch.einsum("ft,tqd->fqd", (1 - torch.cos(angle)) / rates, quarter)
