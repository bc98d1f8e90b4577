"""Titles: Compute Modes on a word or lines, one drive staggered through the glyphs, bake, render,
save and reload, undo; the glyphs stand exactly where Blender laid the text out."""
import json
import os
import sys
import textwrap

import numpy as np
import pytest
import shapely

from modal_core.drive.timeline import slider_values as predicted_sliders
from modal_core.geometry.outline import Outline
from modal_core.modes.basis import compute_basis
from modal_core.title import stagger_offsets
from tests import waits
from tests.blender import harness
from tests.blender.predict import (control_points, displacements, drive_from_settings, evaluated_points, key_units,
                                   slider_tolerance)
from tests.blender.test_render import _in_any_triangle, render

LIBERATION = "modal_core/fonts/liberation_serif/LiberationSerif-Regular.ttf"
LOOP = 50  # 5 glyphs at stagger 0.5: each 5 frames behind the one before
WIDTH, HEIGHT = 160, 80  # the rendered title


def title_text(bpy, body="HELLO", font=None, **settings):
    text = harness.text_object(body, font=font and harness.REPO / font)
    for name, value in settings.items():
        setattr(text.data, name, value)
    return text


def compute_title(bpy, text):
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    title = bpy.context.active_object
    assert title.type == 'EMPTY' and title.modal_title.is_title
    return title


def glyphs(extension, title):
    return extension.operators.title.glyphs_of(title)


def drawn_per_character(bpy, text):
    """Blender's own converted text, spline by spline, and which character drew each (the text's
    copy with character i in material i)."""
    data = text.data.copy()
    data.materials.clear()
    for i in range(len(data.body_format)):
        data.materials.append(None)
        data.body_format[i].material_index = i
    probe = bpy.data.objects.new("probe", data)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    curve = probe.to_curve(depsgraph)
    out = [(s.material_index, np.array([p.co[:2] for p in s.bezier_points]),
            np.array([p.handle_left[:2] for p in s.bezier_points]),
            np.array([p.handle_right[:2] for p in s.bezier_points])) for s in curve.splines]
    probe.to_curve_clear()
    bpy.data.objects.remove(probe)
    bpy.data.curves.remove(data)
    return out


def polyline(co, left, right, samples=64):
    """A closed Bézier spline read densely: every cubic at `samples` points."""
    t = np.linspace(0, 1, samples, endpoint=False)[:, None]
    pieces = []
    for i in range(len(co)):
        p0, p1, p2, p3 = co[i], right[i], left[(i + 1) % len(co)], co[(i + 1) % len(co)]
        pieces.append((1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t ** 2 * p2 + t ** 3 * p3)
    return np.concatenate([*pieces, co[:1]])  # closed


@pytest.mark.parametrize("body,font,settings", [
    ("HELLO", None, {}),
    ("HELLO", LIBERATION, {}),
    ("Modal\ntype", None, {"align_x": 'CENTER', "space_line": 1.3}),
    ("Modal\ntype", LIBERATION, {"align_x": 'CENTER', "space_character": 1.2}),
    ("Two words wrap", LIBERATION, {"space_word": 1.6}),
])
def test_one_curve_per_glyph_where_blender_laid_it_out(bpy, extension, body, font, settings):
    text = title_text(bpy, body, font, **settings)
    if body == "Two words wrap":  # a text box: Blender wraps the words onto lines
        text.data.text_boxes[0].width = 4.0
        if hasattr(text.data.body_format[1], "kerning"):
            text.data.body_format[1].kerning = 0.2
    drawn = drawn_per_character(bpy, text)
    title = compute_title(bpy, text)
    made = glyphs(extension, title)
    letters = [c for c in body if not c.isspace()]
    assert [g.modal_letter.letter for g in made] == letters
    assert [g.modal_letter.glyph_position for g in made] == list(range(len(letters)))
    assert title.name == "Text Modes" and title.modal_title.collection.name == "Text Modes"
    assert set(title.modal_title.collection.objects) == {title, *made}
    height = np.ptp(np.concatenate([d[1] for d in drawn])[:, 1]) / (body.count("\n") + 1)
    characters = [i for i, c in enumerate(body) if not c.isspace()]
    for glyph, char in zip(made, characters):
        assert glyph.parent == title and np.allclose(np.array(glyph.matrix_world), np.array(text.matrix_world))
        own = [d for d in drawn if d[0] == char]
        assert len(glyph.data.splines) == len(own)
        ink = shapely.MultiLineString([polyline(*d[1:]) for d in own])
        points = control_points(glyph.data)[:len(control_points(glyph.data)) // 3, :2]  # on-curve points
        # every rest point lies on that character's own converted curve, and every one of its
        # Bézier points is a point of the glyph's curve (subdividing keeps them)
        assert max(ink.distance(shapely.points(points))) < 1e-4 * height
        original = np.concatenate([d[1] for d in own])
        nearest = np.min(np.linalg.norm(original[:, None] - points[None], axis=2), axis=1)
        assert nearest.max() < 1e-4 * height


def test_sixty_glyphs_make_a_title(bpy, extension):
    body = "Sixty glyphs make one title:\nevery glyph gets its own modes,\nall sixty!!"
    assert len([c for c in body if not c.isspace()]) == 60
    text = title_text(bpy, body)
    title = compute_title(bpy, text)
    assert len(glyphs(extension, title)) == 60 == title.modal_title.glyph_count


def test_running_again_replaces_the_title_cleanly(bpy, extension):
    text = title_text(bpy, "HELLO")
    first = compute_title(bpy, text)
    bpy.ops.mkt.apply_title_preset(preset='wave')
    counts = {kind: len(getattr(bpy.data, kind)) for kind in ("objects", "curves", "shape_keys", "collections")}
    text.data.body = "WORLD"
    bpy.context.view_layer.objects.active = glyphs(extension, first)[2]  # again from one of its glyphs
    second = compute_title(bpy, text)
    assert second.name == "Text Modes"
    assert {kind: len(getattr(bpy.data, kind)) for kind in counts} == counts
    assert [g.modal_letter.letter for g in glyphs(extension, second)] == list("WORLD")
    text.data.body = "K"  # one letter again: a single modal curve, no title left
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    single = bpy.context.active_object
    assert single.type == 'CURVE' and single.name == "Text Modes" and single.modal_letter.title is None
    assert not [o for o in bpy.data.objects if o.modal_title.is_title] and "Text Modes" not in bpy.data.collections


def expected_sliders(glyph, frame):
    letter = glyph.modal_letter
    start = letter.start_frame + letter.offset * letter.loop_frames
    return predicted_sliders(drive_from_settings(letter), [frame], start, letter.loop_frames, key_units(glyph))[0]


def slider_values(glyph):
    blocks = glyph.data.shape_keys.key_blocks
    return np.array([blocks[m.key].value for m in glyph.modal_letter.modes])


@pytest.fixture
def waving(bpy, extension):
    """HELLO with the wave, stagger 0.5 left to right, over a 50-frame loop."""
    text = title_text(bpy, "HELLO")
    title = compute_title(bpy, text)
    title.modal_title.loop_frames = LOOP
    assert bpy.ops.mkt.apply_title_preset(preset='wave', stagger=0.5, direction='LEFT_TO_RIGHT') == {'FINISHED'}
    return title, glyphs(extension, title)


def test_a_staggered_preset_delays_each_glyph_by_its_place(bpy, waving):
    title, made = waving
    offsets = [g.modal_letter.offset for g in made]
    np.testing.assert_allclose(offsets, stagger_offsets(5, 0.5, "LEFT_TO_RIGHT"), atol=1e-7)
    for glyph in made:
        drivers = glyph.data.shape_keys.animation_data.drivers
        assert len(drivers) == len(glyph.modal_letter.modes)
        assert all(fc.driver.is_simple_expression and fc.driver.is_valid for fc in drivers)
    rest = {g.name: control_points(g.data) for g in made}
    depsgraph = bpy.context.evaluated_depsgraph_get()
    seen = {}
    for frame in (1, 6, 17, 30, 44, 51):
        bpy.context.scene.frame_set(frame)
        for glyph in made:
            np.testing.assert_allclose(slider_values(glyph), expected_sliders(glyph, frame),
                                       atol=slider_tolerance(bpy))
            seen[glyph.name, frame] = slider_values(glyph)
        # the two L of HELLO share their modes and their drive: the second plays the first 5 frames late
        if frame > 5:
            np.testing.assert_allclose(seen[made[3].name, frame], _at(bpy, made[2], frame - 5), atol=1e-6)
        moved = evaluated_points(made[1], depsgraph)
        assert np.abs(moved - rest[made[1].name]).max() > 0 or frame == 1
    bpy.context.scene.frame_set(1)
    first = [slider_values(g) for g in made]
    bpy.context.scene.frame_set(1 + LOOP)
    for glyph, values in zip(made, first):  # the title loops seamlessly, every glyph
        np.testing.assert_allclose(slider_values(glyph), values, atol=1e-6)


def _at(bpy, glyph, frame):
    current = bpy.context.scene.frame_current
    bpy.context.scene.frame_set(frame)
    values = slider_values(glyph)
    bpy.context.scene.frame_set(current)
    return values


def test_evaluated_points_equal_modal_cores_prediction_for_each_glyph(bpy, waving):
    """modal_core, from Blender's own converted text, solves the glyph (its first occurrence) as
    Compute Modes did; the curve Blender evaluates is its rest plus those modes at the sliders."""
    title, made = waving
    text = title.modal_title.source
    drawn = drawn_per_character(bpy, text)
    for glyph, char in ((made[0], 0), (made[1], 1), (made[4], 4)):  # H E O (the L repeat is a copy)
        own = [(co, left, right) for index, co, left, right in drawn if index == char]
        basis = compute_basis(Outline.from_bezier_points(own, fill_rule="evenodd"), glyph.modal_letter.letter)
        moves = displacements(basis, glyph.data)
        rest = control_points(glyph.data)
        for frame in (4, 23, 41):
            bpy.context.scene.frame_set(frame)
            alpha = key_units(glyph) * slider_values(glyph)
            np.testing.assert_allclose(evaluated_points(glyph, bpy.context.evaluated_depsgraph_get()),
                                       rest + moves @ alpha, atol=2e-5)


def test_bake_plays_what_the_drivers_played(bpy, waving):
    title, made = waving
    frames = (1, 9, 26, 50, 51, 77)
    driven = {}
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        driven[frame] = [slider_values(g) for g in made]
    assert bpy.ops.mkt.bake_title() == {'FINISHED'}
    for glyph in made:
        assert not glyph.data.shape_keys.animation_data.drivers
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        for glyph, values in zip(made, driven[frame]):
            np.testing.assert_allclose(slider_values(glyph), values, atol=2e-3)  # Bézier keys between frames
    assert bpy.ops.mkt.unbake_title() == {'FINISHED'}
    bpy.context.scene.frame_set(26)
    for glyph, values in zip(made, driven[26]):
        np.testing.assert_allclose(slider_values(glyph), values, atol=slider_tolerance(bpy))
    assert bpy.ops.mkt.remove_title_drive() == {'FINISHED'}
    assert all(np.abs(slider_values(g)).max() == 0 for g in made)


def test_editing_one_glyph_overrides_it_and_the_title_preset_says_it_overwrites(bpy, extension, waving):
    title, made = waving
    title_module = extension.operators.title
    assert not any(title_module.is_overridden(g) for g in made)
    bpy.context.view_layer.objects.active = made[1]  # selecting one glyph: its own drive, as a letter's
    assert bpy.ops.mkt.apply_preset(preset='jiggle') == {'FINISHED'}
    assert [title_module.is_overridden(g) for g in made] == [False, True, False, False, False]
    bpy.context.scene.frame_set(12)
    np.testing.assert_allclose(slider_values(made[1]), expected_sliders(made[1], 12), atol=slider_tolerance(bpy))
    assert bpy.ops.mkt.apply_title_preset(preset='sway') == {'FINISHED'}
    assert not any(title_module.is_overridden(g) for g in made)
    assert all(g.modal_letter.preset == 'sway' for g in made)


def test_the_title_preset_warns_naming_the_overridden_glyph(bpy, extension, waving, capfd):
    _, made = waving
    made[3].modal_letter.modes[0].amplitudes = (3.0, 0.0, 0.0)
    bpy.ops.mkt.apply_title_preset(preset='wave')
    assert "overwrote the edited drive of 'L'" in capfd.readouterr().out


def test_a_fresh_blender_plays_the_title_without_the_extension(bpy, extension, waving, tmp_path):
    title, made = waving
    frames = (1, 13, 38)
    expected = {}
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        expected[str(frame)] = {g.name: slider_values(g).tolist() for g in made}
    path = tmp_path / "title.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    reader = textwrap.dedent("""
        import json, sys
        import bpy
        bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
        collection = bpy.data.collections["Text Modes"]
        glyphs = sorted(o.name for o in collection.objects if o.type == 'CURVE')
        values = {}
        for frame in json.loads(sys.argv[2]):
            bpy.context.scene.frame_set(frame)
            values[frame] = {name: [kb.value for kb in bpy.data.objects[name].data.shape_keys.key_blocks[1:]]
                             for name in glyphs}
        print(json.dumps({"glyphs": glyphs, "values": values,
                          "parents": [bpy.data.objects[n].parent.name for n in glyphs]}))
    """)
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "fresh-user")}
    run = waits.run([sys.executable, "-c", reader, str(path), json.dumps(frames)], env=env, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    got = json.loads(run.stdout.strip().splitlines()[-1])
    assert got["glyphs"] == sorted(g.name for g in made) and set(got["parents"]) == {"Text Modes"}
    for frame, per_glyph in expected.items():
        for name, values in per_glyph.items():
            np.testing.assert_allclose(got["values"][frame][name], values, atol=1e-6)


def title_state(bpy):
    objects = sorted(o.name for o in bpy.data.objects)
    letters = [o for o in bpy.data.objects if o.type == 'CURVE' and o.modal_letter.is_modal]
    per_glyph = {}
    for obj in letters:
        key = obj.data.shape_keys
        anim = key.animation_data
        per_glyph[obj.name] = (len(anim.drivers) if anim else 0, bool(anim and anim.action),
                               np.round([kb.value for kb in key.key_blocks], 6).tolist(),
                               np.round([m.amplitudes[:] for m in obj.modal_letter.modes], 6).tolist(),
                               round(obj.modal_letter.offset, 6))
    return {"objects": objects, "collections": sorted(c.name for c in bpy.data.collections),
            "glyphs": per_glyph, "camera": bpy.context.scene.camera.name if bpy.context.scene.camera else None}


@pytest.mark.parametrize("step", ["compute_modes", "apply_title_preset", "bake_title", "unbake_title",
                                  "remove_title_drive", "setup_title_render"])
def test_undo_after_every_title_operator(bpy, step):
    text = title_text(bpy, "KAB")
    if step != "compute_modes":
        compute_title(bpy, text)
    setup = {"bake_title": ["apply_title_preset"], "unbake_title": ["apply_title_preset", "bake_title"],
             "remove_title_drive": ["apply_title_preset"]}.get(step, [])
    for name in setup:
        getattr(bpy.ops.mkt, name)()
    bpy.context.scene.frame_set(7)
    bpy.ops.ed.undo_push(message="before")
    before = title_state(bpy)
    assert getattr(bpy.ops.mkt, step)('EXEC_DEFAULT', True) == {'FINISHED'}
    after = title_state(bpy)
    assert after != before, "the operator changed nothing"
    bpy.ops.ed.undo()
    assert title_state(bpy) == before
    bpy.ops.ed.redo()
    assert title_state(bpy) == after


def test_cycles_renders_ink_where_each_glyph_is(bpy, extension, tmp_path):
    from bpy_extras.object_utils import world_to_camera_view
    text = title_text(bpy, "KAB")
    text.rotation_euler = (np.pi / 2, 0, 0.3)
    title = compute_title(bpy, text)
    made = glyphs(extension, title)
    settings = bpy.context.scene.render
    settings.resolution_x, settings.resolution_y = WIDTH, HEIGHT
    settings.resolution_percentage = 100
    assert bpy.ops.mkt.setup_title_render() == {'FINISHED'}
    assert bpy.ops.mkt.apply_title_preset(preset='flap', stagger=0.3) == {'FINISHED'}
    bpy.context.scene.frame_set(9)
    ink = render(bpy, tmp_path / "title.png", size=(WIDTH, HEIGHT))
    scene, depsgraph = bpy.context.scene, bpy.context.evaluated_depsgraph_get()
    centres = np.stack(np.meshgrid(np.arange(WIDTH) + 0.5, np.arange(HEIGHT) + 0.5), axis=-1).reshape(-1, 2)
    union = np.zeros((HEIGHT, WIDTH), bool)
    for glyph in made:
        evaluated = glyph.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        mesh.calc_loop_triangles()
        xy = np.array([world_to_camera_view(scene, scene.camera, glyph.matrix_world @ v.co)[:2]
                       for v in mesh.vertices]) * (WIDTH, HEIGHT)
        xy[:, 1] = HEIGHT - xy[:, 1]
        tris = xy[np.array([t.vertices[:] for t in mesh.loop_triangles])]
        evaluated.to_mesh_clear()
        expected = np.array([_in_any_triangle(p, tris) for p in centres]).reshape(HEIGHT, WIDTH)
        assert expected.sum() > 20, f"{glyph.name} is out of the picture"
        assert (ink & expected).sum() / expected.sum() > 0.8, f"no ink where {glyph.name} is"
        union |= expected
    assert (ink & union).sum() / (ink | union).sum() > 0.8  # and no ink anywhere else


def test_a_selected_title_exports_as_one_lottie_layer_per_glyph(bpy, extension, tmp_path):
    text = title_text(bpy, "KAB")
    title = compute_title(bpy, text)
    title.modal_title.loop_frames = 12
    bpy.ops.mkt.apply_title_preset(preset='wave', stagger=1.0)
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    title.select_set(True)  # the empty alone stands for its title
    target = tmp_path / "title.json"
    assert bpy.ops.mkt.export_lottie(filepath=str(target)) == {'FINISHED'}
    doc = json.loads(target.read_text())
    assert [layer["nm"] for layer in doc["layers"]] == ["K", "A", "B"]  # named by their characters (#24)
    assert doc["op"] == 12
