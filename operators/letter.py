"""From a text object to modal curve objects: the outline of each glyph Blender draws, its
checks, the curve with one shape key per mode, and the stored basis.

Text objects cannot hold shape keys, so the modes go on a new curve object that copies the
text's curve settings (fill, extrude, bevel, offset, resolution…), materials and transform. The
outline is the one Blender itself draws (`to_curve`), so every font works, the built-in one too,
and a title's glyphs stand where Blender laid them out.
"""
import os
from contextlib import contextmanager

import bpy
import numpy as np

from ..modal_core.blender_side.curve_check import CurveState, basis_problem, curve_record
from ..modal_core.blender_side.stored import StoredBasis
from ..modal_core.drive.timeline import slider_ranges
from ..modal_core.errors import TitleError
from ..modal_core.geometry.outline import Outline
from ..modal_core.metrics.smoothness import StrokeCheck
from ..modal_core.modes.curve_modes import ModalCurve
from ..modal_core.title import GlyphCluster, glyph_clusters, splines_by_cluster
from ..modal_core.title.solving import GlyphSource

# A Unicode noncharacter: no font maps it, so Blender draws what the font draws for a missing glyph.
NONCHARACTER = "\uffff"
BASIS_KEY = "Basis"
BLENDER_FILL_RULE = "evenodd"  # what Blender's own 2D fill does with nested contours
BEZIER_ATTRIBUTES = ("co", "handle_left", "handle_right")  # the order of every per-point array here
OUTDATED = ("'{name}' was computed by an older version of this extension (its sliders meant other sizes): "
            "press Compute Modes again")


class LetterError(Exception):
    """The text cannot become a modal letter; the message says why and what to do."""


def _spline_arrays(curve):
    """Per Bézier spline: co, handle_left, handle_right, each (n, 3)."""
    out = []
    for spline in curve.splines:
        arrays = []
        for attr in BEZIER_ATTRIBUTES:
            flat = np.empty(3 * len(spline.bezier_points))
            spline.bezier_points.foreach_get(attr, flat)
            arrays.append(flat.reshape(-1, 3))
        out.append(arrays)
    return out


def _splines_of(obj, depsgraph):
    """(co, handle_left, handle_right) as (n, 2) arrays per spline of what Blender draws for `obj`,
    and each spline's material index."""
    evaluated = obj.evaluated_get(depsgraph)  # the object itself when it is in no scene (the probe)
    curve = evaluated.to_curve(depsgraph)
    # a one-point spline is a font's empty contour (DejaVu's combining acute has one): it draws nothing
    drawn = [(tuple(a[:, :2] for a in arrays), spline.material_index)
             for arrays, spline in zip(_spline_arrays(curve), curve.splines) if len(spline.bezier_points) > 1]
    splines, materials = [s for s, _ in drawn], [m for _, m in drawn]
    evaluated.to_curve_clear()
    return splines, materials


def _font_problem(text) -> str | None:
    font = text.data.font
    if font is not None and font.filepath != "<builtin>" and font.packed_file is None \
            and not os.path.isfile(bpy.path.abspath(font.filepath, library=font.library)):
        return (f"The font file of {font.name!r} is missing ({font.filepath}); Blender draws a placeholder "
                "instead. Find it again (Font properties > the folder icon) or pack it")
    if text.data.follow_curve is not None:
        return (f"'{text.name}' follows the curve '{text.data.follow_curve.name}' (Text on Curve), which bends its "
                "glyphs along the path; the modes are solved on upright glyphs. Clear Font > Transform > Text on "
                "Curve, then press Compute Modes")
    return None


def text_glyphs(text, depsgraph) -> list[tuple[GlyphCluster, GlyphSource]]:
    """Each glyph of the text, what Blender draws for it where it lays it out (text boxes,
    alignment, kerning and spacing kept; the outline in the text object's local space, and its
    fill's faces), checked for ink and for glyphs the font lacks. One glyph is a single letter,
    more a title. Reading the fill rule where contours overlap is left to solving
    (`solving.read_outline`), which runs outside the interface."""
    problem = _font_problem(text)
    if problem:
        raise LetterError(problem)
    body = text.data.body
    if body.strip() == "":
        raise LetterError("The text is empty: type a letter or a word into the text object (Tab, type, Tab)"
                          if body == "" else "The text holds only spaces: type a letter or a word into it")
    try:
        clusters = glyph_clusters(body)
    except TitleError as exc:
        raise LetterError(str(exc)) from None
    # which character drew each spline and each face: the probe gives character i material i
    with _probe(text, per_character=True) as probe:
        splines, characters = _splines_of(probe, depsgraph)
    with _probe(text, per_character=True, extrude=0.0, bevel_depth=0.0, offset=0.0, fill_mode='BOTH') as probe:
        ink = _drawn_ink(probe)
    with _probe(text, body=NONCHARACTER) as probe:
        placeholder = _splines_of(probe, depsgraph)[0]
    single = len(clusters) == 1
    glyphs = []
    for cluster, owned in zip(clusters, splines_by_cluster(clusters, characters)):
        where = repr(cluster.letter) if single else cluster.where()
        if not owned:
            if single:
                raise LetterError(f"{where} draws no ink in this font: pick a letter with a visible shape")
            continue  # a zero-width or invisible character: nothing to move
        own = [splines[s] for s in owned]
        if _is_placeholder(own, placeholder):
            raise LetterError(f"The font {text.data.font.name!r} has no glyph for {where} "
                              f"(U+{ord(cluster.letter[0]):04X}); Blender shows its placeholder instead. "
                              "Choose another font or replace that character")
        outline = Outline.from_bezier_points(
            own, fill_rule=BLENDER_FILL_RULE,
            source={"font": text.data.font.filepath, "char": cluster.letter})
        glyphs.append((cluster, GlyphSource(cluster.letter, where, outline,
                                            [faces for i in cluster.indices for faces in ink.get(i, [])])))
    if not glyphs:
        raise LetterError("No character of the text draws ink in this font: type letters with a visible shape")
    return glyphs


@contextmanager
def _probe(text, per_character: bool = False, **settings):
    """A throw-away object, in no scene, of a copy of the text's data with `settings` changed;
    `per_character`: character i drawn with material i, so each spline and face says whose it is."""
    data = text.data.copy()
    for name, value in settings.items():
        setattr(data, name, value)
    if per_character:
        data.materials.clear()
        for _ in range(len(data.body_format)):
            data.materials.append(None)
        for i, character in enumerate(data.body_format):
            character.material_index = i
    probe = bpy.data.objects.new("modal probe", data)
    try:
        yield probe
    finally:
        bpy.data.objects.remove(probe)
        bpy.data.curves.remove(data)


def _drawn_ink(probe) -> dict:
    """The faces Blender's own fill draws for each character (by material index) of a flat probe:
    per character, the corners of its faces, (F, k, 2) per face size k (the fill: mostly triangles)."""
    mesh = probe.to_mesh()
    corners = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", corners)
    corners = corners.reshape(-1, 3)[:, :2]
    loop_vertices = np.empty(len(mesh.loops), np.int64)
    mesh.loops.foreach_get("vertex_index", loop_vertices)
    starts, sizes, materials = (np.empty(len(mesh.polygons), np.int64) for _ in range(3))
    mesh.polygons.foreach_get("loop_start", starts)
    mesh.polygons.foreach_get("loop_total", sizes)
    mesh.polygons.foreach_get("material_index", materials)
    probe.to_mesh_clear()
    faces: dict[int, list] = {}
    for size in np.unique(sizes[sizes >= 3]):
        chosen = np.flatnonzero(sizes == size)
        polygons = corners[loop_vertices[starts[chosen, None] + np.arange(size)]]
        for character in np.unique(materials[chosen]):
            faces.setdefault(int(character), []).append(polygons[materials[chosen] == character])
    return faces


def _is_placeholder(splines, placeholder) -> bool:
    """Blender draws a placeholder for a glyph the font lacks (a box, or a box with the code in it);
    the same placeholder's frame, wherever it stands, appears for a noncharacter, which no font has."""
    return any(a[0].shape == b[0].shape and np.allclose(a[0] - a[0][0], b[0] - b[0][0], atol=1e-6)
               for a in splines for b in placeholder)


def _curve_settings():
    """Every writable Curve setting that a text shares with a curve (ID bookkeeping aside)."""
    id_props = {p.identifier for p in bpy.types.ID.bl_rna.properties}
    return [p.identifier for p in bpy.types.Curve.bl_rna.properties
            if not p.is_readonly and p.identifier not in id_props and not p.identifier.startswith("texspace_")]


def _new_curve(text, name: str, outline: Outline, overrides: dict):
    curve = bpy.data.curves.new(name, 'CURVE')
    for setting in _curve_settings():
        setattr(curve, setting, overrides.get(setting, getattr(text.data, setting)))
    for material in text.data.materials:
        curve.materials.append(material)
    for co, left, right in outline.to_bezier_points():
        spline = curve.splines.new('BEZIER')
        spline.bezier_points.add(len(co) - 1)
        spline.use_cyclic_u = True
        for attr, xy in zip(BEZIER_ATTRIBUTES, (co, left, right)):
            spline.bezier_points.foreach_set(attr, np.column_stack([xy, np.zeros(len(xy))]).ravel())
        for point in spline.bezier_points:
            # Shape keys move handles on their own; Blender must not recompute them.
            point.handle_left_type = point.handle_right_type = 'FREE'
    return curve


def is_modal_curve(obj) -> bool:
    return obj is not None and obj.type == 'CURVE' and obj.modal_letter.is_modal


def uneditable(obj):
    """Why the object or its data cannot keep an edit (linked from a library, or an override)."""
    if obj.override_library is not None:
        return f"'{obj.name}' is a library override; make it local first (Object > Library Override)"
    for block in (obj, obj.data):
        if block is not None and block.library is not None:
            return (f"'{block.name}' is linked from {block.library.filepath}; make it local first "
                    "(Object > Relations > Make Local)")
    return None


def place_like(obj, like) -> None:
    """Give `obj` the parent and transform of `like` (the text): it stands where the text stands."""
    obj.parent, obj.parent_type, obj.parent_bone = like.parent, like.parent_type, like.parent_bone
    obj.matrix_parent_inverse = like.matrix_parent_inverse.copy()
    obj.rotation_mode = like.rotation_mode
    obj.matrix_basis = like.matrix_basis.copy()


def _new_object(text, name: str, curve, collections, title=None):
    """The curve's object in `collections`: where the text stands, or in its title's space (the
    title's empty stands where the text stands and its glyphs at identity under it)."""
    obj = bpy.data.objects.new(name, curve)
    for collection in collections:
        collection.objects.link(obj)
    if title is None:
        place_like(obj, text)
    else:
        obj.parent = title
    for slot, text_slot in zip(obj.material_slots, text.material_slots):
        if text_slot.link == 'OBJECT':
            slot.link, slot.material = 'OBJECT', text_slot.material
    return obj


def _add_mode_keys(obj, letter: str, curve: ModalCurve, rest: np.ndarray) -> None:
    """Basis key, then one key per mode: the points and handles moved by the mode at α = its key unit."""
    # co of every spline, then handle_left, then handle_right: the order of `rest`.
    moved = np.concatenate([np.concatenate([c[i] for c in curve.displacements]) for i in range(3)]) * curve.key_units
    n = len(rest) // 3
    obj.shape_key_add(name=BASIS_KEY, from_mix=False)
    for m, (mode, limit) in enumerate(zip(curve.basis.modes, slider_ranges(curve.key_units))):
        kb = obj.shape_key_add(name=f"{letter}.{mode.name}", from_mix=False)
        # at rest every slider is 0 (Blender 5.0 adds a key at value 1, 4.5 at 0)
        kb.slider_min, kb.slider_max, kb.value = -limit, limit, 0.0
        shifted = rest.copy()
        shifted[:, :2] += moved[:, :, m]
        for i, attr in enumerate(BEZIER_ATTRIBUTES):
            kb.data.foreach_set(attr, shifted[i * n:(i + 1) * n].ravel())


def key_points(block) -> np.ndarray:
    """A curve shape key's (3, n_points, 3): co, handle_left, handle_right of every Bézier point."""
    n = len(block.data)
    out = np.empty((3, n * 3))
    for i, attr in enumerate(BEZIER_ATTRIBUTES):
        block.data.foreach_get(attr, out[i])
    return out.reshape(3, n, 3)


def mode_key_offsets(obj, stored: StoredBasis) -> tuple[np.ndarray, np.ndarray]:
    """The Basis key's points (3, n, 2) — co, handle_left, handle_right, source units — and every
    mode key's offsets from them per px of α (3, n, 2, n_modes): what the shape keys play."""
    key = obj.data.shape_keys
    rest = key_points(key.reference_key)[:, :, :2]
    moved = np.stack([key_points(key.key_blocks[mode.key])[:, :, :2] for mode in obj.modal_letter.modes], axis=-1)
    return rest, (moved - rest[..., None]) / stored.key_units


def stroke_check(obj, stored: StoredBasis) -> StrokeCheck:
    """The letter's strokes as Blender draws them: its Basis key, and each mode's key per px of α."""
    rest, per_alpha = mode_key_offsets(obj, stored)
    bounds = np.cumsum([0, *(len(spline.bezier_points) for spline in obj.data.splines)])
    spans = list(zip(bounds[:-1], bounds[1:]))
    return StrokeCheck([tuple(rest[:, a:b]) for a, b in spans], [tuple(per_alpha[:, a:b]) for a, b in spans],
                       stored.transform, BLENDER_FILL_RULE)


def letter_matches_basis(obj) -> str | None:
    """Why the modal curve `obj` no longer matches its stored basis, with what to do; None when it
    does. Every operator on the curve asks first, before it writes anything."""
    letter = obj.modal_letter
    record = letter.get("basis")
    if not StoredBasis.is_current(record):
        return OUTDATED.format(name=obj.name)
    key = obj.data.shape_keys
    blocks = list(key.key_blocks) if key else []
    curve = CurveState(
        [kb.name for kb in blocks],
        [len(s.bezier_points) if s.type == 'BEZIER' else -1 for s in obj.data.splines],
        [len(kb.data) for kb in blocks],
        key_points(key.reference_key)[:, :, :2].reshape(-1, 2) if key else np.empty((0, 2)))
    problem = basis_problem(record, [m.name for m in letter.modes], [BASIS_KEY, *(m.key for m in letter.modes)],
                            curve)
    return f"'{obj.name}': {problem}; press Compute Modes again" if problem else None


def control_points(curve) -> np.ndarray:
    """All Bézier points' co, then handle_left, then handle_right: (3n, 3), in spline order."""
    per_spline = _spline_arrays(curve)
    return np.concatenate([np.concatenate([arrays[i] for arrays in per_spline]) for i in range(3)])


def made_from(text) -> list:
    """What Compute Modes made from `text`: its modal curves (a letter, or a title's glyphs) and
    title empties."""
    return [obj for obj in bpy.data.objects
            if obj.modal_letter.source == text or (obj.modal_title.is_title and obj.modal_title.source == text)]


def remove_modal_object(obj) -> None:
    curve = obj.data
    key = curve.shape_keys if curve is not None else None
    action = key.animation_data.action if key and key.animation_data else None
    bpy.data.objects.remove(obj)
    if curve is not None and curve.users == 0:
        bpy.data.curves.remove(curve)  # frees its shape keys and their drivers with it
    if action is not None and action.users == 0:
        bpy.data.actions.remove(action)


def remove_modal_objects(objects: list) -> None:
    """`remove_modal_object` for many at once: one batch removal, not one relinking of the file per
    object (a hundred glyphs: a few milliseconds, not a quarter of a second)."""
    curves = {obj.data for obj in objects if obj.data is not None}
    actions = {c.shape_keys.animation_data.action for c in curves
               if c.shape_keys and c.shape_keys.animation_data and c.shape_keys.animation_data.action}
    bpy.data.batch_remove(objects)
    bpy.data.batch_remove([curve for curve in curves if curve.users == 0])  # their shape keys and drivers too
    bpy.data.batch_remove([action for action in actions if action.users == 0])


def remove_made_from(text) -> str | None:
    """Remove what an earlier Compute Modes made from `text` (a title's collection too, when nothing
    else was put in it); the name to give the new one (the title's, else the letter's)."""
    return remove_made(made_from(text))


def remove_made(earlier: list) -> str | None:
    """`remove_made_from` for what `made_from` found earlier (a title made in steps is made beside it)."""
    titles = [obj for obj in earlier if obj.modal_title.is_title]
    name = (titles or earlier)[0].name if earlier else None
    collections = [t.modal_title.collection for t in titles if t.modal_title.collection is not None]
    remove_modal_objects(earlier)
    for collection in collections:
        if not collection.all_objects and not collection.children:
            bpy.data.collections.remove(collection)
    return name


def make_modal_letter(context, text, letter: str, curve: ModalCurve, overrides: dict, name: str,
                      collections, title=None):
    """The curve object with the modes as shape keys, its drive settings and stored basis.

    `overrides`: curve settings that differ from the text's; `title`: the empty of the title it is a
    glyph of.
    """
    basis = curve.basis
    data = _new_curve(text, name, curve.outline, overrides)
    obj = _new_object(text, name, data, collections, title)
    rest = control_points(data)
    _add_mode_keys(obj, letter, curve, rest)

    settings = obj.modal_letter
    settings.source, settings.letter, settings.title = text, letter, title
    settings.start_frame = context.scene.frame_start
    for part in basis.partition.names:
        settings.parts.add().name = part
    for mode in basis.modes:
        item = settings.modes.add()
        item.name, item.part, item.kind, item.layer = mode.name, mode.part, mode.kind, mode.layer
        item.key = f"{letter}.{mode.name}"
    record = StoredBasis.from_basis(basis, rest[:len(rest) // 3, :2], curve.key_units, curve).to_record()
    record.update(curve_record([len(s.bezier_points) for s in data.splines], rest[:, :2]))
    settings["basis"] = record
    return obj
