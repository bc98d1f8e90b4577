import numpy as np
import pytest

from modal_core.drive.expression import MAX_EXPRESSION
from modal_core.drive.periodic import Drive, phase_groups, still_drive


def random_drive(n_modes=16, n_groups=4, seed=0):
    rng = np.random.default_rng(seed)
    return Drive(rng.normal(0, 15, (n_modes, 3)), rng.uniform(-np.pi, np.pi, n_groups),
                 rng.integers(0, n_groups, n_modes))


def test_loop_is_seamless_and_bounded():
    drive = random_drive()
    a = drive.coefficients([0.0, 1.0, 2.0])
    np.testing.assert_allclose(a[0], a[1], atol=1e-9)
    np.testing.assert_allclose(a[0], a[2], atol=1e-9)
    assert np.abs(drive.coefficients(np.linspace(0, 1, 200))).max() < drive.a_max


def test_small_amplitudes_are_linear_sums_of_harmonics():
    drive = Drive([[1e-4, 0, 0], [0, 0, 1e-4]], [0.0, 0.5], [0, 1])
    t = np.linspace(0, 1, 7)
    expected = np.column_stack([1e-4 * np.sin(2 * np.pi * t), 1e-4 * np.sin(6 * np.pi * t + 0.5)]) / np.sqrt(3)
    np.testing.assert_allclose(drive.coefficients(t), expected, rtol=1e-6)


def test_simple_expression_evaluates_to_the_drive():
    drive = random_drive()
    start, loop = 7.0, 48.0
    frames = np.arange(7, 7 + 48, 5.0)
    expected = drive.coefficients((frames - start) / loop)
    for m in range(16):
        expr = drive.simple_expression(m, start, loop)
        assert "tanh" not in expr
        values = [eval(expr, {"sin": np.sin, "exp": np.exp, "frame": f}) for f in frames]
        np.testing.assert_allclose(values, expected[:, m], atol=1e-8)


def test_expressions_fit_blenders_limit_at_any_drive_and_stay_exact():
    """Blender cuts an expression at 255 characters (a cut driver is a syntax error that silently
    stops its mode): three harmonics of extreme amplitudes, phases, speeds and start frames fit,
    with room to spare, and still evaluate to the drive."""
    rng = np.random.default_rng(3)
    drive = Drive(rng.normal(0, 60, (21, 3)) * 10.0 ** rng.integers(-9, 1, (21, 3)),
                  rng.uniform(-1e4, 1e4, 5), np.repeat(np.arange(5), [5, 5, 5, 5, 1]), a_max=41.4, speed=8)
    start, loop = 12345.0, 7.0
    frames = np.arange(start, start + 3 * loop)
    expected = drive.coefficients((frames - start) / loop)
    for m in range(21):
        expr = drive.simple_expression(m, start, loop, scale=1 / 2.07)
        assert len(expr) <= MAX_EXPRESSION - 40 and "np." not in expr and "e+" not in expr.split("frame")[0]
        values = [eval(expr, {"sin": np.sin, "exp": np.exp, "frame": f}) for f in frames]
        np.testing.assert_allclose(np.multiply(values, 2.07), expected[:, m], atol=1e-5 * 41.4)


def test_phase_groups_follow_parts():
    from types import SimpleNamespace as M
    modes = [M(part="stem"), M(part="stem"), M(part="arm"), M(part="whole"), M(part="arm")]
    group, names = phase_groups(modes)
    assert names == ["stem", "arm", "whole"] and group.tolist() == [0, 0, 1, 2, 1]
    assert np.all(still_drive(modes).coefficients([0.3]) == 0)


@pytest.mark.parametrize("kwargs,match", [
    ({"amplitudes": np.ones((2, 3)), "phases": [0.0], "phase_group": [0, 1]}, "outside"),
    ({"amplitudes": np.ones(3), "phases": [0.0], "phase_group": [0]}, "n_modes, H"),
    ({"amplitudes": [[np.nan, 0, 0]], "phases": [0.0], "phase_group": [0]}, "non-finite"),
    ({"amplitudes": np.ones((1, 3)), "phases": [0.0], "phase_group": [0], "speed": 1.5}, "whole number"),
])
def test_bad_drives_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Drive(**kwargs)
