"""The typeface bank as the letter metrics see it: the 26 uppercase letters of every bundled face.

Loaded once per process (about 3 s for 14 faces on 2 cores); the matcher's templates and the
stroke-width bar are both measured from it.
"""
from __future__ import annotations

import string
from dataclasses import dataclass
from functools import lru_cache

from ..errors import ModalCoreError
from ..geometry.glyph import load_glyphs
from ..geometry.outline import Outline
from ..geometry.typefaces import typeface_bank

ALPHABET = string.ascii_uppercase


class BankError(ModalCoreError):
    """A letter or typeface family the bank does not hold, so the matcher cannot judge it."""


@dataclass(frozen=True)
class BankGlyph:
    family: str
    slug: str
    letter: str
    outline: Outline  # font units, y up, as `load_glyph` gives it (what `compute_basis` takes)
    canvas: Outline  # canvas px, y down, set like every glyph the pipeline animates


@lru_cache(maxsize=1)
def bank_glyphs() -> tuple[BankGlyph, ...]:
    glyphs = []
    for face in typeface_bank():
        for letter, outline in zip(ALPHABET, load_glyphs(face.path, ALPHABET)):
            canvas = outline.transformed(outline.canvas_transform())
            glyphs.append(BankGlyph(face.family, face.slug, letter, outline, canvas))
    return tuple(glyphs)


def is_bank_letter(letter) -> bool:
    return isinstance(letter, str) and len(letter) == 1 and letter in ALPHABET


def check_letter(letter) -> str:
    if not is_bank_letter(letter):
        raise BankError(f"{letter!r} is not one of the 26 uppercase letters A-Z the matcher compares "
                        "against; pass the clip's letter as an uppercase A-Z (e.g. --letter K)")
    return letter


def find_family(name: str) -> str | None:
    """The bank's family for a family name or face slug, in any case; None if the bank lacks it."""
    for face in typeface_bank():
        if name.casefold() in (face.family.casefold(), face.slug.casefold()):
            return face.family
    return None


def bank_family(name: str) -> str:
    """Like `find_family`, for a family a person named: a name outside the bank is a mistake."""
    family = find_family(name)
    if family is not None:
        return family
    families = ", ".join(sorted({face.family for face in typeface_bank()}))
    raise BankError(f"no family {name!r} in the typeface bank ({families}); give the clip's family as "
                    "one of these, or leave it out when the clip's typeface is not in the bank")
