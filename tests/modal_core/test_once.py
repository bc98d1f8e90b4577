"""The once-drive: it starts on its start pose, ends on its end pose and holds it, its expressions
are Blender simple expressions that play the same numbers, and a preset's Once stays smooth."""
import numpy as np
import pytest

from modal_core.drive.expression import MAX_EXPRESSION, evaluate
from modal_core.drive.keys import Keys, shared_variables, span_frames
from modal_core.drive.once import ACTIONS, EASINGS, ONCE_DIGITS, TIME, Once, eased
from modal_core.drive.periodic import Drive
from modal_core.drive.presets import PRESETS, preset_drive
from modal_core.drive.turns import Turns
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import default_font
from modal_core.metrics.smoothness import StrokeCheck, smoothness
from modal_core.metrics.smoothness_report import BARS
from modal_core.modes.curve_modes import modal_curve

N_MODES = 16


def random_drive(seed=0, scale=15.0, speed=1):
    rng = np.random.default_rng(seed)
    return Drive(rng.normal(0, scale, (N_MODES, 3)), rng.uniform(-np.pi, np.pi, 4), rng.integers(0, 4, N_MODES),
                 speed=speed)


def random_pose(seed=1):
    return np.random.default_rng(seed).normal(0, 8, N_MODES)


@pytest.mark.parametrize("easing", EASINGS)
@pytest.mark.parametrize("action", ACTIONS)
def test_it_starts_on_its_start_pose_ends_on_its_end_pose_and_holds_both(action, easing):
    pose = random_pose()
    once = Once.of_action(action, random_drive(), pose, first_frame=11, length=40, loop_frames=24, easing=easing)
    start, end = (pose, 0 * pose) if action == "ENTRANCE" else (0 * pose, pose)
    before, first, last, after = once.alpha([-100, 11, 51, 5000])
    assert np.abs(once.alpha(np.arange(12, 51))).max() > 1.0  # it moves in between
    np.testing.assert_allclose(first, start, atol=1e-9)
    np.testing.assert_allclose(last, end, atol=1e-9)
    np.testing.assert_array_equal(before, first)
    np.testing.assert_array_equal(after, last)
    assert not once.loops and list(span_frames(once)[[0, -1]]) == [11, 51]


def test_the_motion_swells_in_and_out_without_a_kick():
    """Without a ramp (start = end = rest) the motion is the periodic drive under sin²: its first
    and last frames' slopes vanish, its middle plays the loop as it is."""
    drive = random_drive(scale=3.0)
    once = Once.of_action("EXIT", drive, np.zeros(N_MODES), 0, 48, 16)
    h = 1e-3
    slopes = (once.alpha([h, 48]) - once.alpha([0, 48 - h])) / h
    assert np.abs(slopes).max() < 1e-2 < np.abs((once.alpha([13 + h]) - once.alpha([13])) / h).max()
    np.testing.assert_allclose(once.alpha([24])[0], drive.coefficients([24 / 16])[0], atol=1e-12)


def test_easings_meet_their_ends_and_differ_in_the_middle():
    v = np.array([0.0, 0.5, 1.0])
    halves = {easing: eased(v, easing) for easing in EASINGS}
    assert all(list(e[[0, 2]]) == [0, 1] for e in halves.values())
    assert [halves[e][1] for e in ("EASE_IN", "LINEAR", "SMOOTH", "EASE_OUT")] == [0.25, 0.5, 0.5, 0.75]


def test_an_act_moves_first_and_reaches_its_pose_over_the_second_half():
    pose = random_pose()
    once = Once.of_action("ACT", Drive(np.zeros((N_MODES, 3)), [0.0], np.zeros(N_MODES, int)), pose, 1, 40, 20)
    np.testing.assert_array_equal(once.alpha([1, 10, 21]), 0.0)  # still the rest pose up to half-way
    np.testing.assert_allclose(once.alpha([31])[0], pose / 2, atol=1e-12)  # smoothstep's middle


@pytest.mark.parametrize("easing", EASINGS)
@pytest.mark.parametrize("first", [1, 1048573.6666667, -250.25])
def test_expressions_play_alpha_and_fit_blenders_limit_in_the_worst_case(easing, first):
    """Three harmonics of extreme amplitudes and phases at speed 8, a pose in every mode, frame
    numbers up to Blender's largest, a fractional first frame (a stagger) and a 2-frame loop."""
    rng = np.random.default_rng(7)
    drive = Drive(-rng.uniform(0.1, 60, (N_MODES, 3)) * 10.0 ** rng.integers(-3, 1, (N_MODES, 3)),
                  rng.uniform(-np.pi, -3, 4), np.arange(N_MODES) % 4, a_max=41.4, speed=8)
    for action in ACTIONS:
        pose = -rng.uniform(1, 20, N_MODES) * 1.2345678912
        once = Once.of_action(action, drive, pose, first, 479, 2.0 + 1 / 7, easing)
        frames = np.r_[first - 3, np.linspace(first, first + 479, 600), first + 479, first + 490]
        variables = shared_variables(once)
        assert list(variables) == [TIME]
        for m in range(N_MODES):
            text = once.expression(m, scale=1 / 2.07)
            assert len(text) <= MAX_EXPRESSION and "np." not in text and "frame" not in text
            np.testing.assert_allclose(evaluate(text, frames, variables) * 2.07, once.alpha(frames)[:, m],
                                       atol=2e-3, rtol=10.0 ** (1 - ONCE_DIGITS))


def test_a_still_mode_writes_zero_and_a_pose_only_mode_no_motion():
    drive = Drive(np.zeros((2, 3)), [0.0], [0, 0])
    once = Once.of_action("EXIT", drive, [0.0, 5.0], 1, 10, 10, "LINEAR")
    assert once.expression(0) == "0"
    assert "sin" not in once.expression(1) and evaluate(once.expression(1), [11.0], once.variables)[0] == 5.0


def test_keys_play_a_once_with_real_turns_within_the_limit():
    """Composed with real turns (a rotate key's sin θ and its turn key's cos θ of the Once's α), the
    worst case still fits, and the keys' values are their expressions'."""
    drive = random_drive(scale=60.0, speed=8)
    once = Once.of_action("ACT", drive, random_pose(), 1048574, 479, 7, "EASE_OUT")
    units = np.full(N_MODES, 2.5)
    keys = Keys(units, Turns((0, 5), (0.0123456789, -0.0234567891)))
    frames = np.linspace(1048570, 1048574 + 485, 300)
    texts = keys.expressions(once)
    values = keys.values(once, frames)
    assert len(texts) == N_MODES + 2 and max(map(len, texts)) <= MAX_EXPRESSION
    for k, text in enumerate(texts):
        np.testing.assert_allclose(evaluate(text, frames, once.variables), values[:, k], atol=1e-4)


@pytest.mark.parametrize("bad, match", [
    (dict(action="LEAVE"), "unknown action"), (dict(easing="BOUNCE"), "unknown easing"),
    (dict(length=0), "positive length"), (dict(pose=np.zeros(3)), "start pose must be 16"),
    (dict(pose=np.full(N_MODES, np.nan)), "finite"),
])
def test_bad_settings_are_refused_with_what_to_fix(bad, match):
    settings = dict(action="EXIT", pose=random_pose(), length=20, easing="SMOOTH") | bad
    with pytest.raises(ValueError, match=match):
        Once.of_action(settings["action"], random_drive(), settings["pose"], 1, settings["length"], 16,
                       settings["easing"])


@pytest.fixture(scope="module")
def k_curve(k_basis):
    return modal_curve(load_glyph(default_font(), "K"), "K", basis=k_basis)


@pytest.mark.parametrize("preset", PRESETS)
def test_every_frame_of_a_presets_once_is_within_the_smoothness_bars(k_curve, preset):
    """A K exits into a pose its preset itself reaches (its loop's quarter), the preset's motion
    playing on the way: each of the 49 frames, measured alone, keeps the report's bars."""
    curve = k_curve
    drive = preset_drive(preset, curve.basis.modes, joints=curve.basis.joints(), strokes=curve.stroke_rates(),
                         check=StrokeCheck.of_curve(curve))
    pose = drive.coefficients([0.25])[0]
    once = Once.of_action("EXIT", drive, pose, 1, 48, 16)
    rest = curve.drawn_rest()
    reports = [smoothness(rest, curve.drawn(once.alpha([f]).repeat(2, axis=0))) for f in range(1, 50)]
    worst = {"crease": max(r.crease for r in reports), "sharpest_new_bend": min(r.sharpest_new_bend for r in reports),
             "new_inflections": max(r.new_inflections for r in reports),
             "stroke_width_change": max(r.stroke_width_change for r in reports)}
    print(preset, {k: round(v, 3) for k, v in worst.items()})
    assert worst["crease"] <= BARS["crease"] and worst["sharpest_new_bend"] >= BARS["sharpest_new_bend"]
    assert worst["new_inflections"] < BARS["new_inflections"]
    assert worst["stroke_width_change"] <= BARS["stroke_width_change"]
    assert np.abs(once.alpha([49])[0] - pose).max() < 0.1 and np.abs(once.alpha(np.arange(1, 50))).max() > 1.0
