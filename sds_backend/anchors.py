"""Terms that hold the sculpted base to the source letter, and the joints of the moving frames.

- Perceptual anchor. The paper uses LPIPS; its network weights are not shipped with any package
  here and are never downloaded silently. The stand-in is a multi-scale image distance: the mean
  squared difference of the two coverage images over a 4-level average-pooling pyramid, which,
  like LPIPS, forgives sub-pixel differences more than shifts of whole strokes.
- Conformal anchor (as in Word-As-Image and Dynamic Typography): the angles of a triangulation of
  the source's control points must keep their values, so the sculpted shape stays locally similar.
- Edge-length term: outline edges that cross a part border must keep their length in every frame,
  so a joint bends rather than tears.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial import Delaunay

from modal_core.geometry.outline import winding_numbers

PYRAMID_LEVELS = 4
PERCEPTUAL_STANDIN = "multi-scale coverage distance (LPIPS weights are not available offline)"


def perceptual_distance(image: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    """Both `[H, W]` coverage images."""
    a, b = image[None, None], reference[None, None]
    total = 0.0
    for _ in range(PYRAMID_LEVELS):
        total = total + F.mse_loss(a, b)
        a, b = F.avg_pool2d(a, 2), F.avg_pool2d(b, 2)
    return total / PYRAMID_LEVELS


def inside_triangles(points: np.ndarray, polygons: list[np.ndarray]) -> np.ndarray:
    """Delaunay triangles of `points` whose centroid lies in the ink."""
    triangles = Delaunay(points).simplices
    centroids = points[triangles].mean(axis=1)
    return triangles[winding_numbers(centroids, polygons) != 0]


def triangle_angles(points: torch.Tensor, triangles: torch.Tensor) -> torch.Tensor:
    """The three interior angles `[T, 3]` of every triangle."""
    p = points[triangles]
    angles = []
    for i in range(3):
        u, v = p[:, (i + 1) % 3] - p[:, i], p[:, (i + 2) % 3] - p[:, i]
        cos = (u * v).sum(-1) / (u.norm(dim=-1) * v.norm(dim=-1)).clamp_min(1e-9)
        angles.append(torch.acos(cos.clamp(-1 + 1e-6, 1 - 1e-6)))
    return torch.stack(angles, dim=-1)


def conformal_distance(points: torch.Tensor, triangles: torch.Tensor, source_angles: torch.Tensor) -> torch.Tensor:
    return F.mse_loss(triangle_angles(points, triangles), source_angles)


def joint_edges(point_parts: np.ndarray, contour_sizes: list[int]) -> np.ndarray:
    """Consecutive control-point pairs `[E, 2]` of one contour whose parts differ."""
    edges, offset = [], 0
    for n in contour_sizes:
        a = offset + np.arange(n)
        b = offset + (np.arange(n) + 1) % n
        edges.append(np.stack([a, b], axis=1)[point_parts[a] != point_parts[b]])
        offset += n
    return np.concatenate(edges) if edges else np.zeros((0, 2), int)


def edge_stretch(frames: torch.Tensor, base: torch.Tensor, edges: torch.Tensor) -> torch.Tensor:
    """Mean squared relative length change of `edges` from the base `[Q, 2]` to frames `[F, Q, 2]`."""
    if len(edges) == 0:
        return frames.sum() * 0.0
    rest = (base[edges[:, 1]] - base[edges[:, 0]]).norm(dim=-1).clamp_min(1e-6)
    length = (frames[:, edges[:, 1]] - frames[:, edges[:, 0]]).norm(dim=-1)
    return ((length / rest - 1.0) ** 2).mean()
