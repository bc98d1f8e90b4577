"""Held parts and real turns in Blender (issue #21, items 1 and 4): what the shape keys play."""
import json
from pathlib import Path

import numpy as np
import pytest

from modal_core.blender_side.stored import StoredBasis
from modal_core.drive.hold import held_core
from modal_core.drive.presets import PRESETS
from tests.blender import harness
from tests.blender.predict import control_points, evaluated_points
from tests.blender.test_prompt import assert_plays_the_backends_frames, modal_letter, prefs, tasks  # noqa: F401

LOOP = range(1, 49, 3)


def modal(bpy, body):
    harness.text_object(body)
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    return bpy.context.active_object


def travel(bpy, obj, frames=LOOP):
    """Each control point's farthest distance from rest over the frames (Blender units)."""
    rest = control_points(obj.data)
    farthest = np.zeros(len(rest))
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        moved = np.linalg.norm(evaluated_points(obj, bpy.context.evaluated_depsgraph_get()) - rest, axis=1)
        farthest = np.maximum(farthest, moved)
    return farthest


def stem_points(obj):
    """(held core, free) masks over `control_points` (co, left, right) with the stem held."""
    stored = StoredBasis.from_record(obj.modal_letter["basis"])
    co = control_points(obj.data)[:len(control_points(obj.data)) // 3, :2]
    weights = stored.weights_at(co)
    core = held_core(weights, stored.part_names, ["stem"])
    free = weights.argmax(axis=0) != stored.part_names.index("stem")
    return np.tile(core, 3), np.tile(free, 3)


def drivers(obj):
    return list(obj.data.shape_keys.animation_data.drivers)


@pytest.mark.parametrize("body", ["F", "T", "K"])
def test_a_held_stem_stays_still_under_every_preset(bpy, body):
    obj = modal(bpy, body)
    stem = next(p for p in obj.modal_letter.parts if p.name == "stem")
    core, free = stem_points(obj)
    assert bpy.ops.mkt.apply_preset(preset='flap') == {'FINISHED'}
    unheld = travel(bpy, obj)
    assert unheld[core].max() > 0.15 * unheld[free].max()  # the post goes along with the sign
    stem.hold = True  # refits the playing preset: the free parts hinge on the still stem
    for preset in PRESETS:
        assert bpy.ops.mkt.apply_preset(preset=preset) == {'FINISHED'}
        assert all(fc.driver.is_simple_expression and len(fc.driver.expression) <= 255 for fc in drivers(obj))
        held = travel(bpy, obj)
        assert held[core].max() <= 0.03 * held[free].max(), (body, preset)
        assert held[free].max() > 0.02  # Blender units: the free parts still move


def test_hold_toggles_refit_a_preset_and_project_a_hand_made_drive(bpy):
    obj = modal(bpy, "F")
    letter = obj.modal_letter
    stem = next(p for p in letter.parts if p.name == "stem")
    core, free = stem_points(obj)
    assert bpy.ops.mkt.apply_preset(preset='sway') == {'FINISHED'}
    stem.hold = True
    held = travel(bpy, obj)
    assert held[core].max() <= 0.03 * held[free].max()
    stem.hold = False  # the preset as designed again
    assert travel(bpy, obj)[core].max() > 0.1 * held[free].max()
    rng = np.random.default_rng(0)
    for mode in letter.modes:  # a drive of one's own: every mode, the stem's too
        mode.amplitudes = rng.normal(0.0, 6.0, 3)
    stem.hold = True
    assert [m.amplitudes[:] for m in letter.modes if m.part == "stem"][0] != (0.0, 0.0, 0.0)  # kept as set
    held = travel(bpy, obj)
    assert held[core].max() <= 0.03 * held[free].max()  # and played with the stem still


def test_real_turns_play_both_keys_and_bake_as_the_drivers_play(bpy):
    obj = modal(bpy, "K")
    letter = obj.modal_letter
    assert bpy.ops.mkt.apply_preset(preset='flap', strength=3.0) == {'FINISHED'}
    letter.real_turns = True
    blocks = obj.data.shape_keys.key_blocks
    turn_keys = [f"{m.key}.turn" for m in letter.modes if m.kind == "rotate"]
    assert all(name in blocks for name in turn_keys)
    assert len(drivers(obj)) == len(letter.modes) + len(turn_keys)
    assert all(fc.driver.is_simple_expression and fc.driver.is_valid and len(fc.driver.expression) <= 255
               for fc in drivers(obj))
    driven = {}
    for frame in (1, 9, 20, 37):
        bpy.context.scene.frame_set(frame)
        driven[frame] = evaluated_points(obj, bpy.context.evaluated_depsgraph_get())
        turn = blocks[turn_keys[1]].value
        assert 0.0 <= turn <= 1.0
    assert max(blocks[k].value for k in turn_keys) > 0.0
    assert bpy.ops.mkt.bake_drive() == {'FINISHED'}
    for frame, points in driven.items():
        bpy.context.scene.frame_set(frame)
        np.testing.assert_allclose(evaluated_points(obj, bpy.context.evaluated_depsgraph_get()), points, atol=1e-5)
    assert bpy.ops.mkt.unbake_drive() == {'FINISHED'}
    letter.real_turns = False  # linear again: the turn keys rest, undriven
    assert len(drivers(obj)) == len(letter.modes) and all(blocks[k].value == 0 for k in turn_keys)


def test_the_dot_of_j_spins_a_whole_turn_per_loop_and_a_joined_part_refuses_to(bpy):
    obj = modal(bpy, "j")
    letter = obj.modal_letter
    dot = next(p for p in letter.parts if p.name == "dot")
    letter.real_turns = True
    dot.spin = 1
    assert bpy.ops.mkt.apply_drive() == {'FINISHED'}
    stored = StoredBasis.from_record(letter["basis"])
    rest = control_points(obj.data)
    co = rest[:len(rest) // 3]
    inside = np.tile(stored.weights_at(co[:, :2])[stored.part_names.index("dot")] >= 0.99, 3)
    centre = rest[inside].mean(axis=0)
    depsgraph = bpy.context.evaluated_depsgraph_get
    bpy.context.scene.frame_set(letter.start_frame + letter.loop_frames // 2)
    half = evaluated_points(obj, depsgraph())[inside]
    size = np.ptp(rest[inside], axis=0).max()
    np.testing.assert_allclose(half - centre, -(rest[inside] - centre), atol=0.03 * size)  # half a turn
    bpy.context.scene.frame_set(letter.start_frame + letter.loop_frames)
    np.testing.assert_allclose(evaluated_points(obj, depsgraph()), rest, atol=1e-5)  # a whole turn: seamless
    stem = next(p for p in letter.parts if p.name == "stem")
    stem.spin = 1
    with pytest.raises(RuntimeError, match="'stem' is joined to another part"):
        bpy.ops.mkt.apply_drive()


def test_a_tiny_prior_job_keeps_the_held_stem_still_and_plays_as_the_backend_rendered_it(bpy, prefs, tasks):
    obj = modal_letter(bpy, "F")
    letter = obj.modal_letter
    next(p for p in letter.parts if p.name == "stem").hold = True
    letter.real_turns = True
    assert bpy.ops.mkt.animate_from_prompt(caption="a signpost in the wind", steps=3, seed=1,
                                           frozen_shape=True) == {'FINISHED'}  # blocks: background mode
    job = tasks.job_of(obj)
    assert job.status == tasks.DONE, job.message
    settings = json.loads((Path(job.job_dir) / "job.json").read_text())["settings"]
    assert settings["hold"] == ["stem"] and settings["turns"] is True
    assert_plays_the_backends_frames(bpy, obj, job.job_dir)  # turns and the projection, frame for frame
    core, free = stem_points(obj)
    moved = travel(bpy, obj, range(letter.start_frame, letter.start_frame + 16))
    assert moved[free].max() > 1e-3 and moved[core].max() <= 0.03 * moved[free].max()


def test_a_once_job_plays_in_blender_as_the_backend_rendered_it(bpy, prefs, tasks):
    obj = modal_letter(bpy, "K")
    obj.modal_letter.drive_kind = 'ONCE'
    assert bpy.ops.mkt.animate_from_prompt(caption="a letter taking a bow", steps=3, seed=2,
                                           frozen_shape=True) == {'FINISHED'}
    job = tasks.job_of(obj)
    assert job.status == tasks.DONE, job.message
    letter = obj.modal_letter
    assert (letter.drive_kind, letter.once.action, letter.once.length) == ('ONCE', 'EXIT', 15)
    assert any(abs(mode.pose) > 1e-4 for mode in letter.modes)
    assert_plays_the_backends_frames(bpy, obj, job.job_dir)  # rest at its first frame, the pose at its last
