"""Carry per-vertex fields from the coarse mesh to any points (outline samples, Bézier handles).

A point inside the mesh uses its triangle's barycentric weights; a point outside (the coarse
boundary is smoothed, and Bézier handles stray) blends the linear extrapolations of the nearby
triangles, which carries rigid motions exactly and varies smoothly along the outline.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

CANDIDATE_TRIANGLES = 12
FLAT = 1e-3  # a direction spread less than this share of the widest is not fitted (across a straight run)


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
    """W (Q, N) with W @ field = the field at `points`.

    Inside the mesh: the containing triangle's barycentric weights. Outside: a blend of the
    candidate triangles' linear extrapolations with weights 1/d² (d, the distance to each), which
    tends to the nearest triangle at the mesh edge (continuous there), keeps linear fields exact
    (every blended term is exact for them), and, unlike the nearest triangle alone, does not jump
    where two outline points just outside a corner pick different triangles.
    """
    points = np.asarray(points, float).reshape(-1, 2)
    corners = vertices[triangles]
    k = min(CANDIDATE_TRIANGLES, len(triangles))
    _, cand = cKDTree(corners.mean(axis=1)).query(points, k=k)
    cand = np.asarray(cand).reshape(len(points), k)
    cc = corners[cand]  # (Q, k, 3, 2)
    lam = barycentric(points[:, None, :], cc)  # (Q, k, 3), unclipped: linear extrapolation
    inside = lam.min(axis=-1) >= -1e-12
    p = points[:, None, :]
    distance = np.min(np.stack([_point_segment_distance(p, cc[..., i, :], cc[..., (i + 1) % 3, :])
                                for i in range(3)], axis=-1), axis=-1)
    distance = np.where(inside, 0.0, distance)
    blend = 1.0 / np.maximum(distance, 1e-12) ** 2
    contained = np.flatnonzero(inside.any(axis=1))
    blend[contained] = 0.0  # inside: exactly one containing triangle
    blend[contained, np.argmax(inside[contained], axis=1)] = 1.0
    blend /= blend.sum(axis=1, keepdims=True)
    weights = (blend[..., None] * lam).reshape(len(points), -1)
    rows = np.repeat(np.arange(len(points)), 3 * k)
    return sp.csr_matrix((weights.ravel(), (rows, triangles[cand].ravel())), shape=(len(points), len(vertices)))


def windowed_moments(window: np.ndarray, p: np.ndarray, q: np.ndarray | None = None):
    """Per row of `window` (m, m; rows summing to 1): the weighted mean of q and the covariance
    E[(q − q̄)(p − p̄)ᵀ] (q = p by default); p (m, 2), q (..., m, 2). Matrix products only."""
    q = p if q is None else q
    p_bar = window @ p
    q_bar = window @ q
    outer = (q[..., :, :, None] * p[:, None, :]).reshape(*q.shape[:-1], 4)
    second = (window @ outer).reshape(*q_bar.shape, 2)
    return q_bar, second - q_bar[..., :, None] * p_bar[:, None, :]


def spread_pinv(cov: np.ndarray) -> np.ndarray:
    """Pseudo-inverses of 2 × 2 covariances (..., 2, 2), dropping directions flatter than FLAT."""
    return np.linalg.pinv(cov, rcond=FLAT, hermitian=True)
