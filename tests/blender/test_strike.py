"""Strike: Blender's driven sliders ring at each mode's own eigenvalue and die down with the damping
set; bake keys the ring-down; a title's glyphs are struck by their stagger; strokes stay in the bar."""
import re

import numpy as np
import pytest

from modal_core.blender_side.stored import StoredBasis
from modal_core.drive.keys import Keys, span_frames
from modal_core.drive.presets import WIDTH_BAR
from modal_core.drive.strike import strike
from modal_core.metrics.smoothness import StrokeCheck
from modal_core.modes.curve_modes import modal_curve
from tests.blender import harness
from tests.blender.predict import blender_outline, slider_tolerance
from tests.modal_core.test_strike import measured_ring

PITCH, DAMPING = 1.5, 0.04


def struck_letter(bpy, body="K", frames="1", pitch=PITCH, damping=DAMPING, strength=1.0):
    harness.text_object(body)
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    obj = bpy.context.active_object
    set_strike(obj, frames, pitch, damping, strength)
    assert bpy.ops.mkt.apply_drive() == {'FINISHED'}
    return obj


def set_strike(obj, frames="1", pitch=PITCH, damping=DAMPING, strength=1.0):
    letter = obj.modal_letter
    letter.drive_kind = 'STRIKE'
    letter.strike.frames, letter.strike.pitch, letter.strike.damping, letter.strike.strength = (
        frames, pitch, damping, strength)


def drivers(obj):
    return list(obj.data.shape_keys.animation_data.drivers)


def sliders(bpy, obj, frames) -> np.ndarray:
    """Every mode's slider (len(frames), n_modes) as Blender plays it at those frames."""
    blocks = obj.data.shape_keys.key_blocks
    out = []
    for frame in frames:
        bpy.context.scene.frame_set(int(frame))
        out.append([blocks[m.key].value for m in obj.modal_letter.modes])
    return np.array(out)


def stored(obj) -> StoredBasis:
    return StoredBasis.from_record(obj.modal_letter["basis"])


def expected_values(obj, strikes, strength=1.0, check=None):
    """modal_core's strike of the stored basis at 24 fps: every key's slider at the strike's frames."""
    basis = stored(obj)
    struck = strike(basis.modes, strikes, PITCH, DAMPING, 24.0, strength, check=check)
    return struck, Keys(basis.key_units).values(struck, span_frames(struck))


def test_the_driven_sliders_ring_at_each_modes_eigenvalue_and_decay_with_the_damping(bpy):
    obj = struck_letter(bpy)
    assert bpy.context.scene.render.fps == 24 and bpy.context.scene.render.fps_base == 1
    assert all(fc.driver.is_simple_expression and fc.driver.is_valid for fc in drivers(obj))
    assert len(drivers(obj)) == len(obj.modal_letter.modes)
    values = sliders(bpy, obj, np.arange(1, 161))
    lam = np.array([m.eigenvalue for m in stored(obj).modes])
    hz = PITCH * np.sqrt(lam / np.nanmin(lam))
    ringing = np.flatnonzero(np.abs(values).max(axis=0) > 0)
    assert [stored(obj).modes[m].layer for m in ringing].count("local") >= 4 and np.nanargmin(lam) in ringing
    errors = {}
    for m in ringing:
        measured, zeta = measured_ring(values[:, m], fps=24.0)
        errors[stored(obj).modes[m].name] = (measured / hz[m] - 1, zeta / DAMPING - 1)
        assert measured == pytest.approx(hz[m], rel=0.01), stored(obj).modes[m].name
        assert zeta == pytest.approx(DAMPING, rel=0.01), stored(obj).modes[m].name
    print("ring frequency and damping errors:", {k: f"{f:+.4%} {z:+.3%}" for k, (f, z) in errors.items()})
    rigid = [m for m, mode in enumerate(stored(obj).modes) if mode.layer == "rigid"]
    np.testing.assert_array_equal(values[:, rigid], 0.0)  # the rigid modes stay at rest


def test_three_strikes_drive_and_four_are_refused_saying_how_many_fit(bpy, extension):
    obj = struck_letter(bpy, frames="1, 49, 97")
    written = [fc.driver.expression for fc in drivers(obj)]
    assert max(map(len, written)) <= 255 and all(fc.driver.is_simple_expression for fc in drivers(obj))
    _, expected = expected_values(obj, (1, 49, 97))
    np.testing.assert_allclose(sliders(bpy, obj, [60, 100]), expected[[59, 99]], atol=slider_tolerance(bpy))
    obj.modal_letter.strike.frames = "1, 49, 97, 145"  # the drivers are playing: this edit cannot be played
    assert [fc.driver.expression for fc in drivers(obj)] == written
    assert "4 strikes do not fit, 3 do" in extension.operators.animation.refused(obj)
    with pytest.raises(RuntimeError, match="4 strikes do not fit, 3 do: strike at most 3 times, or Bake"):
        bpy.ops.mkt.apply_drive()
    assert [fc.driver.expression for fc in drivers(obj)] == written
    assert bpy.ops.mkt.bake_drive() == {'FINISHED'}  # keyframes take any number of strikes


@pytest.mark.parametrize("frames, pitch, damping, message", [
    ("1, two", PITCH, DAMPING, "'two' is not a whole frame number; write whole frame numbers separated by commas"),
    ("1", 7.0, DAMPING, "7 Hz cannot be seen at 24 frames per second: choose a pitch above 0 and at most 6 Hz"),
    ("", PITCH, DAMPING, "Strike frames are empty")])
def test_strike_settings_that_cannot_play_are_refused_with_what_to_do(bpy, frames, pitch, damping, message):
    harness.text_object("K")
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    obj = bpy.context.active_object
    set_strike(obj, frames, pitch, damping)
    for operator in (bpy.ops.mkt.apply_drive, bpy.ops.mkt.bake_drive, bpy.ops.mkt.setup_render):
        with pytest.raises(RuntimeError, match=re.escape(message)):
            operator()
    anim = obj.data.shape_keys.animation_data
    assert anim is None or (len(anim.drivers) == 0 and anim.action is None)


def test_bake_keys_the_whole_ring_down_as_the_drivers_play_it(bpy, extension):
    obj = struck_letter(bpy, frames="1, 30")
    struck, expected = expected_values(obj, (1, 30))
    frames = span_frames(struck)
    assert frames[0] == 1 and frames[-1] >= 30 + 100  # the slowest ring lasts 4.6 / (ζ ω) frames
    driven = sliders(bpy, obj, frames)
    np.testing.assert_allclose(driven, expected, atol=slider_tolerance(bpy))
    assert bpy.ops.mkt.bake_drive() == {'FINISHED'}
    anim = obj.data.shape_keys.animation_data
    assert len(anim.drivers) == 0
    fcurves = extension.operators.animation.action_fcurves(anim)
    assert len(fcurves) == len(obj.modal_letter.modes)
    assert all(len(fc.modifiers) == 0 and len(fc.keyframe_points) == len(frames) for fc in fcurves)  # no loop
    baked = sliders(bpy, obj, frames)
    np.testing.assert_allclose(baked, driven, atol=slider_tolerance(bpy))  # 5.0 writes tiny driven values as 0
    after = sliders(bpy, obj, [frames[-1] + 50])[0]
    np.testing.assert_allclose(after, baked[-1], atol=1e-7)  # holds its last pose, within 1 % of the ring
    assert np.abs(after).max() <= 0.02 * np.abs(driven).max()
    assert bpy.ops.mkt.setup_render() == {'FINISHED'}
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (frames[0], frames[-1])  # the render shows the ring-down


def test_the_strokes_stay_within_the_width_bar_as_blender_draws_them(bpy):
    obj = struck_letter(bpy, frames="1, 13", strength=4.0)
    text = obj.modal_letter.source
    check = StrokeCheck.of_curve(modal_curve(blender_outline(text, bpy.context.evaluated_depsgraph_get()), "K"))
    struck, _ = expected_values(obj, (1, 13), strength=4.0)
    values = sliders(bpy, obj, span_frames(struck))
    alpha = stored(obj).sliders_to_alpha(values)
    width = check.width_change(alpha)
    unchecked = check.width_change(strike(stored(obj).modes, (1, 13), PITCH, DAMPING, 24.0, 4.0).alpha(
        span_frames(struck)))
    print(f"stroke width change at strength 4: {width:.3f} (bar {WIDTH_BAR}; {unchecked:.3f} unchecked)")
    assert unchecked > WIDTH_BAR  # so the bar had work to do
    assert 0.75 * WIDTH_BAR < width <= WIDTH_BAR


def test_a_titles_strikes_follow_its_stagger(bpy, extension):
    harness.text_object("KAB")
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    title = bpy.context.active_object
    settings = title.modal_title
    settings.drive_kind, settings.stagger, settings.loop_frames = 'STRIKE', 0.5, 48
    settings.strike.frames, settings.strike.pitch, settings.strike.damping = "1", PITCH, DAMPING
    assert bpy.ops.mkt.strike_title() == {'FINISHED'}
    glyphs = extension.operators.title.glyphs_of(title)
    delays = [round(obj.modal_letter.offset * 48) for obj in glyphs]
    assert delays == [0, 8, 16]  # 3 glyphs at stagger 0.5 of 48 frames
    for obj, delay in zip(glyphs, delays):
        assert obj.modal_letter.drive_kind == 'STRIKE' and obj.modal_letter.strike.frames == "1"
        assert all(fc.driver.is_simple_expression and len(fc.driver.expression) <= 255 for fc in drivers(obj))
        struck, expected = expected_values(obj, (1 + delay,))
        frames = span_frames(struck)
        played = sliders(bpy, obj, np.arange(1, frames[-1] + 1))
        np.testing.assert_array_equal(played[:delay + 1], 0.0)  # at rest until its strike
        assert np.abs(played[delay + 1]).max() > 0.01
        assert frames[0] == 1 + delay
        # the strike modal_core plays from the glyph's own strike frame, up to the one factor by which
        # the width bar may play a glyph smaller (A's strokes thin fastest)
        factor = np.sum(played[delay:] * expected) / np.sum(expected ** 2)
        assert 0.5 < factor <= 1.0 + 1e-6
        np.testing.assert_allclose(played[delay:], factor * expected, atol=slider_tolerance(bpy))
    assert not any(extension.operators.title.is_overridden(obj) for obj in glyphs)
    assert bpy.ops.mkt.setup_title_render() == {'FINISHED'}
    last = span_frames(extension.operators.animation.motion_of(glyphs[-1]))[-1]
    assert (bpy.context.scene.frame_start, bpy.context.scene.frame_end) == (1, last)
    assert bpy.ops.mkt.bake_title() == {'FINISHED'}
    bpy.ops.mkt.apply_title_preset(preset='sway')  # back to a loop, every glyph
    assert all(obj.modal_letter.drive_kind == 'LOOP' for obj in glyphs)
