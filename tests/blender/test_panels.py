"""The sidebar and the Show Parts overlay (headless Blender cannot draw: their data is checked)."""
import numpy as np

from modal_core.blender_side.stored import StoredBasis
from modal_core.geometry.parts import PART_COLOURS
from tests.blender import harness


def test_panels_are_registered_in_the_modal_tab(bpy):
    for name in ("MKT_PT_letter", "MKT_PT_modes", "MKT_PT_drive", "MKT_PT_drive_amplitudes", "MKT_PT_prompt",
                 "MKT_PT_render"):
        panel = getattr(bpy.types, name)
        assert panel.bl_space_type == 'VIEW_3D' and panel.bl_category == "Modal"


def test_mode_list_is_grouped_by_part(bpy, extension):
    harness.text_object("K")
    bpy.ops.mkt.compute_modes()
    letter = bpy.context.active_object.modal_letter
    groups = extension.panels.sidebar._part_groups(letter)
    assert [g[0] for g in groups] == ["stem", "upper arm", "lower leg", "whole letter"]
    assert sum(len(g[2]) for g in groups) == len(letter.modes)
    assert all(m.part == "whole" for m in groups[-1][2])


def test_show_parts_overlay_follows_the_sliders(bpy, extension):
    harness.text_object("K")
    bpy.ops.mkt.compute_modes()
    obj = bpy.context.active_object
    geometry = extension.panels.overlay.parts_geometry
    assert geometry(obj) is None  # off until asked for
    obj.modal_letter.show_parts = True
    positions, colours, triangles = geometry(obj)
    stored = StoredBasis.from_record(obj.modal_letter["basis"])
    np.testing.assert_allclose(positions[:, :2], stored.transform.from_canvas(stored.vertices), atol=1e-5)
    assert triangles.max() < len(positions) and colours.shape == (len(positions), 4)
    stem_colour = [int(PART_COLOURS[0][i:i + 2], 16) / 255 for i in (1, 3, 5)]
    inside_stem = stored.weights[0] > 1 - 1e-6
    assert inside_stem.sum() > 10
    np.testing.assert_allclose(colours[inside_stem, :3], np.tile(stem_colour, (inside_stem.sum(), 1)), atol=1e-5)
    obj.data.shape_keys.key_blocks[1].value = 1.0  # stem.move_x
    moved, _, _ = geometry(obj)
    shift = stored.transform.vectors_from_canvas(stored.key_units[0] * stored.fields[:, 0].reshape(-1, 2))
    np.testing.assert_allclose(moved[:, :2] - positions[:, :2], shift, atol=1e-5)
