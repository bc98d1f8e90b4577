"""Held parts (issue #21, item 1): a projection keeps them still, the free parts keep moving."""
import warnings

import numpy as np
import pytest

from modal_core.drive.hold import HOLD_TOLERANCE, held_core, hold_of
from modal_core.drive.periodic import phase_groups
from modal_core.drive.presets import PRESETS, preset_drive
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import default_font
from modal_core.metrics.motion import rigid_split
from modal_core.metrics.smoothness import StrokeCheck
from modal_core.modes.curve_modes import modal_curve
from modal_core.modes.interpolate import interpolation_matrix

TIMES = np.arange(32) / 32


class Held:
    """A letter's curve with its stem held: the drawn control points and which are held or free."""

    def __init__(self, letter, held=("stem",)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.curve = modal_curve(load_glyph(default_font(), letter), letter)
        b = self.curve.basis
        scale = b.transform.scale
        self.rest = np.concatenate([np.concatenate(c) for c in self.curve.outline.to_bezier_points()]) * scale
        self.moves = np.concatenate([np.concatenate(c) for c in self.curve.displacements]) * scale  # (K, 2, M) px
        W = interpolation_matrix(b.mesh.vertices, b.mesh.triangles, b.transform.to_canvas(self.rest / scale))
        weights = (W @ b.partition.blend.T).T
        self.core = held_core(weights, b.partition.names, held)
        self.free = ~np.isin(weights.argmax(axis=0), [b.partition.names.index(h) for h in held])
        self.hold = hold_of(self.moves, self.core, held)
        self.check = StrokeCheck.of_curve(self.curve)

    def preset(self, name, hold=True):
        b = self.curve.basis
        return preset_drive(name, b.modes, joints=b.joints(), strokes=self.curve.stroke_rates(), check=self.check,
                            hold=self.hold if hold else None)

    def frames(self, drive):
        return self.rest[None] + np.einsum("kdm,tm->tkd", self.moves, drive.coefficients(TIMES))

    def travel(self, drive):
        """Each point's farthest distance from rest over the loop (px)."""
        return np.linalg.norm(self.frames(drive) - self.rest[None], axis=2).max(axis=0)

    def free_articulated(self, drive):
        """The free parts' Articulated: what a rigid fit of their points leaves, mean px."""
        points = self.frames(drive)[:, self.free]
        return rigid_split(points.mean(axis=0), points, np.full(points.shape[1], 1 / points.shape[1]), 0.0)[1]


@pytest.fixture(scope="module", params="FTK")
def held(request):
    return request.param, Held(request.param)


# held / unheld, measured: F 1.17-1.88, T 0.78 (gait)-8.4, K 0.81 (gait)-1.81; the random gait loses
# most, where the strokes' bar scales the whole drive down around the hinges on the still stem
KEEPS_ARTICULATED = {"F": 0.8, "T": 0.75, "K": 0.75}


def test_a_held_stem_keeps_still_under_every_preset_while_the_free_parts_move(held):
    letter, h = held
    for name in PRESETS:
        free, kept = h.preset(name, hold=False), h.preset(name)
        unheld_travel, travel = h.travel(free), h.travel(kept)
        assert unheld_travel[h.core].max() > 0.1 * unheld_travel[h.free].max()  # unheld, the stem goes along
        assert travel[h.core].max() <= 0.03 * travel[h.free].max(), (letter, name)
        assert travel[h.free].max() > 10.0  # px on the 320 px canvas: the free parts still move
        assert h.free_articulated(kept) >= KEEPS_ARTICULATED[letter] * h.free_articulated(free), (letter, name)
        assert h.check.width_change(kept.coefficients(TIMES)) <= 0.2  # the strokes' bar holds


def test_the_projection_is_exact_and_leaves_the_free_parts_own_motion(held):
    letter, h = held
    modes = h.curve.basis.modes
    group, _ = phase_groups(modes)
    P = h.hold.projection(group)
    np.testing.assert_allclose(P @ P, P, atol=1e-6)  # a projection
    rng = np.random.default_rng(1)
    amplitudes = rng.normal(0, 5, (len(modes), 3))
    kept = h.hold.project(amplitudes, group)
    for k in range(3):  # each harmonic's column moves the held cores by at most the tolerance of its size
        for g in np.unique(group):
            a = np.where(group == g, kept[:, k], 0.0)
            size = np.sqrt(a @ h.hold.gram @ a)
            assert np.linalg.norm(h.hold.footprint @ a) <= HOLD_TOLERANCE * size + 1e-6
    stem = np.array([m.part == "stem" for m in modes])
    np.testing.assert_allclose(kept[stem], 0.0, atol=1e-6)  # the held part's own modes are gone
    whole = np.array([m.layer == "whole" for m in modes])
    assert np.abs(kept[whole]).max() < 0.5 * np.abs(amplitudes[whole]).max()  # the whole-letter bend carries the stem
    np.testing.assert_allclose(h.hold.project(kept, group), kept, atol=1e-6)


def test_nothing_held_is_no_hold_and_unknown_parts_are_named():
    assert hold_of(np.zeros((4, 2, 3)), np.zeros(4, bool)) is None
    with pytest.raises(ValueError, match="'tail'.*stem, arm"):
        held_core(np.zeros((2, 4)), ["stem", "arm"], ["tail"])
