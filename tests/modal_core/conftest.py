import string
import warnings

import pytest

from modal_core.geometry.glyph import load_glyph, load_glyphs
from modal_core.geometry.typefaces import default_font, typeface_bank
from modal_core.modes.basis import compute_basis


@pytest.fixture(scope="session")
def bank_bases():
    """Every uppercase letter of every bundled face: {(slug, letter): ModalBasis}."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a table letter must never fall back to automatic parts
        return {(face.slug, c): compute_basis(outline, c) for face in typeface_bank()
                for c, outline in zip(string.ascii_uppercase, load_glyphs(face.path, string.ascii_uppercase))}


@pytest.fixture(scope="session")
def k_basis():
    return compute_basis(load_glyph(default_font(), "K"), "K")
