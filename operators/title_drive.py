"""The title's drive: a preset or a strike staggered through its glyphs and weighed by its
selectors, on its loop or its tempo's; remove, bake, unbake, Set Up Render, tap tempo, accents.

Every glyph is checked before any is written, so a refused operator leaves the whole title as it
was; the stagger is each glyph's Offset (`modal_core.title.stagger`), a fraction of the loop, or
for a Once of its length (each glyph's action starts that much later, from its own pose). With
the Range selector on (`modal_core.title.selector`), each glyph's weight is keyed on it over the
span of the selector's keys and its drive plays scaled by it (`modal_core.drive.weighted`), the
Wiggly selector's wiggle on top; a tempo (`modal_core.drive.tempo`) gives every glyph the exact,
fractional loop.
"""
import time

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

from ..modal_core.drive.tempo import downbeats, loop_frames, tapped_bpm
from ..modal_core.drive.weighted import Weighted
from ..modal_core.title import stagger_offsets
from ..modal_core.title.selector import (RangeSelector, Wiggly, glyph_units, range_weights, unit_order,
                                         wiggle_phases)
from . import animation
from .drive import PresetFields, fill_preset
from .properties import direction_items
from .render import frame_letters
from .title import LAYOUT, TITLE_DRIVE, drive_fingerprint, glyphs_of, is_overridden, title_of, title_problem

RANGE_FIELDS = ("start", "end", "offset", "units", "based_on", "shape", "ease_high", "ease_low", "randomize", "seed")
WIGGLY_FIELDS = ("min_amount", "max_amount", "wiggles", "correlation", "temporal_phase", "spatial_phase", "seed")
KEYED_FIELDS = ("start", "end", "offset")  # the range's fields a designer keys


def _keyed(title, field: str, frames) -> np.ndarray:
    """The title's range selector field at `frames`: its F-curve's values where it is keyed."""
    fcurves = animation.action_fcurves(title.animation_data)
    fcurve = fcurves.find(f"modal_title.selector.{field}") if fcurves is not None else None
    if fcurve is None:
        return np.full(len(frames), getattr(title.modal_title.selector, field))
    return np.array([fcurve.evaluate(f) for f in frames])


def _key_span(title, start_frame: int) -> np.ndarray:
    """Every whole frame from the first key of the range's Start, End or Offset to the last; the
    title's start alone when none is keyed."""
    fcurves = animation.action_fcurves(title.animation_data)
    keyed = [fc for fc in (fcurves.find(f"modal_title.selector.{f}") for f in KEYED_FIELDS) if fc] if fcurves else []
    frames = [p.co[0] for fc in keyed for p in fc.keyframe_points]
    if not frames:
        return np.array([float(start_frame)])
    return np.arange(np.floor(min(frames)), np.ceil(max(frames)) + 1)


def title_loop(settings) -> float:
    """The title's loop in frames: its tempo's at the scene's frame rate (a float) or its Loop.
    ValueError for a tempo that is not a number or out of range."""
    if not settings.tempo.enabled:
        return float(settings.loop_frames)
    return loop_frames(settings.tempo.bpm, settings.tempo.beats, animation.frames_per_second())


def set_loop(letter, loop: float, tempo: bool) -> None:
    """The glyph's loop: its Loop (to the nearest frame, for the panel) and, with a tempo, the exact one."""
    letter.loop_frames = max(2, round(loop))
    if tempo:
        letter[animation.TEMPO_LOOP] = loop
    else:
        letter.pop(animation.TEMPO_LOOP, None)


class Selection:
    """The title's selectors read and checked: each glyph's range weight at the sample frames, its
    wiggle, its extra delay. ValueError, before anything is written, for a field that is not a number
    or a title without its layout."""

    def __init__(self, title, glyphs):
        settings = title.modal_title
        self.enabled, self.wiggly_on = settings.selector.enabled, settings.wiggly.enabled
        if not self.enabled:
            return
        layout = title.get(LAYOUT)
        if layout is None or len(layout["indices"]) != len(glyphs):
            raise ValueError("the title was made before range selectors: press Compute Modes again")
        selector = RangeSelector(**{f: getattr(settings.selector, f) for f in RANGE_FIELDS})
        if not np.isfinite(settings.selector.delay):
            raise ValueError("the range selector's Delay is not a number: type one")
        units = glyph_units(layout["body"], list(layout["indices"]), selector.based_on)
        order = unit_order(selector, units)
        self.frames = _key_span(title, settings.start_frame)
        self.weights = range_weights(selector, order, units.count,
                                     *(_keyed(title, f, self.frames) for f in KEYED_FIELDS))
        self.delays = settings.selector.delay * self.weights[0]
        self.start, self.loop = float(settings.start_frame), title_loop(settings)  # the wiggle's clock
        if self.wiggly_on:
            wiggly = Wiggly(**{f: getattr(settings.wiggly, f) for f in WIGGLY_FIELDS})
            self.wiggles = [{**{f: getattr(wiggly, f) for f in WIGGLY_FIELDS}, "phase": float(phase)}
                            for phase in wiggle_phases(wiggly, order, units.count)]

    def offsets(self, stagger_offsets_) -> np.ndarray:
        """Each glyph's offset: its stagger's, later by the selector's delay."""
        return stagger_offsets_ + (self.delays if self.enabled else 0.0)

    def trial(self, motion):
        """`motion` as weighed once written, to check its expressions' length before writing."""
        if not self.enabled:
            return motion
        return Weighted(motion, self.frames[:1], self.weights[:1, 0],
                        wiggle_expression="0" if self.wiggly_on else None)

    def write(self, obj, position: int) -> None:
        """The glyph's range weight and wiggle record, before its drivers are written."""
        letter = obj.modal_letter
        if not self.enabled:
            animation.write_range_weight(obj, None, None)
            letter.pop(animation.SELECTED, None)
            return
        animation.write_range_weight(obj, self.frames, self.weights[:, position])
        letter[animation.SELECTED] = {"wiggle": {**self.wiggles[position], "start": self.start, "loop": self.loop}} \
            if self.wiggly_on else {}


class TitleOperator:
    """Shared poll and checks: operators on the active object's title. Every glyph is checked before
    any is written, so a refused operator leaves the whole title as it was."""
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if title_of(context.active_object) is None:
            cls.poll_message_set("Select a title made by Compute Modes (its empty or one of its glyphs)")
            return False
        return True

    def execute(self, context):
        title = title_of(context.active_object)
        problem = title_problem(title)
        if problem:
            self.report({'ERROR'}, problem)
            return {'CANCELLED'}
        return self.apply(context, title, glyphs_of(title))


PRESET_FIELDS = ("preset", "seed", "strength", "stagger", "direction", "stagger_seed")  # what Apply to Title writes


class MKT_OT_apply_title_preset(PresetFields, TitleOperator, bpy.types.Operator):
    """Fill every glyph's drive with the preset, staggered through the title, and play it"""
    bl_idname = "mkt.apply_title_preset"
    bl_label = "Apply to Title"
    stagger: FloatProperty(name="Stagger", default=0.5, min=0.0, max=4.0,
                           description="0 all glyphs in step, 1 the wave covers one loop (a Once: one length)")
    direction: EnumProperty(name="Direction", items=direction_items())
    stagger_seed: IntProperty(name="Order Seed", default=0, min=0, description="Seed of the random order")

    FIELDS = PRESET_FIELDS

    def invoke(self, context, event):
        settings = title_of(context.active_object).modal_title
        for field in self.FIELDS:
            setattr(self, field, getattr(settings, field))
        return self.execute(context)

    def apply(self, context, title, glyphs):
        overridden = [obj.modal_letter.letter for obj in glyphs if is_overridden(obj)]
        try:
            steps = preset_steps(title, glyphs, {field: getattr(self, field) for field in self.FIELDS})
        except ValueError as problem:
            self.report({'ERROR'}, f"'{title.name}': {problem}")
            return {'CANCELLED'}
        for _ in steps:
            pass
        message = (f"{self.preset.title()} on '{title.name}' ({len(glyphs)} glyphs), stagger {self.stagger:g} "
                   f"{self.direction.replace('_', ' ').lower()}")
        if overridden:
            message += f"; overwrote the edited drive of {', '.join(repr(g) for g in overridden)}"
        self.report({'WARNING'} if overridden else {'INFO'}, message)
        return {'FINISHED'}


def preset_steps(title, glyphs, fields: dict):
    """Apply to Title in steps: every glyph's drive filled with the preset of `fields` (preset, seed,
    strength, stagger, direction, stagger_seed), staggered through the title, and played, a glyph a
    step (a generator, so Compute Modes can replay a title's drive without holding the interface);
    the title takes `fields` at the end. ValueError, before anything is written, for settings
    that cannot play."""
    settings = title.modal_title
    for name in ("stagger", "strength"):
        if not np.isfinite(fields[name]):
            raise ValueError(f"the title's {name.title()} is not a number: type one")
    loop = title_loop(settings)
    selection = Selection(title, glyphs)
    offsets = selection.offsets(stagger_offsets(len(glyphs), fields["stagger"], fields["direction"],
                                                fields["stagger_seed"]))

    def steps():
        for position, (obj, offset) in enumerate(zip(glyphs, offsets)):
            fill_preset(obj, fields["preset"], fields["seed"], fields["strength"])
            letter = obj.modal_letter
            set_loop(letter, loop, settings.tempo.enabled)
            letter.start_frame, letter.speed = settings.start_frame, settings.speed
            letter.drive_kind = 'ONCE' if settings.drive_kind == 'ONCE' else 'LOOP'  # a preset on a strike: a loop
            letter.once.action, letter.once.length, letter.once.easing = (settings.once.action, settings.once.length,
                                                                          settings.once.easing)
            letter.offset = float(offset)  # of the loop, or of a Once's length
            selection.write(obj, position)
            animation.write_drivers(obj)
            letter[TITLE_DRIVE] = drive_fingerprint(letter)
            yield obj
        for field, value in fields.items():
            setattr(settings, field, value)
    return steps()


STRIKE_FIELDS = ("frames", "pitch", "damping", "strength")


class MKT_OT_strike_title(TitleOperator, bpy.types.Operator):
    """Strike every glyph as the title's Strike settings say, each later by its stagger (its Offset × the
    title's Loop frames), and play the rings"""
    bl_idname = "mkt.strike_title"
    bl_label = "Strike Title"

    bake: BoolProperty(name="Bake", description="Bake the rings to keyframes (any number of strikes) instead of "
                                                "writing drivers (at most three)")

    def apply(self, context, title, glyphs):
        settings = title.modal_title
        try:
            steps = strike_steps(title, glyphs, self.bake)
        except ValueError as problem:
            self.report({'ERROR'}, f"'{title.name}': {problem}")
            return {'CANCELLED'}
        for _ in steps:
            pass
        self.report({'INFO'}, f"Struck '{title.name}' ({len(glyphs)} glyphs) at frames {settings.strike.frames}, "
                              f"stagger {settings.stagger:g} {settings.direction.replace('_', ' ').lower()}")
        return {'FINISHED'}


def strike_steps(title, glyphs, bake: bool = False):
    """Strike Title in steps: every glyph struck as the title's Strike settings say, each later by its
    stagger, and played (or baked), a glyph a step (a generator). ValueError, before anything is
    written, where any glyph's strike cannot play."""
    settings = title.modal_title
    if not np.isfinite(settings.stagger):
        raise ValueError("the title's Stagger is not a number: type one")
    loop = title_loop(settings)
    selection = Selection(title, glyphs)
    offsets = selection.offsets(stagger_offsets(len(glyphs), settings.stagger, settings.direction,
                                                settings.stagger_seed))
    strikes = [animation.strike_of(obj, settings.strike, round(offset * loop)) for obj, offset in zip(glyphs, offsets)]
    for obj, struck in zip(glyphs, strikes):
        if not bake:
            animation.keys_of(obj).expressions(selection.trial(struck))

    def steps():
        for position, (obj, offset) in enumerate(zip(glyphs, offsets)):
            animation.stop(obj)  # drivers off first, so the settings written do not rewrite them at every field
            letter = obj.modal_letter
            letter.drive_kind = 'STRIKE'
            for field in STRIKE_FIELDS:
                setattr(letter.strike, field, getattr(settings.strike, field))
            set_loop(letter, loop, settings.tempo.enabled)
            letter.offset = float(offset)
            selection.write(obj, position)
            if bake:
                animation.bake(obj)
            else:
                animation.write_drivers(obj)
            letter[TITLE_DRIVE] = drive_fingerprint(letter)
            yield obj
    return steps()


class MKT_OT_remove_title_drive(TitleOperator, bpy.types.Operator):
    """Remove every glyph's drivers and baked keyframes: the title at rest"""
    bl_idname = "mkt.remove_title_drive"
    bl_label = "Remove Drive"

    def apply(self, context, title, glyphs):
        for obj in glyphs:
            animation.clear(obj)
            animation.write_range_weight(obj, None, None)
            obj.modal_letter.pop(animation.SELECTED, None)
        return {'FINISHED'}


class MKT_OT_bake_title(TitleOperator, bpy.types.Operator):
    """Bake every glyph's drive to keyframes: a loop over one loop, repeated by a Cycles modifier; a strike
    over its whole ring-down"""
    bl_idname = "mkt.bake_title"
    bl_label = "Bake"

    def apply(self, context, title, glyphs):
        for obj in glyphs:
            animation.bake(obj)
        context.scene.frame_set(context.scene.frame_current)  # show the baked values now
        self.report({'INFO'}, f"Baked {len(glyphs)} glyphs of '{title.name}'")
        return {'FINISHED'}


class MKT_OT_unbake_title(TitleOperator, bpy.types.Operator):
    """Back from keyframes to the live sine drivers, on every glyph"""
    bl_idname = "mkt.unbake_title"
    bl_label = "Unbake"

    def apply(self, context, title, glyphs):
        if not any(animation.is_baked(obj) for obj in glyphs):
            self.report({'ERROR'}, f"Nothing of '{title.name}' is baked")
            return {'CANCELLED'}
        for obj in glyphs:
            animation.play(obj)
        return {'FINISHED'}


class MKT_OT_setup_title_render(TitleOperator, bpy.types.Operator):
    """Frame the whole title with a camera and a light, give glyphs without a material the ink, and set
    the frame range to one loop, every glyph's Once or the strike's ring-down (Cycles and EEVEE)"""
    bl_idname = "mkt.setup_title_render"
    bl_label = "Set Up Render"

    def apply(self, context, title, glyphs):
        try:
            frame_letters(context.scene, glyphs)
        except ValueError as problem:
            self.report({'ERROR'}, f"'{title.name}': {problem}")
            return {'CANCELLED'}
        return {'FINISHED'}


TAPS: list[float] = []  # the tap tempo's taps (time.monotonic), this session
MAX_DRIVEN_STRIKES = 3  # a strike's expression holds about 75 characters per strike (`drive.strike`)


class MKT_OT_tap_tempo(TitleOperator, bpy.types.Operator):
    """Tap on the beat: after two taps the title's tempo follows the taps (a pause of two seconds starts
    a new count)"""
    bl_idname = "mkt.tap_tempo"
    bl_label = "Tap"

    def apply(self, context, title, glyphs):
        TAPS.append(time.monotonic())
        del TAPS[:-16]
        bpm = tapped_bpm(TAPS)
        if bpm is None:
            self.report({'INFO'}, "Tap again on the next beat")
            return {'FINISHED'}
        title.modal_title.tempo.enabled, title.modal_title.tempo.bpm = True, bpm
        self.report({'INFO'}, f"Tempo {bpm:.1f} BPM from the taps")
        return {'FINISHED'}


class MKT_OT_strike_downbeats(TitleOperator, bpy.types.Operator):
    """Strike the title on every loop's first beat within the scene's frame range (to the nearest frame),
    baked when there are more strikes than drivers hold"""
    bl_idname = "mkt.strike_downbeats"
    bl_label = "Accents on Downbeats"

    def apply(self, context, title, glyphs):
        settings, scene = title.modal_title, context.scene
        try:
            if not settings.tempo.enabled:
                raise ValueError("switch the title's Tempo on first: the downbeats follow it")
            beats = downbeats(settings.tempo.bpm, settings.tempo.beats, animation.frames_per_second(),
                              settings.start_frame, scene.frame_start, scene.frame_end)
        except ValueError as problem:
            self.report({'ERROR'}, f"'{title.name}': {problem}")
            return {'CANCELLED'}
        if not len(beats):
            self.report({'ERROR'}, f"No downbeat falls within the scene's frames {scene.frame_start}-{scene.frame_end}")
            return {'CANCELLED'}
        settings.drive_kind = 'STRIKE'
        settings.strike.frames = ", ".join(str(int(round(f))) for f in beats)
        try:
            return bpy.ops.mkt.strike_title(bake=len(beats) > MAX_DRIVEN_STRIKES)
        except RuntimeError as problem:  # Strike Title's own report
            self.report({'ERROR'}, str(problem).removeprefix("Error: ").strip())
            return {'CANCELLED'}


classes = (
    MKT_OT_tap_tempo,
    MKT_OT_strike_downbeats,
    MKT_OT_apply_title_preset,
    MKT_OT_strike_title,
    MKT_OT_setup_title_render,
    MKT_OT_remove_title_drive,
    MKT_OT_bake_title,
    MKT_OT_unbake_title,
)
