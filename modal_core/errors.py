"""Errors that name the problem and the fix; every bad input ends in one of these."""


class ModalCoreError(ValueError):
    """Base class: a bad input to the modal pipeline, with a message meant for a person."""


class FontError(ModalCoreError):
    """The font file is missing, unreadable, or lacks the requested character."""


class OutlineError(ModalCoreError):
    """The outline cannot be meshed: no area, open, non-finite, absurd scale, self-touching."""


class TitleError(ModalCoreError):
    """The text cannot become a title: too many glyphs, or a glyph that cannot be read."""
