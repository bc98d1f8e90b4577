import numpy as np

from modal_core.drive import Drive
from modal_core.timeline import (KEY_UNIT, SLIDER_LIMIT, in_slider_units, loop_frames_closed, slider_expressions,
                                 slider_values)


def random_drive(seed=0):
    rng = np.random.default_rng(seed)
    return Drive(rng.normal(0, 15, (6, 3)), rng.uniform(-np.pi, np.pi, 3), [0, 0, 1, 1, 2, 2], a_max=30.0, speed=2)


def test_slider_units_scale_alpha_exactly():
    drive = random_drive()
    t = np.linspace(0, 1, 33)
    np.testing.assert_allclose(in_slider_units(drive).coefficients(t) * KEY_UNIT, drive.coefficients(t), atol=1e-12)
    assert 30.0 / KEY_UNIT <= SLIDER_LIMIT


def test_expressions_evaluate_to_the_slider_values():
    drive = random_drive(1)
    start, loop = 5, 24
    frames = loop_frames_closed(start, loop)
    assert frames[0] == 5 and frames[-1] == 29 and len(frames) == 25
    values = slider_values(drive, frames, start, loop)
    np.testing.assert_allclose(values[0], values[-1], atol=1e-12)  # the closing frame repeats the first
    for m, expr in enumerate(slider_expressions(drive, start, loop)):
        got = [eval(expr, {"sin": np.sin, "exp": np.exp, "frame": f}) for f in frames]
        np.testing.assert_allclose(got, values[:, m], atol=1e-12)
