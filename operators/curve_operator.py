"""The shared poll and checks of operators that act on the active modal curve (Drive, Prompt,
Render, Reset): kept apart from Compute Modes, so the operators that import them need nothing of it."""
from ..modal_core.blender_side.stored import StoredBasis
from .letter import OUTDATED, is_modal_curve, letter_matches_basis, uneditable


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
        reason = uneditable(obj)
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
        problem = uneditable(obj) or letter_matches_basis(obj)
        if problem:
            self.report({'ERROR'}, problem)
        return problem is not None
