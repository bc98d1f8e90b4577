"""Real turns (issue #21, item 4): a part's turn played as a rotation, and a separate piece's spin."""
import warnings

import numpy as np
import pytest

from modal_core.drive.expression import evaluate
from modal_core.drive.keys import Keys, span_frames
from modal_core.drive.periodic import Drive, phase_groups
from modal_core.drive.turns import Turns, turn_offsets, turn_rates
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import default_font
from modal_core.metrics.smoothness import StrokeCheck
from modal_core.modes.curve_modes import modal_curve
from modal_core.modes.interpolate import interpolation_matrix
from modal_core.modes.joints import rigid_motion


class Turned:
    """A letter's curve as its shape keys play it with every rotate mode turned: mode keys, then turn keys."""

    def __init__(self, letter):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.curve = curve = modal_curve(load_glyph(default_font(), letter), letter)
        b = curve.basis
        self.modes = b.modes
        rates = turn_rates(b.mesh.vertices, b.partition.blend, b.fields, b.modes, b.partition.names)
        turned = tuple(m for m, mode in enumerate(b.modes) if mode.kind == "rotate")
        self.turns = Turns(turned, tuple(rates[m] for m in turned))
        self.keys = Keys(curve.key_units, self.turns)
        # per contour (co, left, right), each (n, 2, n_keys): every key's offsets per slider unit
        self.splines = [tuple(np.concatenate([d * curve.key_units, *(turn_offsets(d[..., m] * curve.key_units[m],
                                                                                  rates[m], curve.key_units[m], y_up=True)[..., None]
                                                                     for m in turned)], axis=-1) for d in moved)
                        for moved in curve.displacements]
        self.rest = curve.outline.to_bezier_points()
        self.check = StrokeCheck(self.rest, self.splines, b.transform, curve.outline.fill_rule)
        scale = b.transform.scale
        co = np.concatenate([c[0] for c in self.rest])
        W = interpolation_matrix(b.mesh.vertices, b.mesh.triangles, b.transform.to_canvas(co))
        self.weights = (W @ b.partition.blend.T).T
        self.names = b.partition.names
        self.contour = np.concatenate([np.full(len(c[0]), i) for i, c in enumerate(self.rest)])
        self.co, self.co_keys = co * scale, np.concatenate([s[0] for s in self.splines]) * scale

    def points(self, sliders):
        """On-curve points (px) at key slider values (n_keys,)."""
        return self.co + self.co_keys @ np.asarray(sliders)

    def sliders_turning(self, mode, angle):
        """Slider values that turn one rotate mode by `angle`, everything else at rest."""
        i = self.turns.modes.index(mode)
        rate, unit = self.turns.rates[i], self.keys.units[mode]
        values = np.zeros(len(self.modes) + len(self.turns.modes))
        values[mode], values[len(self.modes) + i] = Turns.key_values(np.array(angle), rate, unit)
        return values

    def core_edges(self, mode):
        """Consecutive on-curve points of one contour where the part is drawn rigid: its rotate key
        moves them exactly as one rigid turn does (its blend weight there is 1)."""
        b = self.curve.basis
        part = b.partition.blend[self.names.index(self.modes[mode].part)]
        vx, vy, turn = rigid_motion(b.fields[:, mode], b.mesh.vertices, part)
        canvas = b.transform.to_canvas(self.co / b.transform.scale)
        exact = b.transform.vectors_from_canvas(np.column_stack([vx - turn * canvas[:, 1], vy + turn * canvas[:, 0]]))
        moved = np.concatenate([c[0][..., mode] for c in self.curve.displacements])
        rigid = np.linalg.norm(moved - exact, axis=1) <= 1e-9 * np.linalg.norm(exact, axis=1)
        i = np.flatnonzero(rigid[:-1] & rigid[1:] & (self.contour[:-1] == self.contour[1:]))
        return i, i + 1


@pytest.fixture(scope="module")
def k():
    return Turned("K")


@pytest.mark.parametrize("angle", [np.pi / 2, -np.pi / 2])
def test_a_leaf_part_turned_a_quarter_keeps_its_rigid_core_where_the_linear_turn_lengthens_it(k, angle):
    arm = k.modes.index(next(m for m in k.modes if m.name == "upper_arm.rotate"))
    a, b = k.core_edges(arm)
    assert len(a) > 20  # the arm's far end: a third of its outline
    rest = np.linalg.norm(k.co[b] - k.co[a], axis=1)
    turned = k.points(k.sliders_turning(arm, angle))
    ratio = np.linalg.norm(turned[b] - turned[a], axis=1) / rest
    assert np.abs(ratio - 1).max() < 0.01
    linear = np.zeros_like(k.sliders_turning(arm, angle))
    linear[arm] = angle / (k.turns.rates[k.turns.modes.index(arm)] * k.keys.units[arm])
    stretched = k.points(linear)
    lengthened = np.linalg.norm(stretched[b] - stretched[a], axis=1) / rest
    assert np.median(lengthened) > 1.7  # the linearized turn: √(1 + (π/2)²) ≈ 1.86 where rigid
    # and the arm really turned: its core's edges point a quarter turn round
    before, after = k.co[b] - k.co[a], turned[b] - turned[a]
    cross = before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0]
    turn = np.arctan2(cross, np.einsum("nd,nd->n", before, after))
    np.testing.assert_allclose(abs(np.median(turn)), np.pi / 2, atol=0.02)


@pytest.mark.parametrize("part", ["upper_arm", "lower_leg"])
def test_attached_parts_keep_their_strokes_within_the_bar_up_to_sixty_degrees(k, part):
    mode = k.modes.index(next(m for m in k.modes if m.name == f"{part}.rotate"))
    for angle in np.radians([-60, -30, 30, 60]):
        assert k.check.width_change(k.sliders_turning(mode, angle)[None]) <= 0.2, (part, np.degrees(angle))


def test_the_dot_of_i_spins_a_full_turn_per_loop_seamlessly():
    i = Turned("i")
    dot = next(m for m, mode in enumerate(i.modes) if mode.name == "dot.rotate")
    at = i.turns.modes.index(dot)
    spins = tuple(1 if m == dot else 0 for m in i.turns.modes)
    turns = Turns(i.turns.modes, i.turns.rates, spins)
    keys = Keys(i.keys.units, turns)
    group, names = phase_groups(i.modes)
    motion = Drive(np.zeros((len(i.modes), 3)), np.zeros(len(names)), group).on_timeline(5, 24)
    frames = span_frames(motion)
    values = keys.values(motion, frames)
    np.testing.assert_allclose(values[0], values[-1], atol=1e-12)  # seamless: the closing frame is the first
    inside = i.weights[i.names.index("dot")] >= 0.99
    rest = i.co[inside]
    centre = rest.mean(axis=0)
    half = i.points(values[12])[inside]  # frame 17: half the loop, half a turn
    np.testing.assert_allclose(half - centre, -(rest - centre), atol=0.02 * np.ptp(rest, axis=0).max())
    quarter = i.points(values[6])[inside]
    np.testing.assert_allclose(np.linalg.norm(quarter - centre, axis=1), np.linalg.norm(rest - centre, axis=1),
                               atol=0.01 * np.ptp(rest, axis=0).max())
    for key, expression in enumerate(keys.expressions(motion)):  # the drivers play the same values
        assert len(expression) <= 255
        np.testing.assert_allclose(evaluate(expression, frames), values[:, key], atol=1e-8)
    assert turns.spin(at) == 1


def test_turned_drivers_play_the_turn_of_the_drive(k):
    group, names = phase_groups(k.modes)
    rng = np.random.default_rng(3)
    drive = Drive(rng.normal(0, 12, (len(k.modes), 3)), rng.uniform(-np.pi, np.pi, len(names)), group)
    motion = drive.on_timeline(1e5 + 0.5, 48)
    frames = span_frames(motion)
    values = k.keys.values(motion, frames)
    angles = k.turns.angles(motion, frames)
    for i, m in enumerate(k.turns.modes):
        np.testing.assert_allclose(angles[:, i], k.turns.rates[i] * motion.alpha(frames)[:, m])
    for key, expression in enumerate(k.keys.expressions(motion)):
        assert len(expression) <= 255 and "np." not in expression
        np.testing.assert_allclose(evaluate(expression, frames), values[:, key], atol=1e-7)


def test_a_turn_needs_a_rate_and_whole_spins():
    with pytest.raises(ValueError, match="non-zero rate"):
        Turns((0,), (0.0,))
    with pytest.raises(ValueError, match="whole turns"):
        Turns((0,), (0.1,), (0.5,))
