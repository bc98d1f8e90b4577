"""Compute Modes on a text object; reset the sliders."""
import time
import warnings

import bpy

from ..modal_core.curve_modes import modal_curve
from ..modal_core.errors import ModalCoreError
from ..modal_core.stored import StoredBasis
from ..modal_core.subdivide import resolution_after
from . import animation
from .letter import OUTDATED, LetterError, letter_matches_basis, make_modal_letter, text_outline, the_letter


def is_modal_curve(obj) -> bool:
    return obj is not None and obj.type == 'CURVE' and obj.modal_letter.is_modal


def source_text(obj):
    """The text object Compute Modes reads: the active text, or the one a modal curve came from."""
    return obj.modal_letter.source if is_modal_curve(obj) else obj


def modal_object(context):
    obj = context.active_object
    return obj if is_modal_curve(obj) else None


NOT_MODAL = "Select a curve made by Compute Modes"


def has_current_basis(obj) -> bool:
    return StoredBasis.is_current(obj.modal_letter.get("basis"))


class ModalCurveOperator:
    """Shared poll: operators that act on the active modal curve, when each of `checks` — pairs of
    test(obj) and the message (with {name}) that says why not — passes."""
    bl_options = {'REGISTER', 'UNDO'}
    checks = ()

    @classmethod
    def poll(cls, context):
        obj = modal_object(context)
        if obj is None:
            cls.poll_message_set(NOT_MODAL)
            return False
        reason = _uneditable(obj)
        if reason:  # what an operator wrote there would be gone after save and reload
            cls.poll_message_set(reason)
            return False
        for test, message in ((has_current_basis, OUTDATED), *cls.checks):
            if not test(obj):
                cls.poll_message_set(message.format(name=obj.name))
                return False
        return True

    def execute(self, context):
        """Check the curve first, then `apply` it: nothing is written to a curve that is linked or no
        longer matches its basis."""
        obj = modal_object(context)
        if self.refused(obj):
            return {'CANCELLED'}
        return self.apply(context, obj)

    def refused(self, obj) -> bool:
        """Whether `obj` is linked, or no longer matches its stored basis (a shape key deleted, renamed
        or moved, its points edited, its record damaged), reported with what to do. Every execute
        asks first, before it writes anything."""
        problem = _uneditable(obj) or letter_matches_basis(obj)
        if problem:
            self.report({'ERROR'}, problem)
        return problem is not None


def _uneditable(obj):
    """Why the object or its data cannot keep an edit (linked from a library, or an override)."""
    if obj.override_library is not None:
        return f"'{obj.name}' is a library override; make it local first (Object > Library Override)"
    for block in (obj, obj.data):
        if block is not None and block.library is not None:
            return (f"'{block.name}' is linked from {block.library.filepath}; make it local first "
                    "(Object > Relations > Make Local)")
    return None


class MKT_OT_compute_modes(bpy.types.Operator):
    """Compute the letter's vibration modes: a curve object with one shape key per mode"""
    bl_idname = "mkt.compute_modes"
    bl_label = "Compute Modes"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None:
            cls.poll_message_set("No active object: select a text object holding one letter")
            return False
        text = source_text(obj)
        if text is None:
            cls.poll_message_set(f"'{obj.name}' has lost the text object it was computed from")
            return False
        if text.type != 'FONT':
            cls.poll_message_set(f"'{obj.name}' is a {obj.type.lower()} object; Compute Modes works on a text "
                                 "object holding one letter (Add > Text)")
            return False
        reason = _uneditable(text)
        if reason:
            cls.poll_message_set(reason)
            return False
        return True

    def execute(self, context):
        start = time.perf_counter()
        text = source_text(context.active_object)
        try:
            letter = the_letter(text.data.body)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                outline = text_outline(text, letter, context.evaluated_depsgraph_get())
                curve = modal_curve(outline, letter)
            # Fewer samples per (shorter, subdivided) segment keep the drawing as fine as the text's
            # and a frame change cheap.
            resolutions = {setting: resolution_after(outline, curve.outline, getattr(text.data, setting))
                           for setting in ("resolution_u", "render_resolution_u") if getattr(text.data, setting)}
        except (LetterError, ModalCoreError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        for warning in caught:
            self.report({'WARNING'}, str(warning.message))

        obj = make_modal_letter(context, text, letter, curve, resolutions)
        basis = curve.basis
        # The letter now moves as the curve; the text stays as it was, out of sight, to recompute from.
        text.hide_set(True)
        text.hide_render = True
        for selected in context.selected_objects:
            selected.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        self.report({'INFO'}, f"{letter}: {basis.n_modes} modes over {basis.partition.n_parts} parts "
                              f"({', '.join(basis.partition.names)}) on '{obj.name}' "
                              f"in {time.perf_counter() - start:.2f} s")
        return {'FINISHED'}


class MKT_OT_reset_modes(ModalCurveOperator, bpy.types.Operator):
    """Set every mode's slider back to 0 (the letter at rest)"""
    bl_idname = "mkt.reset_modes"
    bl_label = "Reset"
    checks = ((lambda obj: not (animation.is_driven(obj) or animation.is_baked(obj)),
               "The drive moves the sliders: Remove Drive first"),)

    def apply(self, context, obj):
        animation.clear(obj)
        return {'FINISHED'}


classes = (
    MKT_OT_compute_modes,
    MKT_OT_reset_modes,
)
