"""Exact de Casteljau subdivision of an outline until its modes can bend it.

A shape key moves a Bézier curve's control points; between them the curve stays one cubic. The
modes are linear inside each mesh triangle, so a cubic spanning many triangles (a K's long
straight strokes are single segments) can only follow them coarsely. Halving a cubic with de
Casteljau leaves the drawn curve exactly as it was and adds control points; we halve every
segment longer than a fraction of the mesh's element size, so each segment bends as finely as
the modes themselves vary. (A criterion on the bending error itself was tried: outside the
smoothed coarse boundary the modes are extrapolated per triangle, so that error never falls
below a few px at sharp corners however finely one splits, and the search cost 60-110 ms.)
"""
from __future__ import annotations

import numpy as np

from .mesh import Mesh
from .outline import Outline

ELEMENT_FRACTION = 0.5  # a segment at most half a mesh edge long: p95 bending gap < 1 px at a_max


def split_cubic(segments: np.ndarray, t: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """De Casteljau at t: (..., 4, d) control points → the two halves, which trace the same curve."""
    p0, p1, p2, p3 = (segments[..., i, :] for i in range(4))
    p01, p12, p23 = p0 + t * (p1 - p0), p1 + t * (p2 - p1), p2 + t * (p3 - p2)
    p012, p123 = p01 + t * (p12 - p01), p12 + t * (p23 - p12)
    mid = p012 + t * (p123 - p012)
    return np.stack([p0, p01, p012, mid], axis=-2), np.stack([mid, p123, p23, p3], axis=-2)


def control_polygon_length(segments: np.ndarray) -> np.ndarray:
    """An upper bound on each cubic's arc length, (n,) for (n, 4, d)."""
    return np.linalg.norm(np.diff(segments, axis=-2), axis=-1).sum(axis=-1)


def element_size(mesh: Mesh) -> float:
    """The median edge length of the mesh (canvas px)."""
    corners = mesh.vertices[mesh.triangles]
    return float(np.median(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=-1)))


def halvings(contour: np.ndarray, max_length: float) -> np.ndarray:
    """How often each segment of a contour (n, 4, d) must be halved to be at most `max_length` long."""
    if not max_length > 0:
        raise ValueError(f"max_length must be positive, got {max_length!r}")
    pieces = np.ceil(control_polygon_length(contour) / max_length)
    return np.ceil(np.log2(np.maximum(pieces, 1))).astype(int)


def subdivide_to_length(outline: Outline, max_length: float) -> Outline:
    """Halve segments exactly until none is longer than `max_length` (outline units).

    Contours keep their order and starting point; a split segment's halves take its place.
    """
    contours = []
    for contour in outline.contours:
        out = [contour[:0]]
        for segment, n in zip(contour, halvings(contour, max_length)):
            parts = segment[None]
            for _ in range(n):
                left, right = split_cubic(parts)
                parts = np.stack([left, right], axis=1).reshape(-1, 4, contour.shape[-1])
            out.append(parts)
        contours.append(np.concatenate(out))
    return Outline(contours, outline.fill_rule, dict(outline.source))


def flatness(segments: np.ndarray) -> np.ndarray:
    """How far each cubic's inner control points stray from its chord, (n,) for (n, 4, 2): an
    upper bound on its distance from the chord. Drawn with r chords, a cubic is off by ~flatness / r²."""
    p0, p3 = segments[:, 0], segments[:, 3]
    chord = p3 - p0
    length = np.maximum(np.linalg.norm(chord, axis=1), 1e-300)
    def off(p):
        return np.abs(chord[:, 0] * (p[:, 1] - p0[:, 1]) - chord[:, 1] * (p[:, 0] - p0[:, 0])) / length
    return np.maximum(off(segments[:, 1]), off(segments[:, 2]))


def resolution_after(outline: Outline, finer: Outline, resolution: int) -> int:
    """Samples per segment that draw `finer` (a subdivision of `outline`) no coarser than
    `resolution` samples drew `outline`: the worst flattening error stays the same."""
    tolerance = max(float(flatness(c).max()) for c in outline.contours) / resolution ** 2
    if tolerance == 0:  # straight lines only: one chord per segment draws them exactly
        return 1
    worst = max(float(flatness(c).max()) for c in finer.contours)
    return max(1, int(np.ceil(np.sqrt(worst / tolerance))))
