"""A modal curve damaged by hand (a shape key deleted, renamed or moved, points edited, the basis
record changed): every operator says what is wrong and "press Compute Modes again", the scene stays
exactly as it was, frame changes neither crash nor raise, and Compute Modes repairs it.

Each damage runs in a fresh Blender process (a segfault is a failed test, not a dead test run); in
it every operator starts from the same saved .blend, reloaded, so one operator's refusal cannot hide
another's.
"""
import json
import os
import re
import sys
import textwrap

import pytest

from tests import waits
from tests.blender import harness

CHILD = textwrap.dedent('''
    import json, sys
    from tests.blender import harness
    ext = harness.start(sys.argv[2])
    import bpy

    def snapshot(obj):
        """What any operator could write: the keys, their points and values, the drive (drivers,
        keyframes, settings, record) and what Set Up Render touches."""
        key = obj.data.shape_keys
        anim = key.animation_data if key else None
        fcurves = ext.operators.animation.action_fcurves(anim)
        scene = bpy.context.scene
        letter = obj.modal_letter
        return repr({
            "keys": [(kb.name, kb.value, kb.slider_min, kb.slider_max,
                      [p.co[:] + p.handle_left[:] + p.handle_right[:] for p in kb.data])
                     for kb in (key.key_blocks if key else [])],
            "drivers": [(fc.data_path, fc.driver.expression) for fc in anim.drivers] if anim else [],
            "keyframes": [(fc.data_path, len(fc.keyframe_points)) for fc in fcurves] if fcurves else [],
            "letter": {name: getattr(letter, name) for name in ("preset", "seed", "strength", "loop_frames",
                                                               "start_frame", "speed", "a_max", "whole_phase")},
            "amplitudes": [m.amplitudes[:] for m in letter.modes], "phases": [p.phase for p in letter.parts],
            "record": {k: list(v) if hasattr(v, "__len__") and not isinstance(v, str) else v
                       for k, v in letter["basis"].items()},
            "prompt": [letter.prompt.caption, letter.prompt.job_dir],
            "data": {kind: sorted(i.name for i in getattr(bpy.data, kind))
                     for kind in ("objects", "actions", "materials", "cameras", "lights", "worlds")},
            "scene": (scene.camera and scene.camera.name, scene.frame_start, scene.frame_end,
                      scene.world and scene.world.name, scene.view_settings.view_transform),
            "splines": [len(s.bezier_points) for s in obj.data.splines],
        })

    def select_key(obj, name):
        obj.active_shape_key_index = obj.data.shape_keys.key_blocks.find(name)

    def edit_points(obj, edit):
        bpy.ops.object.mode_set(mode='EDIT')
        edit(obj)
        bpy.ops.object.mode_set(mode='OBJECT')

    def delete_a_point(obj):
        bpy.ops.curve.select_all(action='DESELECT')
        obj.data.splines[0].bezier_points[0].select_control_point = True
        bpy.ops.curve.delete(type='VERT')

    record = lambda obj: obj.modal_letter["basis"]
    DAMAGES = {
        "key deleted by script": lambda obj: obj.shape_key_remove(obj.data.shape_keys.key_blocks["K.stem.rotate"]),
        "key deleted in the panel": lambda obj: (select_key(obj, "K.stem.rotate"), bpy.ops.object.shape_key_remove()),
        "key renamed": lambda obj: setattr(obj.data.shape_keys.key_blocks["K.stem.rotate"], "name", "K.stem.turn"),
        "key moved": lambda obj: (select_key(obj, "K.stem.rotate"), bpy.ops.object.shape_key_move(type='DOWN')),
        "basis point moved": lambda obj: setattr(obj.data.shape_keys.reference_key.data[0].co, "x",
                                                 obj.data.shape_keys.reference_key.data[0].co.x + 0.05),
        "point deleted": lambda obj: (select_key(obj, "Basis"), edit_points(obj, delete_a_point)),
        "record field deleted": lambda obj: record(obj).pop("fields"),
        "record key units cut": lambda obj: record(obj).__setitem__("key_units", list(record(obj)["key_units"])[:-1]),
        "record modes renamed": lambda obj: record(obj).__setitem__(
            "mode_names", ["x" + n for n in record(obj)["mode_names"]]),
    }
    # What each operator needs to pass its poll on an undamaged curve (saved with the wave preset playing).
    SETUP = {"reset_modes": ["remove_drive"], "unbake_drive": ["bake_drive"]}
    OPERATORS = {"apply_preset": {"preset": "sway"}, "apply_drive": {}, "remove_drive": {}, "bake_drive": {},
                 "unbake_drive": {}, "reset_modes": {}, "setup_render": {},
                 "animate_from_prompt": {"caption": "a kick"}, "apply_prompt_result": {}}

    damage, path = sys.argv[1], sys.argv[3]
    harness.text_object("K")
    bpy.ops.mkt.compute_modes()
    obj = bpy.context.active_object
    bpy.ops.mkt.apply_preset(preset='wave')
    obj.modal_letter.prompt.job_dir = path + ".job"  # Apply Result's poll wants one; it is read after the check
    bpy.ops.wm.save_as_mainfile(filepath=path)
    results = {}
    for op, kwargs in OPERATORS.items():
        bpy.ops.wm.open_mainfile(filepath=path)
        obj = bpy.data.objects["Text Modes"]
        bpy.context.view_layer.objects.active = obj
        for name in SETUP.get(op, []):
            getattr(bpy.ops.mkt, name)()
        DAMAGES[damage](obj)
        before = snapshot(obj)
        try:
            outcome = getattr(bpy.ops.mkt, op)(**kwargs)
        except RuntimeError as exc:
            outcome = str(exc)
        unchanged = snapshot(obj) == before
        obj.modal_letter.loop_frames = 30  # a drive edit rewrites the drivers: not on a damaged curve
        for frame in range(1, 50, 3):
            bpy.context.scene.frame_set(frame)
        results[op] = {"outcome": str(outcome), "unchanged": unchanged}
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    results["compute_modes_again"] = {"outcome": str(bpy.ops.mkt.apply_preset(preset='wave'))}
    print("RESULTS " + json.dumps(results))
''')

MESSAGES = {
    "key deleted by script": r"shape key 'K.stem.rotate' is missing \(deleted or renamed by hand\?\)",
    "key deleted in the panel": r"shape key 'K.stem.rotate' is missing \(deleted or renamed by hand\?\)",
    "key renamed": r"shape key 'K.stem.rotate' is missing \(deleted or renamed by hand\?\)",
    "key moved": r"shape key 'K.upper_arm.move_x' is where 'K.stem.rotate' belongs \(moved by hand\?\)",
    "basis point moved": r"its Basis shape was edited \(points moved by up to [\d.]+ px\)",
    "point deleted": r"its points were edited",
    "record field deleted": r"its stored basis is damaged \(KeyError",
    "record key units cut": r"its stored basis has unusable key units",
    "record modes renamed": r"its stored basis lists other modes than its sliders",
}
OPERATORS = ("apply_preset", "apply_drive", "remove_drive", "bake_drive", "unbake_drive", "reset_modes",
             "setup_render", "animate_from_prompt", "apply_prompt_result")


def run_fresh(*args, script=CHILD):
    env = {**os.environ, "PYTHONPATH": str(harness.REPO)}
    return waits.run([sys.executable, "-c", script, *args], env=env, cwd=harness.REPO, text=True)


@pytest.mark.parametrize("damage", list(MESSAGES))
def test_every_operator_refuses_a_damaged_curve(extension, tmp_path, damage):
    run = run_fresh(damage, str(tmp_path / "user"), str(tmp_path / "letter.blend"))
    assert run.returncode == 0, f"exit {run.returncode}: {run.stderr[-3000:]}"
    assert "Traceback" not in run.stderr, run.stderr[-3000:]  # no operator, poll or drive update raised
    results = json.loads(run.stdout.split("RESULTS ", 1)[1])
    for op in OPERATORS:
        outcome = results[op]["outcome"]
        assert results[op]["unchanged"], f"{op} changed the scene"
        assert outcome.startswith("Error: 'Text Modes': "), f"{op}: {outcome}"
        assert outcome.rstrip().endswith("; press Compute Modes again"), f"{op}: {outcome}"
        assert re.search(MESSAGES[damage], outcome), f"{op}: {outcome}"
    assert results["compute_modes_again"]["outcome"] == "{'FINISHED'}"


CRASH = textwrap.dedent('''
    import sys
    from tests.blender import harness
    harness.start(sys.argv[1])
    import bpy
    for run in range(6):
        bpy.ops.wm.read_homefile(use_empty=True)
        harness.text_object("K")
        bpy.ops.mkt.compute_modes()
        obj = bpy.context.active_object
        bpy.ops.mkt.apply_preset(preset='wave')
        obj.shape_key_remove(obj.data.shape_keys.key_blocks["K.stem.rotate"])
        try:
            bpy.ops.mkt.apply_preset(preset='sway')
        except RuntimeError as exc:
            print("refused:", str(exc).strip())
        for frame in range(1, 49):
            bpy.context.scene.frame_set(frame)
        print("survived", run, flush=True)
''')


def test_a_key_deleted_by_script_then_a_preset_and_frame_changes_six_times(extension, tmp_path):
    """The issue's reproduction: bpy's `Object.shape_key_remove` left Blender evaluating the removed
    key's driver, and it segfaulted within a few runs."""
    run = run_fresh(str(tmp_path / "user"), script=CRASH)
    assert run.returncode == 0, f"exit {run.returncode}: {run.stderr[-3000:]}"
    assert [line for line in run.stdout.splitlines() if line.startswith("survived")] == \
        [f"survived {i}" for i in range(6)]
    refusals = [line for line in run.stdout.splitlines() if line.startswith("refused:")]
    assert len(refusals) == 6 and all("shape key 'K.stem.rotate' is missing" in line for line in refusals)
    assert "unreachable" not in run.stderr  # Blender's own report of a driver it could not find
