"""A text of several glyphs as one modal title: its objects, and what tells its glyphs apart.

A title is a collection named after it, holding an empty and one modal curve per glyph parented
to the empty. The empty stands where the text stood: moving, rotating or scaling it moves the title
as one. The collection hides, shows, selects (Select Objects) and deletes (Delete Hierarchy) the
title as one, in the outliner and for Render visibility. Each glyph is a modal letter as a single
letter is (its own basis, shape keys, drive); the title's drive fills every glyph's, each late
by its stagger offset (`title_drive`).
"""
import bpy
import numpy as np

from ..modal_core.drive.strike import strike_frames
from .letter import (is_modal_curve, letter_matches_basis, make_modal_letter, place_like, remove_modal_object,
                     uneditable)

TITLE_DRIVE = "title_drive"  # on a glyph: its drive as the title last wrote it, to tell an override
LAYOUT = "layout"  # on a title: the text it was computed from and each glyph's character index in it


def title_of(obj):
    """The title `obj` is (its empty) or is a glyph of; None for anything else."""
    if obj is None:
        return None
    if obj.modal_title.is_title:
        return obj
    title = obj.modal_letter.title if is_modal_curve(obj) else None
    return title if title is not None and title.modal_title.is_title else None


def glyphs_of(title) -> list:
    """The title's glyphs in reading order."""
    glyphs = [obj for obj in bpy.data.objects if is_modal_curve(obj) and obj.modal_letter.title == title]
    return sorted(glyphs, key=lambda obj: obj.modal_letter.glyph_position)


def making_title(context, text, glyphs, curves, overrides, name: str):
    """Make the title's collection, empty and glyphs for `glyphs` [(cluster, outline)] and their
    curves, yielding after each glyph; returns (the empty, its glyphs). Failing, or closed before its
    end (a cancel), it removes everything it made."""
    parent = text.users_collection[0] if text.users_collection else context.scene.collection
    collection = bpy.data.collections.new(name)
    parent.children.link(collection)
    title = bpy.data.objects.new(name, None)
    collection.objects.link(title)
    try:
        place_like(title, text)
        title.empty_display_type = 'PLAIN_AXES'
        settings = title.modal_title
        settings.source, settings.collection, settings.glyph_count = text, collection, len(glyphs)
        settings.start_frame = context.scene.frame_start
        title[LAYOUT] = {"body": text.data.body, "indices": [cluster.index for cluster, _ in glyphs]}
        made = []
        for position, ((cluster, _), curve, curve_settings) in enumerate(zip(glyphs, curves, overrides)):
            obj = make_modal_letter(context, text, cluster.letter, curve, curve_settings,
                                    glyph_name(name, position, cluster.letter), [collection], title)
            obj.modal_letter.glyph_position = position
            made.append(obj)
            yield obj
    except BaseException:  # nothing half-made stays: the glyphs so far, the empty, the collection
        remove_title(collection)
        raise
    return title, made


def remove_title(collection) -> None:
    """A title's collection with everything in it: its glyphs (curves and data), its empty."""
    for obj in list(collection.objects):
        if obj.type == 'CURVE':
            remove_modal_object(obj)
        else:
            bpy.data.objects.remove(obj)
    bpy.data.collections.remove(collection)


def glyph_name(title_name: str, position: int, letter: str) -> str:
    return f"{title_name} {position + 1:02d} {letter}"


def rename_title(title, glyphs, name: str) -> None:
    """Give the title, its collection and its glyphs (objects and curves) the names `name` gives."""
    title.name = title.modal_title.collection.name = name
    for obj in glyphs:
        obj.name = obj.data.name = glyph_name(name, obj.modal_letter.glyph_position, obj.modal_letter.letter)


def _enum_value(owner, name: str) -> int:
    return owner.bl_rna.properties[name].enum_items[getattr(owner, name)].value


def drive_fingerprint(letter) -> list[float]:
    """Every number the glyph's drive plays, flat (a choice by its enum value): what the title wrote,
    or an override."""
    amplitudes = [a for mode in letter.modes for a in mode.amplitudes]
    strike, once = letter.strike, letter.once
    try:
        strikes = list(strike_frames(strike.frames))
    except ValueError:  # frames that cannot play: unlike any the title wrote
        strikes = [float("nan")]
    return [*amplitudes, *(part.phase for part in letter.parts), letter.whole_phase, letter.loop_frames,
            letter.start_frame, letter.speed, letter.a_max, letter.offset, _enum_value(letter, "drive_kind"),
            strike.pitch, strike.damping, strike.strength, *strikes,
            *(mode.pose for mode in letter.modes), _enum_value(once, "action"), once.length,
            _enum_value(once, "easing")]


def is_overridden(obj) -> bool:
    """Whether the glyph's drive was edited since the title's drive last wrote it."""
    written = obj.modal_letter.get(TITLE_DRIVE)
    now = drive_fingerprint(obj.modal_letter)
    return written is not None and (len(written) != len(now) or not np.allclose(list(written), now, atol=1e-6))


def title_problem(title) -> str | None:
    """Why the title's drive cannot be written, with what to do; None when every glyph can take it."""
    glyphs = glyphs_of(title)
    if not glyphs:
        return f"'{title.name}' has no glyphs left: press Compute Modes again"
    if len(glyphs) != title.modal_title.glyph_count:
        return (f"'{title.name}' has {len(glyphs)} of its {title.modal_title.glyph_count} glyphs: press Compute "
                "Modes again")
    for obj in (title, *glyphs):
        problem = uneditable(obj) or (letter_matches_basis(obj) if obj is not title else None)
        if problem:
            return problem
    return None
