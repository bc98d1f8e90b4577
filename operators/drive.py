"""Play the modes: presets, Apply/Remove Drive (sine drivers), Bake/Unbake (keyframes)."""
import math
from collections import OrderedDict

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, IntProperty

from ..modal_core.blender_side.stored import StoredBasis
from ..modal_core.drive.periodic import phase_groups
from ..modal_core.drive.presets import MAX_STRENGTH, PRESETS, preset_drive
from . import animation
from .letter import letter_matches_basis, stroke_check
from .curve_operator import ModalCurveOperator, modal_object
from .properties import preset_items
from .title import TITLE_DRIVE, drive_fingerprint, is_overridden


PRESET_FILLED = "preset_filled"  # the drive as a preset last filled it: to refit it when a Hold changes
FILLED: OrderedDict = OrderedDict()  # a preset's fit by shape and settings: a title filled again (live text)
FILLED_SIZE = 400  # refits only the glyphs that changed


def _fit_key(letter, preset: str, seed: int, strength: float) -> tuple:
    """What a preset's fit depends on: the glyph's shape (its letter, modes, eigenvalues, key units and
    control points, none of which a move along the line changes) and the preset's settings."""
    record = letter["basis"]
    shape = (letter.letter, tuple(m.name for m in letter.modes), np.asarray(record["eigenvalues"]).tobytes(),
             np.asarray(record["key_units"]).tobytes(), len(record["point_parts"]))
    return shape, preset, seed, strength, letter.a_max, tuple(animation.held_parts(letter))


def fill_preset(obj, preset: str, seed: int, strength: float) -> None:
    """Stop the letter's drive and fill its settings with the preset (not yet playing), its joints
    hinged on the held parts."""
    letter = obj.modal_letter
    # refused before the drive that plays is touched
    animation.check_numbers([name for name, value in (("Strength", strength), ("a max", letter.a_max))
                             if not math.isfinite(value)])
    key = _fit_key(letter, preset, seed, strength)
    if key not in FILLED:
        stored = StoredBasis.from_record(letter["basis"])
        # parts turn without coming apart, and no stroke thins or swells past its budget as drawn
        drive = preset_drive(preset, letter.modes, a_max=letter.a_max, seed=seed, strength=strength,
                             joints=stored.joints(), strokes=stored.stroke_rates, check=stroke_check(obj, stored),
                             hold=animation.hold_of_letter(obj, stored))
        FILLED[key] = drive.amplitudes, drive.phases
        while len(FILLED) > FILLED_SIZE:
            FILLED.popitem(last=False)
    FILLED.move_to_end(key)
    amplitudes, phases = FILLED[key]
    # Drivers off before the settings are filled, so they are not rewritten at every field.
    animation.stop(obj)
    animation.set_drive(letter, amplitudes, dict(zip(phase_groups(letter.modes)[1], phases)))
    letter.preset, letter.seed, letter.strength = preset, seed, strength
    letter[PRESET_FILLED] = drive_fingerprint(letter)


def refit_preset(obj) -> None:
    """After a part's Hold changes: a drive that is still the preset as filled is filled again, so
    its free parts hinge on the held ones; any other drive keeps its settings and plays them with
    the held parts projected still. Playing drivers are rewritten either way."""
    letter = obj.modal_letter
    if not (letter.is_modal and letter_matches_basis(obj) is None):
        return
    playing = animation.is_driven(obj)
    filled = letter.get(PRESET_FILLED)
    try:
        if filled is not None and np.allclose(list(filled), drive_fingerprint(letter), atol=1e-6):
            written = letter.get(TITLE_DRIVE)
            as_title_wrote = written is not None and not is_overridden(obj)
            fill_preset(obj, letter.preset, letter.seed, letter.strength)
            if as_title_wrote:
                letter[TITLE_DRIVE] = drive_fingerprint(letter)
        if playing:
            animation.write_drivers(obj)
    except ValueError as problem:  # a field that holds no number: the last drivers play on, the panel says why
        animation.REFUSED[obj.session_uid] = str(problem)


class PresetFields:
    """A preset operator's settings, shared by a letter's and a title's."""
    preset: EnumProperty(name="Preset", items=preset_items())
    seed: IntProperty(name="Seed", default=0, min=0, description="Seed of the random gait")
    strength: FloatProperty(name="Strength", default=1.0, min=0.0, max=MAX_STRENGTH,
                            description="How far the preset moves: 1 as designed")


class PlayingOperator(ModalCurveOperator):
    """An operator that fills the drive, then plays it: refused, with what to do and before it fills
    anything, while the letter's other settings cannot play (a spin on a joined part, say)."""

    def refused(self, obj) -> bool:
        if super().refused(obj):
            return True
        problem = animation.drive_problem(obj)
        if problem:
            self.report({'ERROR'}, problem)
        return problem is not None


class MKT_OT_apply_preset(PresetFields, PlayingOperator, bpy.types.Operator):
    """Fill the drive with a preset motion and play it"""
    bl_idname = "mkt.apply_preset"
    bl_label = "Apply Preset"

    def invoke(self, context, event):
        letter = modal_object(context).modal_letter
        self.preset, self.seed, self.strength = letter.preset, letter.seed, letter.strength
        return self.execute(context)

    def apply(self, context, obj):
        try:
            fill_preset(obj, self.preset, self.seed, self.strength)
        except ValueError as problem:
            self.report({'ERROR'}, f"'{obj.name}': {problem}")
            return {'CANCELLED'}
        animation.write_drivers(obj)
        self.report({'INFO'}, f"{self.preset.title()}: {PRESETS[self.preset]}")
        return {'FINISHED'}


class MKT_OT_apply_drive(ModalCurveOperator, bpy.types.Operator):
    """Play the drive: one sine driver per shape key (a simple expression: no Python, no Auto Run needed)"""
    bl_idname = "mkt.apply_drive"
    bl_label = "Apply Drive"

    def apply(self, context, obj):
        return played(self, obj, animation.play)


def played(operator, obj, play) -> set:
    """`play(obj)`, or its ValueError (settings that cannot play, nothing written) reported."""
    try:
        play(obj)
    except ValueError as problem:
        operator.report({'ERROR'}, f"'{obj.name}': {problem}")
        return {'CANCELLED'}
    return {'FINISHED'}


class MKT_OT_remove_drive(ModalCurveOperator, bpy.types.Operator):
    """Remove the drivers and baked keyframes: the sliders are yours again, at rest"""
    bl_idname = "mkt.remove_drive"
    bl_label = "Remove Drive"

    def apply(self, context, obj):
        animation.clear(obj)
        return {'FINISHED'}


class MKT_OT_pose_from_sliders(ModalCurveOperator, bpy.types.Operator):
    """Keep the shape-key sliders as they stand (or, while the drive plays, as it plays them now) as the
    Once drive's pose, and play the Once: raise a part, click, and it rises and stays raised"""
    bl_idname = "mkt.pose_from_sliders"
    bl_label = "Pose from Sliders"

    def apply(self, context, obj):
        letter = obj.modal_letter
        if animation.is_driven(obj) or animation.is_baked(obj):
            alpha = animation.motion_of(obj).alpha([context.scene.frame_current])[0]
            values = alpha / animation.key_units(letter)
        else:
            blocks = obj.data.shape_keys.key_blocks
            values = [blocks[mode.key].value for mode in letter.modes]
        animation.stop(obj)  # first: every pose written would rewrite the drivers
        for mode, value in zip(letter.modes, values):
            mode.pose = float(value)
        letter.drive_kind = 'ONCE'
        animation.write_drivers(obj)
        moved = sum(abs(v) > 1e-6 for v in values)
        self.report({'INFO'}, f"Pose of {moved} mode{'s' if moved != 1 else ''}: "
                              f"{letter.once.action.title()} over {letter.once.length} frames")
        return {'FINISHED'}


class MKT_OT_bake_drive(ModalCurveOperator, bpy.types.Operator):
    """Bake the drive to keyframes over every frame it spans: a loop's repeated by a Cycles modifier, a
    Once's and a strike's holding their first and last pose"""
    bl_idname = "mkt.bake_drive"
    bl_label = "Bake"

    def apply(self, context, obj):
        try:
            frames = animation.bake(obj)
        except ValueError as problem:
            self.report({'ERROR'}, f"'{obj.name}': {problem}")
            return {'CANCELLED'}
        context.scene.frame_set(context.scene.frame_current)  # show the baked values now
        self.report({'INFO'}, f"Baked {len(obj.modal_letter.modes)} shape keys over frames {frames[0]}-{frames[-1]}")
        return {'FINISHED'}


class MKT_OT_unbake_drive(ModalCurveOperator, bpy.types.Operator):
    """Back from keyframes to the live sine drivers"""
    bl_idname = "mkt.unbake_drive"
    bl_label = "Unbake"

    checks = ((animation.is_baked, "Nothing is baked"),)

    def apply(self, context, obj):
        return played(self, obj, animation.play)


classes = (
    MKT_OT_apply_preset,
    MKT_OT_pose_from_sliders,
    MKT_OT_apply_drive,
    MKT_OT_remove_drive,
    MKT_OT_bake_drive,
    MKT_OT_unbake_drive,
)
