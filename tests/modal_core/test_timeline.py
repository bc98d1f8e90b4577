import numpy as np

from modal_core.drive.periodic import Drive
from modal_core.drive.timeline import (A_MAX_LIMIT, KEY_REACH, SLIDER_CAP, SLIDER_LIMIT, key_units, loop_frames_closed,
                                       slider_expressions, slider_ranges, slider_values)


def random_drive(seed=0):
    rng = np.random.default_rng(seed)
    return Drive(rng.normal(0, 15, (6, 3)), rng.uniform(-np.pi, np.pi, 3), [0, 0, 1, 1, 2, 2], a_max=20.0, speed=2)


UNITS = np.array([4.0, 9.5, 2.07, 15.0, 3.3, 6.0])


def test_slider_values_are_alpha_over_each_modes_unit():
    drive = random_drive()
    t = np.linspace(0, 1, 33)
    values = slider_values(drive, t * 24 + 5, 5, 24, UNITS)
    np.testing.assert_allclose(values * UNITS, drive.coefficients(t), atol=1e-12)


def test_units_give_every_slider_the_same_reach_and_never_clip_the_drive():
    reach = np.array([0.5, 1.0, 3.0, 12.0])  # canvas px per px of α
    units = key_units(reach)
    np.testing.assert_allclose((units * reach)[:3], KEY_REACH)
    assert units[3] == A_MAX_LIMIT / SLIDER_CAP  # the most concentrated mode: floored, so a_max fits
    ranges = slider_ranges(units)
    assert np.all(ranges >= SLIDER_LIMIT) and np.all(ranges <= SLIDER_CAP)
    assert np.all(A_MAX_LIMIT / units <= ranges + 1e-12)


def test_expressions_evaluate_to_the_slider_values():
    drive = random_drive(1)
    start, loop = 5, 24
    frames = loop_frames_closed(start, loop)
    assert frames[0] == 5 and frames[-1] == 29 and len(frames) == 25
    values = slider_values(drive, frames, start, loop, UNITS)
    np.testing.assert_allclose(values[0], values[-1], atol=1e-12)  # the closing frame repeats the first
    for m, expr in enumerate(slider_expressions(drive, start, loop, UNITS)):
        got = [eval(expr, {"sin": np.sin, "exp": np.exp, "frame": f}) for f in frames]
        np.testing.assert_allclose(got, values[:, m], atol=1e-8)
