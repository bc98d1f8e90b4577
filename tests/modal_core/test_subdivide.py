import numpy as np
import pytest

from modal_core.geometry.outline import Outline, line_to_cubic
from modal_core.geometry.subdivide import (ELEMENT_FRACTION, control_polygon_length, element_size, flatness,
                                           resolution_after, split_cubic, subdivide_to_length)


def cubic_points(segments, t):
    t = np.asarray(t)[:, None]
    w = np.hstack([(1 - t) ** 3, 3 * t * (1 - t) ** 2, 3 * t ** 2 * (1 - t), t ** 3])
    return np.einsum("sk,nkd->nsd", w, segments)


def test_split_traces_the_same_curve():
    rng = np.random.default_rng(1)
    seg = rng.normal(size=(5, 4, 2))
    for t in (0.5, 0.3):
        left, right = split_cubic(seg, t)
        s = np.linspace(0, 1, 11)
        np.testing.assert_allclose(cubic_points(left, s), cubic_points(seg, t * s), atol=1e-12)
        np.testing.assert_allclose(cubic_points(right, s), cubic_points(seg, t + (1 - t) * s), atol=1e-12)


def test_subdivision_keeps_the_curve_and_bounds_the_length():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    outline = Outline([np.stack([line_to_cubic(square[i], square[(i + 1) % 4]) for i in range(4)])])
    finer = subdivide_to_length(outline, 3.0)
    (contour,) = finer.contours
    assert control_polygon_length(contour).max() <= 3.0
    assert len(contour) == 16  # 10 long → 4 pieces each: two halvings
    np.testing.assert_allclose(contour[0, 0], [0, 0])  # same starting point
    np.testing.assert_allclose(contour[:, 3], np.roll(contour[:, 0], -1, axis=0))  # still closed
    dense = np.concatenate(finer.flatten(8))
    assert np.all(np.isclose(dense, 0) | np.isclose(dense, 10), axis=1).any()
    on_square = (np.isclose(dense[:, 0], 0) | np.isclose(dense[:, 0], 10) |
                 np.isclose(dense[:, 1], 0) | np.isclose(dense[:, 1], 10))
    assert on_square.all()
    with pytest.raises(ValueError, match="positive"):
        subdivide_to_length(outline, 0.0)


def test_k_gets_a_segment_per_half_element(k_basis):
    from modal_core.geometry.glyph import load_glyph
    from modal_core.geometry.typefaces import default_font
    outline = load_glyph(default_font(), "K")
    h = element_size(k_basis.mesh)
    assert 4 < h < 15  # px on the canvas
    finer = subdivide_to_length(outline, ELEMENT_FRACTION * h / k_basis.transform.scale)
    lengths = np.concatenate([control_polygon_length(c) for c in finer.contours]) * k_basis.transform.scale
    assert lengths.max() <= ELEMENT_FRACTION * h + 1e-9
    assert 100 < len(lengths) < 1000


def test_resolution_keeps_the_flattening_error():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    lines = Outline([np.stack([line_to_cubic(square[i], square[(i + 1) % 4]) for i in range(4)])])
    assert resolution_after(lines, subdivide_to_length(lines, 3.0), 12) == 1  # straight: chords are exact
    angle = np.linspace(0, 2 * np.pi, 5)
    k = 4 / 3 * np.tan(np.pi / 8)  # four cubics make a circle
    circle = Outline([np.stack([[[np.cos(a), np.sin(a)], [np.cos(a) - k * np.sin(a), np.sin(a) + k * np.cos(a)],
                                 [np.cos(b) + k * np.sin(b), np.sin(b) - k * np.cos(b)], [np.cos(b), np.sin(b)]]
                                for a, b in zip(angle[:-1], angle[1:])]) * 100])
    finer = subdivide_to_length(circle, 20.0)  # each quarter in 8: flatness falls ~4x per halving
    r = resolution_after(circle, finer, 12)
    assert 1 <= r <= 2
    assert flatness(finer.contours[0]).max() / r ** 2 <= flatness(circle.contours[0]).max() / 12 ** 2 + 1e-12
    assert resolution_after(circle, circle, 12) == 12
