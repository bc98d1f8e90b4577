"""The Once drive in Blender: Pose from Sliders, its drivers and bake, presets and titles under it."""
import json

import numpy as np
import pytest

from modal_core.blender_side.stored import StoredBasis
from modal_core.drive.expression import MAX_EXPRESSION
from modal_core.drive.hold import held_core, hold_of
from tests.blender import harness
from tests.blender.predict import control_points, evaluated_points

LENGTH = 30
END_POSE_PX = 0.1  # canvas px: the bar for the first and last frame


def modal_letter(bpy, body="K"):
    harness.text_object(body)
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    obj = bpy.context.active_object
    obj.modal_letter.once.length = LENGTH
    return obj


def key_offsets(obj) -> np.ndarray:
    """(3n, 3, n_modes): each mode key's points minus the Basis's, at slider 1."""
    blocks = obj.data.shape_keys.key_blocks
    rest = key_points(blocks[0])
    return np.stack([key_points(blocks[m.key]) - rest for m in obj.modal_letter.modes], axis=2)


def key_points(block) -> np.ndarray:
    return np.concatenate([np.array([getattr(p, attr)[:] for p in block.data])
                           for attr in ("co", "handle_left", "handle_right")])


def px(obj) -> float:
    """Canvas px per object unit."""
    return StoredBasis.from_record(obj.modal_letter["basis"]).transform.scale


def shape_at(bpy, obj, frame) -> np.ndarray:
    bpy.context.scene.frame_set(frame)
    return evaluated_points(obj, bpy.context.evaluated_depsgraph_get())


def posed(obj, sliders) -> np.ndarray:
    return control_points(obj.data) + key_offsets(obj) @ np.asarray(sliders)


def driver_curves(obj):
    return list(obj.data.shape_keys.animation_data.drivers)


def raise_arm(obj, value=1.2):
    """The K's upper arm turned by hand, as a designer drags its slider."""
    letter = obj.modal_letter
    mode = next(m for m in letter.modes if m.part == "upper_arm" and m.kind == "rotate")
    obj.data.shape_keys.key_blocks[mode.key].value = value
    return np.array([value if m == mode else 0.0 for m in letter.modes])


def test_pose_from_sliders_raises_the_arm_and_keeps_it_raised(bpy):
    obj = modal_letter(bpy)
    letter = obj.modal_letter
    letter.start_frame = 5
    sliders = raise_arm(obj)
    assert bpy.ops.mkt.pose_from_sliders() == {'FINISHED'}
    assert letter.drive_kind == 'ONCE' and letter.once.action == 'EXIT'
    np.testing.assert_allclose([m.pose for m in letter.modes], sliders, atol=1e-7)
    drivers = driver_curves(obj)
    assert len(drivers) == len(letter.modes)
    assert all(fc.driver.is_simple_expression and fc.driver.is_valid and len(fc.driver.expression) <= MAX_EXPRESSION
               for fc in drivers)
    rest, pose = control_points(obj.data), posed(obj, sliders)
    for frame in (1, 5):  # before and on the first frame: rest
        assert np.abs(shape_at(bpy, obj, frame) - rest).max() * px(obj) < 1e-4
    middle = shape_at(bpy, obj, 5 + LENGTH // 2)
    assert 1.0 < np.abs(middle - rest).max() * px(obj) < np.abs(pose - rest).max() * px(obj)
    for frame in (5 + LENGTH, 5 + LENGTH + 100):  # the last frame and long after: the pose
        error = np.abs(shape_at(bpy, obj, frame) - pose).max() * px(obj)
        assert error < END_POSE_PX
    print(f"end-pose error {error:.2e} px")


@pytest.mark.parametrize("action, easing", [('ENTRANCE', 'LINEAR'), ('ACT', 'EASE_IN'), ('EXIT', 'EASE_OUT')])
def test_a_presets_once_starts_and_ends_on_its_poses_and_bake_keys_the_drivers(bpy, extension, action, easing):
    obj = modal_letter(bpy)
    letter = obj.modal_letter
    assert bpy.ops.mkt.apply_preset(preset='gait', seed=2) == {'FINISHED'}  # three harmonics: the motion
    sliders = raise_arm(obj, 0.8)
    letter.once.action, letter.once.easing, letter.drive_kind = action, easing, 'ONCE'
    for mode, value in zip(letter.modes, sliders):
        mode.pose = value
    first, last = letter.start_frame, letter.start_frame + LENGTH
    start, end = (sliders, 0 * sliders) if action == 'ENTRANCE' else (0 * sliders, sliders)
    frames = range(first - 2, last + 3)
    driven = {f: shape_at(bpy, obj, f) for f in frames}
    assert np.abs(driven[first] - posed(obj, start)).max() * px(obj) < END_POSE_PX
    assert np.abs(driven[last] - posed(obj, end)).max() * px(obj) < END_POSE_PX
    assert np.abs(driven[first + 9] - posed(obj, start + (end - start) * 0.3)).max() * px(obj) > 0.5  # it moves

    assert bpy.ops.mkt.bake_drive() == {'FINISHED'}
    fcurves = extension.operators.animation.action_fcurves(obj.data.shape_keys.animation_data)
    assert len(fcurves) == len(letter.modes) and not obj.data.shape_keys.animation_data.drivers
    for fcurve in fcurves:
        assert not fcurve.modifiers  # no Cycles: a Once holds its last pose
        assert [k.co[0] for k in fcurve.keyframe_points] == list(range(first, last + 1))
    # whole frames, before, on and after the action; 5.0 plays a driven slider under 1e-4 as 0
    # (`predict.slider_tolerance`), a key does not: ~1e-3 px apart there
    tolerance = 1e-3 if bpy.app.version < (5, 0, 0) else 5e-3
    for frame in frames:
        assert np.abs(shape_at(bpy, obj, frame) - driven[frame]).max() * px(obj) < tolerance
    assert not [name for name in obj.keys() if name.startswith("mkt_")]  # the shared time went with the drivers


def test_the_worst_case_drivers_fit_on_the_largest_letter_with_real_turns(bpy, extension):
    """W: 21 modes, a three-harmonic gait at speed 8, a pose in every mode, an act eased out a
    million frames in, every rotate mode a real turn: every driver simple, valid, within 255, and
    playing what modal_core says."""
    obj = modal_letter(bpy, body="W")
    letter = obj.modal_letter
    assert bpy.ops.mkt.apply_preset(preset='gait', seed=5, strength=2.0) == {'FINISHED'}
    rng = np.random.default_rng(1)
    letter.drive_kind, letter.once.action, letter.once.easing = 'ONCE', 'ACT', 'EASE_OUT'
    letter.start_frame, letter.speed, letter.once.length, letter.real_turns = 1048000, 8, 479, True
    for mode in letter.modes:
        mode.pose = -rng.uniform(0.1, 1.0) / 3.0
    assert bpy.ops.mkt.apply_drive() == {'FINISHED'}
    drivers = driver_curves(obj)
    assert len(drivers) == len(letter.modes) + sum(m.kind == "rotate" for m in letter.modes)
    assert all(fc.driver.is_simple_expression and fc.driver.is_valid for fc in drivers)
    print("longest once driver", max(len(fc.driver.expression) for fc in drivers))
    assert max(len(fc.driver.expression) for fc in drivers) <= MAX_EXPRESSION
    animation = extension.operators.animation
    keys, motion = animation.keys_of(obj), animation.motion_of(obj)
    blocks = obj.data.shape_keys.key_blocks
    names = [fc.data_path.split('"')[1] for fc in drivers]
    for frame in (1048000, 1048100, 1048479, 1048600):
        bpy.context.scene.frame_set(frame)
        expected = dict(zip([kb.name for kb in animation._played_blocks(obj, keys)], keys.values(motion, [frame])[0]))
        np.testing.assert_allclose([blocks[n].value for n in names], [expected[n] for n in names], atol=2e-4)


def test_held_parts_keep_still_in_the_pose_too(bpy, extension):
    """Every mode posed, the stem's own too: held, the stem's core moves by < 3 % of what the same
    pose moves it unheld, while the arms keep their pose."""
    obj = modal_letter(bpy)
    letter = obj.modal_letter
    assert bpy.ops.mkt.apply_preset(preset='sway') == {'FINISHED'}
    for mode in letter.modes:
        mode.pose = 0.7
    next(p for p in letter.parts if p.name == "stem").hold = True
    letter.drive_kind = 'ONCE'
    animation = extension.operators.animation
    hold = animation.hold_of_letter(obj)
    pose = np.array([m.pose for m in letter.modes]) * animation.key_units(letter)
    end = animation.motion_of(obj).end
    assert np.linalg.norm(hold.footprint @ end) < 0.03 * np.linalg.norm(hold.footprint @ pose)
    stored = StoredBasis.from_record(letter["basis"])
    rest, offsets = extension.operators.letter.mode_key_offsets(obj, stored)
    arms = held_core(stored.weights_at(rest[0]), stored.part_names, ["upper_arm", "lower_leg"])
    arms = hold_of(offsets.reshape(-1, 2, offsets.shape[-1]), np.tile(arms, 3))  # their cores, as a hold reads them
    kept = np.linalg.norm(arms.footprint @ end) / np.linalg.norm(arms.footprint @ pose)
    print(f"held core {np.linalg.norm(hold.footprint @ end) / np.linalg.norm(hold.footprint @ pose):.4f}, "
          f"free cores keep {kept:.3f}")
    assert kept > 0.8


def test_a_title_staggers_its_once_through_its_glyphs(bpy, extension):
    harness.text_object("KAB")
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    title = bpy.context.active_object
    settings = title.modal_title
    settings.drive_kind, settings.once.action, settings.once.length = 'ONCE', 'ENTRANCE', LENGTH
    settings.start_frame = 1
    animation = extension.operators.animation
    glyphs = extension.operators.title.glyphs_of(title)
    for glyph in glyphs:  # each glyph enters from a pose of its own
        for mode in glyph.modal_letter.modes:
            mode.pose = 0.5 if mode.kind == "rotate" else 0.0
    assert bpy.ops.mkt.apply_title_preset(preset='wave', stagger=1.0) == {'FINISHED'}
    starts = [animation.once_start(g.modal_letter) for g in glyphs]
    assert starts == [1, 1 + LENGTH // 3, 1 + round(2 * LENGTH / 3)]
    for glyph, start in zip(glyphs, starts):
        assert glyph.modal_letter.drive_kind == 'ONCE' and glyph.modal_letter.once.action == 'ENTRANCE'
        sliders = np.array([m.pose for m in glyph.modal_letter.modes])
        assert np.abs(shape_at(bpy, glyph, start) - posed(glyph, sliders)).max() * px(glyph) < END_POSE_PX
        assert np.abs(shape_at(bpy, glyph, start + LENGTH) - control_points(glyph.data)).max() * px(glyph) < END_POSE_PX
        assert all(fc.driver.is_simple_expression for fc in driver_curves(glyph))
    # the last glyph still holds its pose while the first has landed
    later = shape_at(bpy, glyphs[2], 1 + LENGTH // 2)
    assert np.abs(later - posed(glyphs[2], [m.pose for m in glyphs[2].modal_letter.modes])).max() * px(glyphs[2]) < 1e-3


def test_a_once_exports_non_looping_and_rlottie_plays_it_to_its_last_pose(bpy, extension, tmp_path):
    """Lottie `op` is the action's length, its last key the end pose; the SVG plays once and
    freezes there."""
    from tests.players.players import ink_of, iou, reference_ink, rlottie_frames
    obj = modal_letter(bpy)
    assert bpy.ops.mkt.apply_preset(preset='wave') == {'FINISHED'}
    raise_arm(obj)
    assert bpy.ops.mkt.pose_from_sliders() == {'FINISHED'}
    obj.select_set(True)
    lottie, svg = tmp_path / "once.json", tmp_path / "once.svg"
    assert bpy.ops.mkt.export_lottie(filepath=str(lottie), size=300) == {'FINISHED'}
    assert bpy.ops.mkt.export_svg(filepath=str(svg), size=300) == {'FINISHED'}
    doc = json.loads(lottie.read_text())
    assert (doc["ip"], doc["op"]) == (0, LENGTH) and doc["layers"][0]["op"] == LENGTH
    keys = doc["layers"][0]["shapes"][0]["it"][0]["ks"]["k"]
    assert keys[-1]["t"] == LENGTH and "o" not in keys[-1]
    text = svg.read_text()
    assert 'repeatCount="1" fill="freeze"' in text and "indefinite" not in text
    loop, _ = extension.operators.export.letters_loop(bpy.context, [obj], size=300)
    assert not loop.loops and loop.n_frames == LENGTH + 1
    frames = [0, LENGTH // 2, LENGTH]
    scores = [iou(ink_of(p), reference_ink(loop, f)) for f, p in zip(frames, rlottie_frames(lottie, frames))]
    assert min(scores) >= 0.98, scores
