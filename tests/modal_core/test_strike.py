"""The strike: every mode rings at its own eigenvalue's pitch and dies down with the damping set,
measured from the sampled α (zero crossings, the envelope) as a viewer of the frames would."""
import numpy as np
import pytest

from modal_core.drive.expression import MAX_EXPRESSION, evaluate
from modal_core.drive.hold import HOLD_CORE, hold_of
from modal_core.drive.keys import Keys, span_frames
from modal_core.drive.periodic import A_MAX
from modal_core.drive.presets import WIDTH_BAR
from modal_core.drive.strike import RING_DOWN, SHOWN, STRIKE_PEAK, Strike, strike, strike_frames
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import default_font
from modal_core.metrics.smoothness import StrokeCheck
from modal_core.modes.curve_modes import modal_curve

FPS = 24.0
PITCH = 1.5  # Hz: the whole-letter bend of K, 16 frames a cycle
DAMPING = 0.04


@pytest.fixture(scope="module")
def k_curve():
    return modal_curve(load_glyph(default_font(), "K"), "K")


def eigenvalues(modes):
    return np.array([m.eigenvalue for m in modes])


def expected_hz(modes, pitch=PITCH):
    lam = eigenvalues(modes)
    return pitch * np.sqrt(lam / np.nanmin(lam))


def zero_crossings(samples) -> np.ndarray:
    """Frames (fractional, linear between samples) where the sampled ring changes sign; a sample
    that is exactly 0 (Blender 5.0 writes a tiny driven value so) lies between its neighbours."""
    x = np.asarray(samples, float)
    nonzero = np.flatnonzero(x)
    a, b = nonzero[:-1], nonzero[1:]
    change = np.sign(x[a]) != np.sign(x[b])
    a, b = a[change], b[change]
    return a + (b - a) * x[a] / (x[a] - x[b])


def measured_ring(samples, fps=FPS) -> tuple[float, float]:
    """(Hz, damping ratio) of a single mode's ring sampled once a frame from its strike on: the
    frequency from the mean spacing of its zero crossings (half a cycle each), the decay from the
    log of its envelope, read as the root of the squared samples summed over each half cycle."""
    crossings = zero_crossings(samples)
    hz = fps / (2 * np.mean(np.diff(crossings)))
    x = np.asarray(samples, float)
    frames = np.arange(len(x))
    energy, middle = [], []
    for a, b in zip(crossings[:-1], crossings[1:]):  # a half cycle's energy falls as exp(-2 d t)
        inside = (frames > a) & (frames < b)
        energy.append(np.sum(x[inside] ** 2))
        middle.append((a + b) / 2)
    energy, middle = np.array(energy), np.array(middle)
    decay = -np.polyfit(middle, 0.5 * np.log(energy), 1)[0]  # per frame
    w = 2 * np.pi * hz / fps
    return hz, decay / np.hypot(decay, w)


def single_strike(modes, **kwargs):
    return strike(modes, (0,), kwargs.pop("pitch", PITCH), kwargs.pop("damping", DAMPING), FPS, **kwargs)


def test_every_mode_rings_at_its_own_eigenvalue_and_decays_with_the_damping(k_curve):
    modes = k_curve.basis.modes
    struck = single_strike(modes)
    frames = np.arange(0, 400)
    alpha = struck.alpha(frames)
    hz = expected_hz(modes)
    ringing = np.flatnonzero(struck.amplitudes)
    assert len(ringing) >= 5  # the whole-letter bend and the parts' bends
    for m in ringing:
        measured, zeta = measured_ring(alpha[:, m])
        assert measured == pytest.approx(hz[m], rel=0.01), modes[m].name
        assert zeta == pytest.approx(DAMPING, rel=0.01), modes[m].name
    softest = int(np.nanargmin(eigenvalues(modes)))
    assert measured_ring(alpha[:, softest])[0] == pytest.approx(PITCH, rel=0.01)  # the chosen pitch


def test_rigid_modes_and_rings_too_fast_to_see_stay_at_rest(k_curve):
    modes = k_curve.basis.modes
    struck = single_strike(modes)
    rigid = np.array([m.layer == "rigid" for m in modes])
    too_fast = expected_hz(modes) > SHOWN * FPS
    assert too_fast.any() and not too_fast[~rigid & ~np.isnan(expected_hz(modes))].all()
    np.testing.assert_array_equal(struck.amplitudes[rigid | too_fast], 0.0)
    assert np.all(struck.amplitudes[~rigid & ~too_fast] > 0)
    np.testing.assert_array_equal(struck.alpha(np.arange(100))[:, rigid | too_fast], 0.0)
    slower = single_strike(modes, pitch=0.5)  # at a third of the pitch every bend can be seen
    assert np.all(slower.amplitudes[~rigid] > 0)


def test_an_equal_impulse_on_every_mode_swings_the_softest_furthest(k_curve):
    modes = k_curve.basis.modes
    struck = single_strike(modes, strength=1.0)
    ringing = struck.amplitudes > 0
    # amplitude × ring rate is the impulse: the same for every mode
    np.testing.assert_allclose(struck.amplitudes[ringing] * struck.rates[ringing],
                               STRIKE_PEAK * A_MAX * struck.rates[ringing].min(), rtol=1e-12)
    assert struck.amplitudes.max() == pytest.approx(STRIKE_PEAK * A_MAX)
    np.testing.assert_allclose(single_strike(modes, strength=0.5).amplitudes, 0.5 * struck.amplitudes)


def test_it_rests_before_the_strike_and_lasts_until_the_slowest_ring_is_down(k_curve):
    modes = k_curve.basis.modes
    struck = strike(modes, (10, 40), PITCH, 0.1, FPS)
    np.testing.assert_array_equal(struck.alpha(np.arange(-5, 11)), 0.0)
    assert not struck.loops and struck.first_frame == 10
    slowest = struck.decays[struck.amplitudes > 0].min()
    end = struck.first_frame + struck.length
    assert np.exp(-slowest * (end - 40)) == pytest.approx(RING_DOWN)
    frames = span_frames(struck)
    assert frames[0] == 10 and frames[-1] >= end
    # what is left at the end is at most RING_DOWN of the first strike's swing, of each strike
    assert np.abs(struck.alpha([end])).max() <= 2 * RING_DOWN * struck.amplitudes.max()


def test_re_strikes_superpose(k_curve):
    modes = k_curve.basis.modes
    frames = np.arange(0, 200)
    both = strike(modes, (5, 37), PITCH, DAMPING, FPS)
    first = strike(modes, (5,), PITCH, DAMPING, FPS)
    np.testing.assert_allclose(both.alpha(frames), first.alpha(frames) + first.alpha(frames - 32), atol=1e-12)


def test_drivers_are_the_strike_as_simple_expressions_within_blenders_limit(k_curve):
    modes = k_curve.basis.modes
    struck = strike(modes, (1, 49, 97), PITCH, 0.1, FPS, check=StrokeCheck.of_curve(k_curve))
    keys = Keys(k_curve.key_units)
    frames = span_frames(struck)
    expressions = keys.expressions(struck)
    assert max(map(len, expressions)) <= MAX_EXPRESSION
    assert all("np." not in e and "**" not in e and "tanh" not in e for e in expressions)
    values = keys.values(struck, frames)
    for m, expression in enumerate(expressions):
        np.testing.assert_allclose(evaluate(expression, frames), values[:, m], rtol=1e-8, atol=1e-9)
    assert np.abs(values).max() > 0.1


def test_more_strikes_than_a_driver_holds_are_refused_with_how_many_fit(k_curve):
    struck = strike(k_curve.basis.modes, (1, 49, 97, 145), PITCH, 0.1, FPS)
    with pytest.raises(ValueError, match=r"over Blender's 255; 4 strikes do not fit, 3 do: strike at most 3 times, "
                                         r"or Bake"):
        Keys(k_curve.key_units).expressions(struck)
    assert Keys(k_curve.key_units).values(struck, span_frames(struck)).shape[1] == len(k_curve.basis.modes)


def test_the_strokes_stay_within_the_width_bar_however_hard_the_strike(k_curve):
    check = StrokeCheck.of_curve(k_curve)
    modes = k_curve.basis.modes
    free = strike(modes, (1, 25), PITCH, 0.05, FPS, strength=4.0)
    kept = strike(modes, (1, 25), PITCH, 0.05, FPS, strength=4.0, check=check)
    assert check.width_change(free.alpha(span_frames(free))) > WIDTH_BAR  # the bar has work to do
    width = check.width_change(kept.alpha(span_frames(kept)))
    assert 0.8 * WIDTH_BAR < width <= WIDTH_BAR  # played as large as the bar allows, within a bisection step
    factor = kept.amplitudes.max() / free.amplitudes.max()
    np.testing.assert_allclose(kept.amplitudes, factor * free.amplitudes)  # one factor: the same chord
    soft = strike(modes, (1, 25), PITCH, 0.05, FPS, strength=1.0, check=check)
    np.testing.assert_array_equal(soft.amplitudes, strike(modes, (1, 25), PITCH, 0.05, FPS).amplitudes)


def test_a_held_part_keeps_still(k_curve):
    basis = k_curve.basis
    r = basis.partition.names.index("stem")
    core = basis.partition.blend[r] >= HOLD_CORE
    hold = hold_of(basis.fields.reshape(-1, 2, basis.fields.shape[1]), core, ("stem",))
    struck = single_strike(basis.modes, hold=hold)
    free = single_strike(basis.modes)
    moved = (basis.fields @ struck.alpha(np.arange(60)).T).reshape(-1, 2, 60)
    free_moved = (basis.fields @ free.alpha(np.arange(60)).T).reshape(-1, 2, 60)
    held_peak = np.linalg.norm(moved[core], axis=1).max()
    assert held_peak <= 0.03 * np.linalg.norm(moved[~core], axis=1).max()
    assert np.linalg.norm(free_moved[core], axis=1).max() > 10 * held_peak  # unheld, the stem rings too
    stem_bends = [m for m, mode in enumerate(basis.modes) if mode.part == "stem" and mode.layer == "local"]
    np.testing.assert_array_equal(struck.amplitudes[stem_bends], 0.0)
    arms = [m for m, mode in enumerate(basis.modes) if mode.part != "stem" and mode.layer == "local"]
    assert np.count_nonzero(struck.amplitudes[arms]) >= 2  # the arms still ring


@pytest.mark.parametrize("text, frames", [("1, 49, 97", (1, 49, 97)), ("97 1;49", (1, 49, 97)), (" 12 ", (12,)),
                                          ("-5, 0", (-5, 0))])
def test_strike_frames_are_read_from_a_list(text, frames):
    assert strike_frames(text) == frames


@pytest.mark.parametrize("text, match", [("", "empty"), ("1, two", "'two' is not a whole frame number"),
                                         ("1.5", "'1.5' is not a whole"), ("3, 3", "frame 3 is struck twice")])
def test_bad_strike_frames_say_what_to_write(text, match):
    with pytest.raises(ValueError, match=match):
        strike_frames(text)


@pytest.mark.parametrize("kwargs, match", [
    ({"pitch": 7.0}, r"7 Hz cannot be seen at 24 frames per second: choose a pitch above 0 and at most 6 Hz"),
    ({"pitch": 0.0}, "cannot be seen"), ({"damping": 0.0}, "rings for ever"), ({"damping": 1.0}, "do not ring"),
    ({"strength": -1.0}, "strength must be 0 or more")])
def test_bad_strike_settings_are_refused(k_curve, kwargs, match):
    with pytest.raises(ValueError, match=match):
        single_strike(k_curve.basis.modes, **kwargs)


def test_strikes_out_of_order_are_refused():
    with pytest.raises(ValueError, match="in order"):
        Strike(np.ones(2), np.ones(2), np.ones(2), (5.0, 1.0))
