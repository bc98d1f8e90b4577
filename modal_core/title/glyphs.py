"""A text's characters as glyphs: the ink of each, and their modes.

Blender lays a text out (boxes, alignment, kerning, spacing) and tells which character every
spline of its converted curve belongs to; here the characters become glyphs. A glyph is a base
character with the combining marks after it (e + U+0301 is one é, as a single letter is read),
and white space draws nothing, so it is no glyph.
"""
from __future__ import annotations

import unicodedata
from dataclasses import dataclass

import numpy as np

from ..errors import TitleError
from ..geometry.outline import Outline
from ..modes.curve_modes import ModalCurve, modal_curve

# A title of a few lines; each glyph costs about 0.1-0.2 s to solve and ~20 shape keys to Blender.
MAX_GLYPHS = 100


@dataclass(frozen=True)
class GlyphCluster:
    position: int  # 0-based place among the text's glyphs (reading order)
    index: int  # the text's character index of the base character (Blender's body index)
    indices: tuple[int, ...]  # the base character and its combining marks
    letter: str  # NFC of those characters

    def where(self) -> str:
        return f"the {_ordinal(self.position + 1)} glyph ({self.letter!r}, character {self.index + 1})"


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def glyph_clusters(body: str, limit: int = MAX_GLYPHS) -> list[GlyphCluster]:
    """The glyphs of a text body in reading order; refused past `limit`, with the count."""
    groups: list[list[int]] = []
    for i, char in enumerate(body):
        if unicodedata.combining(char) and groups and groups[-1][-1] == i - 1:
            groups[-1].append(i)
        elif not (char.isspace() or unicodedata.category(char) == "Cc"):
            groups.append([i])
    if len(groups) > limit:
        raise TitleError(f"The text has {len(groups)} glyphs; a title holds at most {limit}: split it into "
                         "several text objects (one per line, say)")
    return [GlyphCluster(p, g[0], tuple(g), unicodedata.normalize("NFC", "".join(body[i] for i in g)))
            for p, g in enumerate(groups)]


def splines_by_cluster(clusters: list[GlyphCluster], spline_characters) -> list[list[int]]:
    """Which splines (by their character index, Blender's material index trick) each glyph draws."""
    owner = {i: c.position for c in clusters for i in c.indices}
    out: list[list[int]] = [[] for _ in clusters]
    for s, char in enumerate(spline_characters):
        if char in owner:
            out[owner[char]].append(s)
    return out


def _shape_key(outline: Outline, letter: str):
    """What makes two glyphs the same shape: the letter and the control points relative to the
    outline's lower-left corner, to about a millionth of its size (Blender keeps float32 points)."""
    x0, y0, x1, y1 = outline.bounds()
    quantum = 10.0 ** np.floor(np.log10(1e-6 * max(x1 - x0, y1 - y0)))
    relative = [np.round((c - (x0, y0)) / quantum).astype(np.int64).tobytes() for c in outline.contours]
    return letter, outline.fill_rule, tuple(relative)


def glyph_curves(outlines: list[Outline], letters: list[str]) -> list[ModalCurve]:
    """Every glyph's modes on its curve (`modal_curve`); a glyph that repeats an earlier one's shape
    (the two L of HELLO) takes its modes, moved to where it stands."""
    solved: dict = {}
    curves = []
    for outline, letter in zip(outlines, letters):
        key = _shape_key(outline, letter)
        if key in solved:
            first_outline, first = solved[key]
            curves.append(first.translated(np.subtract(outline.bounds()[:2], first_outline.bounds()[:2])))
        else:
            curve = modal_curve(outline, letter)
            solved[key] = outline, curve
            curves.append(curve)
    return curves
