"""The modes on a Bézier outline: how each point and handle of a (subdivided) outline moves per α.

`ModalBasis.at_source_points` extrapolates the modes outside the smoothed coarse mesh from each
point's nearest triangle, so neighbouring outline points near a corner or joint can take
different triangles' gradients: a driven letter then shows steps and notches a few px deep. The
coarse mesh carries nothing finer than its own elements, so along each contour the on-curve
displacements are smoothed by a Gaussian of about one element (by arc length), and the handles
follow their segment linearly: each displaced cubic is the original plus a displacement that
runs linearly from one end to the other (exact for the degree-elevated line between them).
"""
from __future__ import annotations

import numpy as np

from .basis import ModalBasis
from .outline import Outline
from .subdivide import element_size

SMOOTHING = 1.0  # Gaussian σ along the contour, in mesh element sizes


def along_contour_smoothing(points: np.ndarray, sigma: float) -> np.ndarray:
    """Row-normalized periodic Gaussian weights (n, n) by arc length along a closed polyline."""
    step = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)[:-1]])
    gap = np.abs(s[:, None] - s[None, :])
    gap = np.minimum(gap, step.sum() - gap)
    w = np.exp(-0.5 * (gap / sigma) ** 2)
    return w / w.sum(axis=1, keepdims=True)


def bezier_displacements(basis: ModalBasis, outline: Outline, smoothing: float = SMOOTHING):
    """Per contour of `outline` (source units), Blender's form — (co, handle_left, handle_right),
    each (n, 2, n_modes) — of every mode's displacement per px of α."""
    sigma = smoothing * element_size(basis.mesh) / basis.transform.scale
    out = []
    for contour in outline.contours:
        co = contour[:, 0]
        d = np.einsum("ij,jdm->idm", along_contour_smoothing(co, sigma), basis.at_source_points(co))
        prev, nxt = np.roll(d, 1, axis=0), np.roll(d, -1, axis=0)
        out.append((d, (2 * d + prev) / 3, (2 * d + nxt) / 3))
    return out
