"""Apply Drive, presets, bake and unbake: what plays equals modal_core's drive."""
import numpy as np
import pytest

from modal_core.drive.presets import PRESETS, preset_drive
from modal_core.drive.timeline import slider_values as predicted_sliders
from modal_core.metrics.smoothness import StrokeCheck
from modal_core.modes.curve_modes import modal_curve
from tests.blender import harness
from tests.blender.predict import (FONTS, blender_outline, control_points, displacements, drive_from_settings,
                                   evaluated_points, key_units, reference_basis, slider_tolerance)

FRAMES = (1, 7, 13, 30, 48, 49, 100)


def modal_letter(bpy, font=None, body="K"):
    text = harness.text_object(body, font=font and harness.REPO / font)
    basis = reference_basis(text, bpy.context.evaluated_depsgraph_get())
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    return bpy.context.active_object, basis


def drivers(obj):
    return list(obj.data.shape_keys.animation_data.drivers)


def slider_values(obj):
    blocks = obj.data.shape_keys.key_blocks
    return np.array([blocks[m.key].value for m in obj.modal_letter.modes])


def expected_sliders(obj, frame):
    letter = obj.modal_letter
    return predicted_sliders(drive_from_settings(letter), [frame], letter.start_frame, letter.loop_frames,
                             key_units(obj))[0]


@pytest.mark.parametrize("font", sorted(FONTS))
def test_driven_curve_equals_modal_core(bpy, font):
    obj, basis = modal_letter(bpy, FONTS[font])
    letter = obj.modal_letter
    assert bpy.ops.mkt.apply_preset(preset='gait', seed=7) == {'FINISHED'}
    letter.loop_frames, letter.start_frame, letter.speed, letter.a_max = 48, 1, 1, 18.0
    assert len(drivers(obj)) == len(letter.modes)
    assert all(fc.driver.is_simple_expression and fc.driver.is_valid for fc in drivers(obj))
    assert not any("tanh" in fc.driver.expression for fc in drivers(obj))
    rest = control_points(obj.data)
    moves = displacements(basis, obj.data)
    for frame in FRAMES:
        bpy.context.scene.frame_set(frame)
        np.testing.assert_allclose(slider_values(obj), expected_sliders(obj, frame), atol=slider_tolerance(bpy))
        points = evaluated_points(obj, bpy.context.evaluated_depsgraph_get())
        np.testing.assert_allclose(points, rest + moves @ (key_units(obj) * slider_values(obj)), atol=2e-5)
    bpy.context.scene.frame_set(1)
    start = slider_values(obj)
    bpy.context.scene.frame_set(49)
    np.testing.assert_allclose(slider_values(obj), start, atol=1e-6)  # seamless


def test_every_preset_fills_the_drive_and_plays(bpy):
    obj, basis = modal_letter(bpy, body="R")
    text = obj.modal_letter.source
    curve = modal_curve(blender_outline(text, bpy.context.evaluated_depsgraph_get()), "R")
    strokes, check = curve.stroke_rates(), StrokeCheck.of_curve(curve)
    letter = obj.modal_letter
    for preset in PRESETS:
        assert bpy.ops.mkt.apply_preset(preset=preset) == {'FINISHED'}
        assert letter.preset == preset
        amplitudes = np.array([m.amplitudes[:] for m in letter.modes])
        assert np.abs(amplitudes).max() > 0
        # modal_core's preset with the letter's joints kept together and its strokes in budget and
        # within the bar as drawn, measured by modal_core on the outline Blender draws
        expected = preset_drive(preset, basis.modes, a_max=letter.a_max, joints=basis.joints(), strokes=strokes,
                                check=check)
        np.testing.assert_allclose(amplitudes, expected.amplitudes, rtol=1e-5, atol=1e-5)
        bpy.context.scene.frame_set(5)
        np.testing.assert_allclose(slider_values(obj), expected_sliders(obj, 5), atol=slider_tolerance(bpy))
        assert np.abs(slider_values(obj)).max() > 1e-3


def test_editing_the_drive_rewrites_the_drivers(bpy):
    obj, _ = modal_letter(bpy)
    letter = obj.modal_letter
    bpy.ops.mkt.apply_drive()
    bpy.context.scene.frame_set(9)
    np.testing.assert_allclose(slider_values(obj), 0.0, atol=1e-9)  # a still drive
    letter.modes[4].amplitudes = (12.0, 0.0, -3.0)
    letter.parts[1].phase = 0.8
    letter.loop_frames = 24
    bpy.context.scene.frame_set(10)
    np.testing.assert_allclose(slider_values(obj), expected_sliders(obj, 10), atol=slider_tolerance(bpy))
    assert abs(slider_values(obj)[4]) > 0.01


def test_bake_keys_the_drivers_values_and_loops(bpy, extension):
    obj, _ = modal_letter(bpy)
    letter = obj.modal_letter
    bpy.ops.mkt.apply_preset(preset='wave')
    letter.loop_frames, letter.start_frame = 48, 3
    driven = {}
    for frame in range(3, 52):
        bpy.context.scene.frame_set(frame)
        driven[frame] = slider_values(obj)
    assert bpy.ops.mkt.bake_drive() == {'FINISHED'}
    animation = obj.data.shape_keys.animation_data
    assert len(animation.drivers) == 0 and animation.action is not None
    fcurves = extension.operators.animation.action_fcurves(animation)
    assert len(fcurves) == len(letter.modes)
    for fcurve in fcurves:
        assert len(fcurve.keyframe_points) == 49
        assert [m.type for m in fcurve.modifiers] == ['CYCLES']
    blocks = obj.data.shape_keys.key_blocks
    for m, mode in enumerate(letter.modes):
        fcurve = next(fc for fc in fcurves if fc.data_path == blocks[mode.key].path_from_id("value"))
        keys = np.array([k.co[:] for k in fcurve.keyframe_points])
        np.testing.assert_array_equal(keys[:, 0], np.arange(3, 52))
        np.testing.assert_allclose(keys[:, 1], [driven[f][m] for f in range(3, 52)], atol=1e-6)
    for frame in (10, 10 + 48, 10 + 96):  # the Cycles modifier repeats the loop
        bpy.context.scene.frame_set(frame)
        np.testing.assert_allclose(slider_values(obj), driven[10], atol=1e-5)
    assert bpy.ops.mkt.unbake_drive() == {'FINISHED'}
    assert len(drivers(obj)) == len(letter.modes) and animation.action is None
    assert "Text Modes Drive" not in bpy.data.actions
    bpy.context.scene.frame_set(20)
    np.testing.assert_allclose(slider_values(obj), driven[20], atol=1e-6)


def test_remove_drive_frees_the_sliders(bpy):
    obj, _ = modal_letter(bpy)
    bpy.ops.mkt.apply_preset(preset='flap')
    assert not bpy.ops.mkt.reset_modes.poll()
    bpy.ops.mkt.bake_drive()
    assert bpy.ops.mkt.remove_drive() == {'FINISHED'}
    anim = obj.data.shape_keys.animation_data
    assert len(anim.drivers) == 0 and anim.action is None
    np.testing.assert_array_equal(slider_values(obj), 0.0)
    assert bpy.ops.mkt.reset_modes.poll()



def test_the_largest_letters_drivers_fit_blenders_limit_at_any_drive(bpy):
    """W: 4 parts, 21 modes, 3 harmonics, every amplitude and phase with as many digits as floats
    carry, a far start frame and a fast speed: every expression stays simple, valid and short."""
    obj, _ = modal_letter(bpy, body="W")
    letter = obj.modal_letter
    assert len(letter.modes) == 21
    rng = np.random.default_rng(3)
    for preset in PRESETS:
        assert bpy.ops.mkt.apply_preset(preset=preset) == {'FINISHED'}
        assert all(fc.driver.is_simple_expression and len(fc.driver.expression) <= 255 for fc in drivers(obj))
    letter.start_frame, letter.speed, letter.loop_frames = -987654, 7, 479
    for mode in letter.modes:
        mode.amplitudes = -rng.uniform(10, 60, 3) / 3.0  # 1/3: a float's every digit
    for part in letter.parts:
        part.phase = -rng.uniform(1, 3) / 7.0
    letter.whole_phase = -2.0 / 3.0
    assert bpy.ops.mkt.apply_drive() == {'FINISHED'}
    expressions = [fc.driver.expression for fc in drivers(obj)]
    assert len(expressions) == 21 and max(map(len, expressions)) <= 255 - 20  # room to spare
    assert all(fc.driver.is_simple_expression and fc.driver.is_valid for fc in drivers(obj))
    bpy.context.scene.frame_set(5)
    # ten significant digits a million frames from the start: 2e-5 of a slider, 3e-4 px
    np.testing.assert_allclose(slider_values(obj), expected_sliders(obj, 5), atol=1e-4)
