"""Property-based: random simple polygons, with and without a hole, never crash the basis."""
import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from modal_core.errors import ModalCoreError
from modal_core.geometry.outline import Outline, line_to_cubic
from modal_core.modes.basis import compute_basis


def star_polygon(radii, phase, centre=(0.0, 0.0), clockwise=False):
    """A star-shaped polygon: angles evenly spread, radii drawn — always simple."""
    n = len(radii)
    angles = phase + 2 * np.pi * np.arange(n) / n
    pts = np.column_stack([centre[0] + np.cos(angles) * radii, centre[1] + np.sin(angles) * radii])
    if clockwise:
        pts = pts[::-1]
    return np.stack([line_to_cubic(pts[i], pts[(i + 1) % n]) for i in range(n)])


polygons = st.fixed_dictionaries({
    "radii": st.lists(st.floats(0.55, 1.0), min_size=5, max_size=14),
    "phase": st.floats(0, 2 * np.pi),
    "scale": st.sampled_from([0.01, 1.0, 700.0]),
    "hole": st.one_of(st.none(), st.floats(0.15, 0.3)),
})


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(polygons)
def test_random_polygons_give_finite_orthonormal_bases(case):
    contours = [case["scale"] * star_polygon(np.asarray(case["radii"]), case["phase"])]
    if case["hole"] is not None:  # inside the smallest possible outer radius, opposite direction
        contours.append(case["scale"] * star_polygon(np.full(7, case["hole"]), 0.3, clockwise=True))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no part table for a random shape: automatic parts
        try:
            basis = compute_basis(Outline(contours))
        except ModalCoreError as exc:  # a clear refusal is allowed, a crash is not
            assert str(exc)
            return
    assert np.all(np.isfinite(basis.fields))
    assert np.abs(basis.gram() - np.eye(basis.n_modes)).max() < 1e-8
    assert basis.n_modes == 1 + 5 * basis.partition.n_parts
    assert 2 <= basis.partition.n_parts <= 4
