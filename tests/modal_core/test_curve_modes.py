import numpy as np

from modal_core.curve_modes import along_contour_smoothing, bezier_displacements
from modal_core.glyph import load_glyph
from modal_core.subdivide import ELEMENT_FRACTION, element_size, subdivide_to_length
from modal_core.typefaces import default_font


def fine_k(k_basis):
    outline = load_glyph(default_font(), "K")
    return subdivide_to_length(outline, ELEMENT_FRACTION * element_size(k_basis.mesh) / k_basis.transform.scale)


def test_smoothing_keeps_constants_and_is_periodic():
    angle = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    circle = np.column_stack([np.cos(angle), np.sin(angle)])
    w = along_contour_smoothing(circle, 0.3)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    np.testing.assert_allclose(w[0, 1], w[0, -1])  # no seam where the contour starts
    np.testing.assert_allclose(w, np.roll(np.roll(w, 5, axis=0), 5, axis=1), atol=1e-12)


def test_rigid_translation_moves_every_point_alike(k_basis):
    fine = fine_k(k_basis)
    (co, left, right), = bezier_displacements(k_basis, fine)
    m = [mode.name for mode in k_basis.modes].index("stem.move_x")
    canvas = k_basis.transform.to_canvas(fine.contours[0][:, 0])
    stem = k_basis.partition.label_points(canvas) == 0
    low = canvas[:, 1] > np.percentile(canvas[:, 1], 85)  # the stem's foot, far from the joint band
    d = co[stem & low, :, m]
    assert len(d) > 5
    assert np.allclose(d[:, 1], 0, atol=1e-9) and np.ptp(d[:, 0]) < 0.05 * np.abs(d[:, 0]).max()


def test_handles_follow_their_segment_linearly(k_basis):
    fine = fine_k(k_basis)
    (co, left, right), = bezier_displacements(k_basis, fine)
    np.testing.assert_allclose(right, (2 * co + np.roll(co, -1, axis=0)) / 3)
    np.testing.assert_allclose(left, (2 * co + np.roll(co, 1, axis=0)) / 3)


def test_no_steps_between_neighbouring_points(k_basis):
    """Raw extrapolation jumps at corners; the smoothed displacement changes gradually."""
    fine = fine_k(k_basis)
    co_points = fine.contours[0][:, 0]
    raw = k_basis.at_source_points(co_points)
    (smooth, _, _), = bezier_displacements(k_basis, fine)
    step = lambda d: np.linalg.norm(d - np.roll(d, 1, axis=0), axis=1).max(axis=0)  # noqa: E731
    assert np.all(step(smooth) <= step(raw) + 1e-12)
    assert np.median(step(smooth) / step(raw)) < 0.6  # raw extrapolation is already blended near corners
