"""Carry per-vertex fields from the coarse mesh to any points (outline samples, Bézier handles).

A point inside the mesh uses its triangle's barycentric weights; a point outside (the coarse
boundary is smoothed, and Bézier handles stray) uses the nearest triangle's weights unclipped,
i.e. linear extrapolation, which carries rigid motions exactly.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

CANDIDATE_TRIANGLES = 12


def _point_segment_distance(p, a, b):
    ab = b - a
    t = np.clip(np.einsum("...d,...d->...", p - a, ab) / np.maximum(np.einsum("...d,...d->...", ab, ab), 1e-300), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def barycentric(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (..., 3) of points (..., 2) in triangles (..., 3, 2)."""
    a, b, c = corners[..., 0, :], corners[..., 1, :], corners[..., 2, :]
    v0, v1, v2 = b - a, c - a, points - a
    det = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
    l1 = (v2[..., 0] * v1[..., 1] - v2[..., 1] * v1[..., 0]) / det
    l2 = (v0[..., 0] * v2[..., 1] - v0[..., 1] * v2[..., 0]) / det
    return np.stack([1.0 - l1 - l2, l1, l2], axis=-1)


def interpolation_matrix(vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray) -> sp.csr_matrix:
    """W (Q, N) with W @ field = the field at `points` (three non-zeros per row)."""
    points = np.asarray(points, float).reshape(-1, 2)
    corners = vertices[triangles]
    k = min(CANDIDATE_TRIANGLES, len(triangles))
    _, cand = cKDTree(corners.mean(axis=1)).query(points, k=k)
    cand = np.asarray(cand).reshape(len(points), k)
    cc = corners[cand]  # (Q, k, 3, 2)
    lam = barycentric(points[:, None, :], cc)
    inside = lam.min(axis=-1) >= -1e-12
    p = points[:, None, :]
    edge_distance = np.min(np.stack([_point_segment_distance(p, cc[..., i, :], cc[..., (i + 1) % 3, :])
                                     for i in range(3)], axis=-1), axis=-1)
    distance = np.where(inside, 0.0, edge_distance)
    best = np.argmin(distance, axis=1)
    rows = np.arange(len(points))
    tri = triangles[cand[rows, best]]
    weights = lam[rows, best]
    return sp.csr_matrix((weights.ravel(), (np.repeat(rows, 3), tri.ravel())), shape=(len(points), len(vertices)))
