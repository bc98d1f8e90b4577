"""Copy Drive / Paste Drive and the drive library: K's flap pasted on R, X and Y in three faces
moves each part that K has too and nothing else (named in the report); a saved drive round-trips
through its JSON file and a fresh Blender process."""
import json
import os
import sys
import textwrap

import numpy as np
import pytest

from modal_core.drive.record import loads
from tests import waits
from tests.blender import harness
from tests.blender.test_drive import modal_letter, slider_values

FACES = {"builtin": None, "liberation_serif": "modal_core/fonts/liberation_serif/LiberationSerif-Regular.ttf",
         "dejavu_sans": "modal_core/fonts/dejavu_sans/DejaVuSans.ttf"}


def _flapping_k(bpy):
    k, _ = modal_letter(bpy, body="K")
    assert bpy.ops.mkt.apply_preset(preset='flap') == {'FINISHED'}
    return k


def _moves(bpy, obj, modes):
    """The largest |slider| each of `modes` (by name) reaches over a loop."""
    reach = np.zeros(len(modes))
    index = {m.name: i for i, m in enumerate(obj.modal_letter.modes)}
    for frame in range(1, obj.modal_letter.loop_frames + 1, 3):
        bpy.context.scene.frame_set(frame)
        values = slider_values(obj)
        reach = np.maximum(reach, [abs(values[index[name]]) for name in modes])
    return reach


@pytest.mark.parametrize("face", sorted(FACES))
def test_ks_flap_pasted_on_r_x_and_y_moves_each_matching_part(bpy, extension, face, capfd):
    k = _flapping_k(bpy)
    copied = {m.name: list(m.amplitudes) for m in k.modal_letter.modes}
    bpy.context.view_layer.objects.active = k
    assert bpy.ops.mkt.copy_drive() == {'FINISHED'}
    for body in "RXY":
        target, _ = modal_letter(bpy, FACES[face], body)
        assert bpy.ops.mkt.paste_drive() == {'FINISHED'}
        report = capfd.readouterr().out
        modes = target.modal_letter.modes
        # each mode took K's mode of its kind on the part it maps to (by name, else the nearest), or rests
        took = {}
        for mode in modes:
            kind = mode.name.partition(".")[2]
            sources = [name for name, a in copied.items() if name.endswith("." + kind)
                       and np.allclose(a, mode.amplitudes, atol=1e-6)]
            assert sources or np.abs(mode.amplitudes).max() == 0, f"{body}'s {mode.name} took no mode of K"
            took[mode.name] = sources
        for name in copied:  # a part K and the letter share by name takes K's modes exactly
            if name in took:
                assert name in took[name] or np.abs(copied[name]).max() == 0
        moving = [m.name for m in modes if np.abs(m.amplitudes).max() > 0]
        assert moving, f"nothing of {body} ({face}) took K's flap: {report}"
        assert all(_moves(bpy, target, moving) > 0), f"a matching part of {body} ({face}) stays still"
        resting = [m.name for m in modes if m.name not in moving]
        assert np.all(_moves(bpy, target, resting) == 0)
        unmatched = report.partition("nothing for ")[2].partition(" (at rest)")[0].split(", ")
        assert all(name in resting for name in unmatched if name), report
        assert all(fc.driver.is_simple_expression for fc in target.data.shape_keys.animation_data.drivers)
        parts = {m.part for m in modes if m.name in moving}
        assert len(parts) >= 2, f"K's flap moves only {parts} of {body} ({face}): {report}"


def test_paste_onto_a_title_glyph_overrides_only_it(bpy, extension):
    from tests.blender.test_title import compute_title, glyphs, title_text
    k = _flapping_k(bpy)
    bpy.context.view_layer.objects.active = k
    assert bpy.ops.mkt.copy_drive() == {'FINISHED'}
    title = compute_title(bpy, title_text(bpy, "KAY"))
    assert bpy.ops.mkt.apply_title_preset(preset='wave') == {'FINISHED'}
    made = glyphs(extension, title)
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    made[2].select_set(True)
    bpy.context.view_layer.objects.active = made[2]
    assert bpy.ops.mkt.paste_drive() == {'FINISHED'}
    is_overridden = extension.operators.title.is_overridden
    assert [is_overridden(g) for g in made] == [False, False, True]


LIBRARY_READER = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    from tests.blender import harness
    extension = harness.start(sys.argv[2])
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True)
    harness.text_object("R")
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    r = bpy.context.active_object
    assert bpy.ops.mkt.apply_saved_drive(name=sys.argv[3]) == {'FINISHED'}
    print(json.dumps({m.name: list(m.amplitudes) for m in r.modal_letter.modes}))
""")


def test_the_library_round_trips_a_drive_through_its_file_and_a_fresh_blender(bpy, extension, tmp_path):
    k = _flapping_k(bpy)
    bpy.context.view_layer.objects.active = k
    assert bpy.ops.mkt.save_drive(name="K flap", overwrite=True) == {'FINISHED'}
    path = extension.operators.drive_transfer.library() / "K flap.json"
    record = loads(path.read_text())
    assert record["modes"] == {m.name: {"amplitudes": pytest.approx(list(m.amplitudes)), "pose": m.pose}
                               for m in k.modal_letter.modes}
    with pytest.raises(RuntimeError, match="saved already"):
        bpy.ops.mkt.save_drive(name="K flap")
    with pytest.raises(RuntimeError, match="cannot name a drive"):
        bpy.ops.mkt.save_drive(name="../outside")
    # a fresh Blender, with the same user folder (where the library is), applies it to an R
    user = os.environ["BLENDER_USER_RESOURCES"]
    run = waits.run([sys.executable, "-c", LIBRARY_READER, str(harness.REPO), user, "K flap"], text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    pasted = json.loads(run.stdout.strip().splitlines()[-1])
    saved = {name: mode["amplitudes"] for name, mode in record["modes"].items()}
    for name, amplitudes in pasted.items():  # R's stem takes K's stem; its bowl and leg K's arm and leg
        kind = name.partition(".")[2]
        assert np.abs(amplitudes).max() == 0 or any(
            n.endswith("." + kind) and np.allclose(a, amplitudes, atol=1e-6) for n, a in saved.items()), name
    np.testing.assert_allclose(pasted["stem.rotate"], saved["stem.rotate"], atol=1e-6)
    assert sum(np.abs(a).max() > 0 for a in pasted.values()) >= 3


def test_a_damaged_library_file_is_refused_with_the_letter_as_it_was(bpy, extension):
    r, _ = modal_letter(bpy, body="R")
    before = [list(m.amplitudes) for m in r.modal_letter.modes]
    path = extension.operators.drive_transfer.library() / "broken.json"
    path.write_text('{"format": "modal-kinetic-typography drive", "version": 1, '
                    '"modes": {"stem.flex1": {"amplitudes": [NaN, 0, 0]}}}')
    with pytest.raises(RuntimeError, match="finite"):
        bpy.ops.mkt.apply_saved_drive(name="broken")
    assert [list(m.amplitudes) for m in r.modal_letter.modes] == before
    path.unlink()
