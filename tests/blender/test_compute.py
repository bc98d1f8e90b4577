"""Compute Modes on a text object: the curve, its shape keys, its stored basis, and the sliders."""
import numpy as np
import pytest

from modal_core.blender_side.stored import StoredBasis
from modal_core.drive.timeline import slider_ranges
from modal_core.modes.curve_modes import modal_curve
from tests.blender import harness
from tests.blender.predict import (FONTS, blender_outline, control_points, displacements, evaluated_points, key_units,
                                   reference_basis)


def compute(bpy, text):
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    obj = bpy.context.active_object
    assert obj is not text and obj.type == 'CURVE'
    return obj


def rest_points(obj):
    return control_points(obj.data)


def mesh_bounds(bpy, obj):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    verts = np.array([v.co[:] for v in evaluated.to_mesh().vertices])
    evaluated.to_mesh_clear()
    return verts.min(axis=0), verts.max(axis=0)


@pytest.mark.parametrize("font", sorted(FONTS))
def test_one_shape_key_per_mode_with_readable_names(bpy, font):
    text = harness.text_object("K", font=FONTS[font] and harness.REPO / FONTS[font])
    basis = reference_basis(text, bpy.context.evaluated_depsgraph_get())
    obj = compute(bpy, text)
    blocks = obj.data.shape_keys.key_blocks
    assert len(blocks) == 1 + basis.n_modes  # the Basis key, then one per mode
    assert [kb.name for kb in blocks[1:]] == [f"K.{m.name}" for m in basis.modes]
    assert "K.upper_arm.rotate" in blocks and "K.whole.bend" in blocks
    units = key_units(obj)
    reference = modal_curve(blender_outline(text, bpy.context.evaluated_depsgraph_get()), "K")
    np.testing.assert_allclose(units, reference.key_units, rtol=1e-9)  # every slider at 1: the same reach
    limits = slider_ranges(units)
    np.testing.assert_allclose([kb.slider_max for kb in blocks[1:]], limits, rtol=1e-6)
    np.testing.assert_allclose([kb.slider_min for kb in blocks[1:]], -limits, rtol=1e-6)
    assert [m.name for m in obj.modal_letter.modes] == [m.name for m in basis.modes]
    assert [p.name for p in obj.modal_letter.parts] == basis.partition.names


@pytest.mark.parametrize("font", sorted(FONTS))
def test_sliders_move_the_evaluated_curve_by_the_mode(bpy, font):
    text = harness.text_object("K", font=FONTS[font] and harness.REPO / FONTS[font])
    basis = reference_basis(text, bpy.context.evaluated_depsgraph_get())
    obj = compute(bpy, text)
    rest = rest_points(obj)
    moves = displacements(basis, obj.data) * key_units(obj)  # per slider unit
    blocks = obj.data.shape_keys.key_blocks
    depsgraph = bpy.context.evaluated_depsgraph_get()
    np.testing.assert_allclose(evaluated_points(obj, depsgraph), rest, atol=1e-6)
    for m in (0, basis.n_modes // 2, basis.n_modes - 1):
        blocks[m + 1].value = -1.3
        depsgraph = bpy.context.evaluated_depsgraph_get()
        np.testing.assert_allclose(evaluated_points(obj, depsgraph), rest - 1.3 * moves[:, :, m], atol=2e-5)
        blocks[m + 1].value = 0.0
    blocks[2].value, blocks[5].value = 0.4, 0.7  # sliders add up
    expected = rest + 0.4 * moves[:, :, 1] + 0.7 * moves[:, :, 4]
    np.testing.assert_allclose(evaluated_points(obj, bpy.context.evaluated_depsgraph_get()), expected, atol=2e-5)


def test_the_text_is_left_as_it_was_and_its_look_is_copied(bpy):
    text = harness.text_object("K")
    text.data.extrude, text.data.bevel_depth, text.data.offset = 0.05, 0.01, 0.004
    text.data.fill_mode = 'FRONT'
    ink = bpy.data.materials.new("Ink")
    text.data.materials.append(ink)
    parent = bpy.data.objects.new("Rig", None)
    bpy.context.scene.collection.objects.link(parent)
    parent.location = (1, 2, 3)
    text.parent = parent
    text.location, text.rotation_euler, text.scale = (0.5, -1, 2), (1.2, 0, 0.3), (2, 2, 2)
    bpy.context.view_layer.update()
    before = {"body": text.data.body, "font": text.data.font, "splines": len(text.data.splines),
              "matrix": [tuple(r) for r in text.matrix_world], "type": text.type}
    text_bounds = mesh_bounds(bpy, text)

    obj = compute(bpy, text)
    after = {"body": text.data.body, "font": text.data.font, "splines": len(text.data.splines),
             "matrix": [tuple(r) for r in text.matrix_world], "type": text.type}
    assert after == before and text.data.shape_keys is None
    assert text.hide_get() and text.hide_render  # out of sight, to recompute from
    assert obj.parent == parent
    np.testing.assert_allclose(np.array(obj.matrix_world), np.array(text.matrix_world), atol=1e-6)
    for setting in ("extrude", "bevel_depth", "offset", "fill_mode", "dimensions"):
        assert getattr(obj.data, setting) == getattr(text.data, setting), setting
    assert list(obj.data.materials) == [ink]
    # Same ink in the same place: the exact subdivision changes no shape.
    for a, b in zip(mesh_bounds(bpy, obj), text_bounds):
        np.testing.assert_allclose(a, b, atol=2e-3)
    assert all(s.use_cyclic_u and s.type == 'BEZIER' for s in obj.data.splines)


def test_the_file_carries_the_basis_and_part_labels(bpy):
    text = harness.text_object("K")
    basis = reference_basis(text, bpy.context.evaluated_depsgraph_get())
    obj = compute(bpy, text)
    stored = StoredBasis.from_record(obj.modal_letter["basis"])
    np.testing.assert_allclose(stored.fields, basis.fields, atol=1e-12)
    assert stored.part_names == basis.partition.names and stored.letter == "K"
    co = rest_points(obj)[:len(stored.point_parts)]
    np.testing.assert_array_equal(stored.point_parts, basis.partition.label_points(basis.transform.to_canvas(co[:, :2])))


def test_subdivided_until_the_modes_can_bend_it(bpy):
    text = harness.text_object("K")
    obj = compute(bpy, text)
    assert len(text.data.splines) == 0  # a text's own curve data holds no splines
    original = sum(len(s.bezier_points) for s in text.evaluated_get(bpy.context.evaluated_depsgraph_get())
                   .to_curve(bpy.context.evaluated_depsgraph_get()).splines)
    assert sum(len(s.bezier_points) for s in obj.data.splines) > 10 * original
    assert obj.data.resolution_u < text.data.resolution_u  # shorter segments, fewer samples each


def test_running_again_replaces_cleanly(bpy):
    text = harness.text_object("K")
    first = compute(bpy, text)
    name = first.name
    bpy.ops.mkt.apply_preset(preset='wave')
    counts = {kind: len(getattr(bpy.data, kind)) for kind in ("objects", "curves", "shape_keys")}
    text.data.body = "X"  # recompute from the curve itself: it knows its text
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    second = bpy.context.active_object
    assert second.name == name and second.modal_letter.letter == "X"
    assert {kind: len(getattr(bpy.data, kind)) for kind in counts} == counts
    assert second.data.shape_keys.key_blocks[1].name.startswith("X.")
    assert not [o for o in bpy.data.objects if o.modal_letter.is_modal and o is not second]
