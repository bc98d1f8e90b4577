"""Live text: Compute Modes again on an edited text (retyped, another font, size, spacing, alignment,
text box) keeps what the designer set on its title.

Before the old title goes, `carry_from` reads its settings (drive, preset, strength, stagger,
selectors, timing), the keys of its selector (the empty's action), what played on its glyphs, and
each glyph's own drive where it was edited away from the title's. `carry_onto` gives them to the
new title, in steps: the settings and keys, the title's drive played again a glyph a step, and every edited glyph's drive
on the glyph at the same place, mapped by part name and mode kind (`drive_transfer`). What could
not be carried (a glyph place the new text no longer has, modes with no match) is said in the
report and kept on the title for its panel. `MODE_CACHE` keeps solved glyphs by shape, so only the
glyphs that changed are solved again.
"""
from dataclasses import dataclass, field

import bpy

from ..modal_core.title import ModeCache
from . import animation
from .drive_transfer import apply_record, read_record
from .letter import made_from
from .title import glyphs_of, is_overridden
from .title_drive import PRESET_FIELDS, preset_steps, strike_steps

MODE_CACHE = ModeCache()
NOTES = "carry_notes"  # on a title: what Compute Modes could not carry over from the title before
SET_BY_COMPUTE = ("source", "collection", "glyph_count", "start_frame")


@dataclass
class Carried:
    settings: dict
    action: object  # the title's action (its keyed selector), or None
    played: bool  # whether its glyphs played the title's drive (drivers or baked)
    baked: bool
    overrides: dict = field(default_factory=dict)  # glyph place -> (its letter, its drive record)
    start_frame: int = 1


def _is_id(prop) -> bool:
    return issubclass(getattr(bpy.types, prop.fixed_type.identifier, type(None)), bpy.types.ID)


def _values(group) -> dict:
    """A property group's settings, nested groups as dicts (ID pointers and collections left out)."""
    out = {}
    for prop in group.bl_rna.properties:
        name = prop.identifier
        if name in ("rna_type", "name") or prop.type == 'COLLECTION':
            continue
        if prop.type == 'POINTER':
            if not _is_id(prop):
                out[name] = _values(getattr(group, name))
        elif not prop.is_readonly:
            value = getattr(group, name)
            out[name] = tuple(value) if getattr(prop, "is_array", False) else value
    return out


def _restore(group, values: dict) -> None:
    for name, value in values.items():
        if isinstance(value, dict):
            _restore(getattr(group, name), value)
        else:
            setattr(group, name, value)


def _plays(glyphs) -> bool:
    return any(animation.is_driven(g) or animation.is_baked(g) for g in glyphs)


def plays(text) -> bool:
    """Whether the title made from `text` plays a drive (drivers or baked), which Compute Modes
    again plays on the new title, a glyph a step."""
    return any(_plays(glyphs_of(obj)) for obj in made_from(text) if obj.modal_title.is_title)


def carry_from(text) -> Carried | None:
    """What the title made from `text` holds that Compute Modes again must keep; None for no title."""
    titles = [obj for obj in made_from(text) if obj.modal_title.is_title]
    if not titles:
        return None
    title = titles[0]
    glyphs = glyphs_of(title)
    settings = {name: value for name, value in _values(title.modal_title).items() if name not in SET_BY_COMPUTE}
    action = title.animation_data.action if title.animation_data else None
    if action is not None:
        action.use_fake_user = True  # kept while the old empty goes; the new one takes it
    return Carried(settings, action, _plays(glyphs), any(animation.is_baked(g) for g in glyphs),
                   {g.modal_letter.glyph_position: (g.modal_letter.letter, read_record(g))
                    for g in glyphs if is_overridden(g)}, title.modal_title.start_frame)


def carry_onto(carried: Carried, title, glyphs, notes: list):
    """Give the new title (active) what `carried` kept, in steps: a generator that yields after each
    glyph the title's drive plays on again. What could not be carried goes into `notes`."""
    settings = title.modal_title
    _restore(settings, carried.settings)
    settings.start_frame = carried.start_frame
    if carried.action is not None:
        title.animation_data_create().action = carried.action
        if hasattr(title.animation_data, "action_slot") and carried.action.slots:
            title.animation_data.action_slot = carried.action.slots[0]
        carried.action.use_fake_user = False
    if not carried.played:
        return
    try:
        steps = strike_steps(title, glyphs) if settings.drive_kind == 'STRIKE' else \
            preset_steps(title, glyphs, {name: getattr(settings, name) for name in PRESET_FIELDS})
    except ValueError as problem:  # e.g. a setting that cannot play
        notes.append(f"the title's drive did not play again: '{title.name}': {problem}")
        return
    for place in range(len(glyphs)):  # each glyph whole in its step: the title's drive, its own, baked
        try:
            glyph = next(steps)
        except ValueError as problem:  # a glyph whose expressions cannot be written: it and the rest stay still
            notes.append(f"the title's drive did not play again from glyph {place + 1} on: {problem}")
            break
        if place in carried.overrides:
            _carry_override(glyph, place, *carried.overrides[place], notes)
        if carried.baked:
            animation.bake(glyph)
        yield
    next(steps, None)  # the title takes the preset's settings once every glyph plays it
    for place, (letter, _) in sorted(carried.overrides.items()):
        if place >= len(glyphs):
            notes.append(f"the edited drive of {letter!r} (glyph {place + 1}): the text has {len(glyphs)} glyphs now")
    if carried.baked:
        bpy.context.scene.frame_set(bpy.context.scene.frame_current)  # show the baked values now


def _carry_override(glyph, place: int, letter: str, record: dict, notes: list) -> None:
    """The glyph's own edited drive, mapped onto the glyph now at its place by part name and mode kind."""
    try:
        mapped = apply_record(glyph, record)
    except ValueError as problem:
        notes.append(f"the edited drive of {letter!r} (glyph {place + 1}): {problem}")
        return
    now = glyph.modal_letter.letter
    if mapped.unmatched or mapped.dropped or now != letter:
        notes.append(f"glyph {place + 1} ({letter!r}{f' → {now!r}' if now != letter else ''}): {mapped.report(now)}")
