"""Save the .blend, open it in a fresh Blender process without the extension: everything is there."""
import json
import os
import sys
import textwrap

import numpy as np

from tests import waits
from tests.blender import harness

FRAMES = (1, 11, 25, 40)

READER = textwrap.dedent("""
    import json, sys
    import bpy
    import numpy as np
    from modal_core.blender_side.stored import StoredBasis
    bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
    obj = bpy.data.objects["Text Modes"]
    key = obj.data.shape_keys
    # the extension is not installed here: plain ID properties (Blender 5.0 keeps what bpy.props
    # registered apart from the custom properties `obj[...]` reads)
    stored_here = obj.bl_system_properties_get() if hasattr(obj, "bl_system_properties_get") else obj
    letter = stored_here["modal_letter"]
    stored = StoredBasis.from_record(letter["basis"])
    values = {}
    for frame in json.loads(sys.argv[2]):
        bpy.context.scene.frame_set(frame)
        values[frame] = [kb.value for kb in key.key_blocks[1:]]
    print(json.dumps({
        "addon": [a for a in bpy.context.preferences.addons.keys() if "modal" in a],
        "keys": [kb.name for kb in key.key_blocks],
        "ranges": [[kb.slider_min, kb.slider_max] for kb in key.key_blocks[1:]],
        "simple": [fc.driver.is_simple_expression for fc in key.animation_data.drivers],
        "values": values,
        "modes": [m["name"] for m in letter["modes"]],
        "amplitudes": [list(m["amplitudes"]) for m in letter["modes"]],
        "stored_modes": [m.name for m in stored.modes],
        "fields": float(np.abs(stored.fields).sum()),
        "point_parts": len(stored.point_parts),
        "text": bpy.data.objects["Text"].data.body,
        "source": letter["source"].name,
    }))
""")


def read_in_fresh_blender(path, tmp_path) -> dict:
    """What READER sees of the .blend at `path` in a fresh Blender process without the extension."""
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "fresh-user"), "PYTHONPATH": str(harness.REPO)}
    run = waits.run([sys.executable, "-c", READER, str(path), json.dumps(FRAMES)], env=env, cwd=harness.REPO,
                    text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_a_fresh_blender_reads_everything_back(bpy, tmp_path):
    harness.text_object("K")
    bpy.ops.mkt.compute_modes()
    obj = bpy.context.active_object
    bpy.ops.mkt.apply_preset(preset='jiggle')
    expected = {}
    for frame in FRAMES:
        bpy.context.scene.frame_set(frame)
        expected[str(frame)] = [kb.value for kb in obj.data.shape_keys.key_blocks[1:]]
    from modal_core.blender_side.stored import StoredBasis
    stored = StoredBasis.from_record(obj.modal_letter["basis"])
    path = tmp_path / "k.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))

    got = read_in_fresh_blender(path, tmp_path)
    assert got["addon"] == []
    assert got["keys"] == [kb.name for kb in obj.data.shape_keys.key_blocks]
    np.testing.assert_allclose(got["ranges"], [[kb.slider_min, kb.slider_max] for kb in obj.data.shape_keys.key_blocks[1:]])
    assert all(lo == -hi and 2.0 <= hi <= 10.0 for lo, hi in got["ranges"])
    assert len(got["simple"]) == len(obj.modal_letter.modes) and all(got["simple"])
    for frame in expected:  # drivers play without the extension and without Python
        np.testing.assert_allclose(got["values"][frame], expected[frame], atol=1e-7)
    assert got["modes"] == got["stored_modes"] == [m.name for m in obj.modal_letter.modes]
    np.testing.assert_allclose(got["amplitudes"], [m.amplitudes[:] for m in obj.modal_letter.modes], atol=1e-6)
    assert got["fields"] == float(np.abs(stored.fields).sum())
    assert got["point_parts"] == len(stored.point_parts) and got["text"] == "K" and got["source"] == "Text"


def test_a_directed_drive_plays_in_a_fresh_blender_without_the_extension(bpy, tmp_path):
    """A Once with its stem held and its turns real: the turn keys, the once-drive's shared variable
    and every driver come back and play alike, with no extension and no Python."""
    harness.text_object("K")
    bpy.ops.mkt.compute_modes()
    obj = bpy.context.active_object
    letter = obj.modal_letter
    assert bpy.ops.mkt.apply_preset(preset='flap', strength=2.0) == {'FINISHED'}
    next(p for p in letter.parts if p.name == "stem").hold = True
    letter.real_turns = True
    obj.data.shape_keys.key_blocks[letter.modes[5].key].value = 1.5  # the arm raised...
    assert bpy.ops.mkt.pose_from_sliders() == {'FINISHED'}  # ...and kept raised, once
    expected = {}
    for frame in FRAMES:
        bpy.context.scene.frame_set(frame)
        expected[str(frame)] = [kb.value for kb in obj.data.shape_keys.key_blocks[1:]]
    path = tmp_path / "k.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    got = read_in_fresh_blender(path, tmp_path)
    assert sum(name.endswith(".turn") for name in got["keys"]) == 3 and all(got["simple"])
    for frame in expected:
        np.testing.assert_allclose(got["values"][frame], expected[frame], atol=1e-6)
    assert max(abs(v) for v in expected[str(FRAMES[-1])]) > 0.1  # it moved
