"""Undo works after every operator: each pushes one step that takes the scene back."""
import numpy as np
import pytest

from tests.blender import harness


def state(bpy):
    obj = bpy.data.objects.get("Text Modes")
    key = obj.data.shape_keys if obj else None
    anim = key.animation_data if key else None
    return {
        "objects": sorted(o.name for o in bpy.data.objects),
        "drivers": len(anim.drivers) if anim else 0,
        "action": bool(anim and anim.action),
        "values": np.round([kb.value for kb in key.key_blocks], 6).tolist() if key else [],
        "amplitudes": np.round([m.amplitudes[:] for m in obj.modal_letter.modes], 6).tolist() if obj else [],
        "camera": bpy.context.scene.camera.name if bpy.context.scene.camera else None,
        "text_hidden": bpy.data.objects["Text"].hide_render,
    }


def undoable(bpy, operator, **kwargs):
    bpy.ops.ed.undo_push(message="before")
    before = state(bpy)
    assert operator('EXEC_DEFAULT', True, **kwargs) == {'FINISHED'}  # True: push an undo step, like the UI
    after = state(bpy)
    assert after != before, "the operator changed nothing"
    bpy.ops.ed.undo()
    assert state(bpy) == before
    bpy.ops.ed.redo()
    assert state(bpy) == after


def test_compute_modes(bpy):
    harness.text_object("K")
    undoable(bpy, bpy.ops.mkt.compute_modes)


@pytest.mark.parametrize("step", ["apply_preset", "apply_drive", "bake_drive", "unbake_drive", "remove_drive",
                                  "reset_modes", "setup_render"])
def test_every_drive_operator(bpy, step):
    harness.text_object("K")
    bpy.ops.mkt.compute_modes()
    bpy.context.view_layer.objects.active = bpy.data.objects["Text Modes"]
    setup = {"apply_drive": ["apply_preset"], "bake_drive": ["apply_preset"], "unbake_drive": ["apply_preset", "bake_drive"],
             "remove_drive": ["apply_preset"], "reset_modes": [], "setup_render": []}.get(step, [])
    for name in setup:
        getattr(bpy.ops.mkt, name)()
    if step == "apply_drive":  # drivers already play; a new amplitude is what Apply Drive writes
        bpy.ops.mkt.remove_drive()
        bpy.data.objects["Text Modes"].modal_letter.modes[3].amplitudes = (9.0, 0.0, 0.0)
        bpy.context.scene.frame_set(5)
    if step == "reset_modes":
        bpy.data.objects["Text Modes"].data.shape_keys.key_blocks[2].value = 0.5
    kwargs = {"preset": "sway"} if step == "apply_preset" else {}
    undoable(bpy, getattr(bpy.ops.mkt, step), **kwargs)
