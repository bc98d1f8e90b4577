"""The modes on a Bézier outline: how each point and handle of a (subdivided) outline moves per α.

The modes live on the coarse mesh, linear inside each triangle, and `ModalBasis.at_source_points`
extrapolates them outside its smoothed boundary: read point by point along the outline they
bend at every element edge and step where neighbouring points take different triangles. The
mesh carries nothing finer than a few elements, so along each contour the on-curve
displacements are fitted by a local affine field (weighted least squares over a Gaussian window
of SMOOTHING elements of arc length): every rigid or affine motion passes exactly, element-scale
roughness does not. A handle moves by its point's displacement plus the handle's length times
the displacement's derivative along the contour, one shared (central) derivative at a smooth
point, so its two handles stay on one line through it and each cubic's tangents agree with how
its ends move; a one-sided derivative per side at a corner, so a straight segment between two
corners stays straight under an affine motion. (Handles from any other estimate of the
gradient disagree with the ends' motion and make every cubic bulge: creases at segment scale.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .basis import BasisOptions, ModalBasis, compute_basis
from .outline import Outline
from .subdivide import ELEMENT_FRACTION, element_size, resolution_after, subdivide_to_length
from .timeline import key_units

SMOOTHING = 5.0  # Gaussian σ along the contour, in mesh element sizes
FLAT = 1e-3  # a direction whose spread is below this share of the window's is not fitted (a straight run)


def local_affine_fit(points: np.ndarray, sigma: float) -> np.ndarray:
    """S (n, n): the local affine fit along a closed polyline (n, 2), windowed by a periodic
    Gaussian of arc length; S @ d is the fitted field at each point (exact for affine d)."""
    step = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)[:-1]])
    gap = np.abs(s[:, None] - s[None, :])
    gap = np.minimum(gap, step.sum() - gap)
    # each neighbour weighs its share of the arc too: the subdivided outline is denser on some
    # segments than on others, and a fit that counted points would jump where the density does
    share = (step + np.roll(step, 1)) / 2
    w = np.exp(-0.5 * (gap / sigma) ** 2) * share[None, :]
    w /= w.sum(axis=1, keepdims=True)
    centre = w @ points  # (n, 2) each window's weighted mean
    x = points[None, :, :] - centre[:, None, :]  # (i, j, 2)
    cov = np.einsum("ij,ija,ijb->iab", w, x, x)
    vals, vecs = np.linalg.eigh(cov)
    inv_vals = np.where(vals > FLAT * vals[:, -1:], 1.0 / np.maximum(vals, 1e-300), 0.0)
    cov_pinv = np.einsum("iak,ik,ibk->iab", vecs, inv_vals, vecs)
    slope = w[..., None] * np.einsum("iab,ijb->ija", cov_pinv, x)  # the fitted gradient's weights
    return w + np.einsum("ia,ija->ij", points - centre, slope)


def contour_derivatives(points: np.ndarray, field: np.ndarray, smooth: np.ndarray):
    """d(field)/ds at each point of a closed polyline, from behind and from ahead (first-order,
    one-sided) and, where `smooth`, one shared central (second-order) derivative for both sides."""
    step = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)[:, None, None]
    behind_step = np.roll(step, 1, axis=0)
    ahead = (np.roll(field, -1, axis=0) - field) / step
    behind = (field - np.roll(field, 1, axis=0)) / behind_step
    central = (behind * step + ahead * behind_step) / (step + behind_step)
    smooth = smooth[:, None, None]
    return np.where(smooth, central, behind), np.where(smooth, central, ahead)


def bezier_displacements(basis: ModalBasis, outline: Outline, smoothing: float = SMOOTHING):
    """Per contour of `outline` (source units), Blender's form — (co, handle_left, handle_right),
    each (n, 2, n_modes) — of every mode's displacement per px of α."""
    sigma = smoothing * element_size(basis.mesh) / basis.transform.scale
    out = []
    for contour, (co, left, right) in zip(outline.contours, outline.to_bezier_points()):
        d = np.einsum("ij,jdm->idm", local_affine_fit(co, sigma), basis.at_source_points(co))  # (n, 2, n_modes)
        behind, ahead = contour_derivatives(co, d, ~corner_points(contour))
        reach_left = np.linalg.norm(left - co, axis=1)[:, None, None]
        reach_right = np.linalg.norm(right - co, axis=1)[:, None, None]
        out.append((d, d - reach_left * behind, d + reach_right * ahead))
    return out


CORNER_ANGLE = np.radians(10.0)  # a tangent break wider than this at an on-curve point is a corner
SAMPLE_SPACING = 0.5  # canvas px between samples of the exact curve, for measuring it


def segment_samples(contour: np.ndarray, max_spacing: float) -> np.ndarray:
    """Samples per segment of a contour (n, 4, 2) that keep them at most `max_spacing` apart."""
    from .subdivide import control_polygon_length
    return np.maximum(1, np.ceil(control_polygon_length(contour) / max_spacing)).astype(int)


def sample_contour(contour: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The cubics of a contour (n, 4, 2) at t = i / counts[s] for i < counts[s]: (Σ counts, 2)."""
    segment = np.repeat(np.arange(len(contour)), counts)
    t = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / np.repeat(counts, counts)
    b = np.stack([(1 - t) ** 3, 3 * t * (1 - t) ** 2, 3 * t ** 2 * (1 - t), t ** 3], axis=1)
    return np.einsum("qk,qkd->qd", b, contour[segment])


def corner_points(c: np.ndarray) -> np.ndarray:
    """Whether each on-curve point of a contour (n, 4, 2) breaks the tangent by over CORNER_ANGLE."""
    def direction(a, b):
        d = b - a
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    scale = max(float(np.ptp(c.reshape(-1, 2), axis=0).max()), 1e-300)
    # a handle on its point (a zero-length handle) takes the direction of the next control point
    outgoing = np.where((np.linalg.norm(c[:, 1] - c[:, 0], axis=1) > 1e-9 * scale)[:, None],
                        direction(c[:, 0], c[:, 1]), direction(c[:, 0], c[:, 2]))
    prev = np.roll(c, 1, axis=0)
    incoming = np.where((np.linalg.norm(prev[:, 3] - prev[:, 2], axis=1) > 1e-9 * scale)[:, None],
                        direction(prev[:, 2], prev[:, 3]), direction(prev[:, 1], prev[:, 3]))
    return np.arccos(np.clip(np.einsum("nd,nd->n", incoming, outgoing), -1, 1)) > CORNER_ANGLE


def sample_corners(outline: Outline, counts: list[np.ndarray]) -> list[np.ndarray]:
    """Per contour of `sample_contour`, whether each sample is an on-curve point with a tangent break."""
    out = []
    for c, n in zip(outline.contours, counts):
        corners = np.zeros(n.sum(), bool)
        corners[np.cumsum(n) - n] = corner_points(c)
        out.append(corners)
    return out


@dataclass
class ModalCurve:
    """A letter's modes on its (subdivided) Bézier outline: what Compute Modes puts on the curve."""

    basis: ModalBasis
    outline: Outline  # the subdivided outline, source units
    displacements: list  # per contour (co, handle_left, handle_right), each (n, 2, n_modes), per px of α
    key_units: np.ndarray  # (n_modes,) px of α that a shape key holds (its slider at 1)
    resolution: int  # Blender's samples per segment that draw `outline` as finely as the source

    def control_points(self, alpha) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per contour (co, handle_left, handle_right) with the modes at α (px), source units."""
        alpha = np.asarray(alpha, float)
        return [tuple(rest + d @ alpha for rest, d in zip(points, moved))
                for points, moved in zip(self.outline.to_bezier_points(), self.displacements)]

    def drawn(self, alphas) -> list[np.ndarray]:
        """Per contour (T, n_samples, 2) in canvas px: the curve that the control points (as the shape
        keys hold them) draw at each α of `alphas` (T, n_modes), read densely."""
        frames = [Outline.from_bezier_points(self.control_points(a), self.outline.fill_rule)
                  for a in np.atleast_2d(alphas)]
        return read_curves(self.outline, frames, self.basis.transform.to_canvas)[1]

    def drawn_rest(self):
        """The rest curve's samples in canvas px and its corners, for `metrics.smoothness`."""
        return read_curves(self.outline, [], self.basis.transform.to_canvas)[0]


def read_curves(rest: Outline, frames: list[Outline], to_canvas):
    """The rest outline and frames of it (same topology, source units) read densely for
    `metrics.smoothness`: the rest's samples and corners, and per contour (T, n_samples, 2) — the
    same curve parameters in every frame, at most SAMPLE_SPACING canvas px apart at rest."""
    from .metrics.smoothness import DrawnRest
    counts = [segment_samples(to_canvas(c), SAMPLE_SPACING) for c in rest.contours]
    still = DrawnRest([to_canvas(sample_contour(c, n)) for c, n in zip(rest.contours, counts)],
                      sample_corners(rest, counts), rest.fill_rule)
    moving = [np.stack([to_canvas(sample_contour(f.contours[k], n)) for f in frames]) if frames else None
              for k, n in enumerate(counts)]
    return still, moving


def modal_curve(outline: Outline, letter: str | None = None, resolution: int = 12,
                options: BasisOptions = BasisOptions(), basis: ModalBasis | None = None) -> ModalCurve:
    """The basis of `outline` (source units) carried onto its subdivided Bézier outline.

    Every segment ends at most ELEMENT_FRACTION of a mesh element long, so the modes bend it;
    `resolution` is the source's samples per segment (Blender's resolution_u), and the result's
    draws the subdivided outline no coarser.
    """
    basis = basis if basis is not None else compute_basis(outline, letter, options)
    fine = subdivide_to_length(outline, ELEMENT_FRACTION * element_size(basis.mesh) / basis.transform.scale)
    displacements = bezier_displacements(basis, fine)
    reach = np.concatenate([np.linalg.norm(co, axis=1) for co, _, _ in displacements]).max(axis=0)
    return ModalCurve(basis, fine, displacements, key_units(reach * basis.transform.scale),
                      resolution_after(outline, fine, resolution))
