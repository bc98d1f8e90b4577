"""A text's characters as glyphs: the ink of each, and their modes.

Blender lays a text out (boxes, alignment, kerning, spacing) and tells which character every
spline of its converted curve belongs to; here the characters become glyphs. A glyph is a base
character with the combining marks after it (e + U+0301 is one é, as a single letter is read),
and white space draws nothing, so it is no glyph.
"""
from __future__ import annotations

import unicodedata
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..errors import TitleError
from ..geometry.outline import Outline
from ..modes.curve_modes import ModalCurve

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


SHAPE_TOLERANCE = 1e-6  # of the outline's size: Blender keeps float32 points, so a glyph moved along
# the line differs from itself by ~3e-7 of its size once brought back to its corner


@dataclass(frozen=True)
class _Shape:
    """An outline brought to its lower-left corner, read once (its bounds flatten every segment)."""
    corner: np.ndarray
    size: float
    relative: list

    @classmethod
    def of(cls, outline: Outline) -> "_Shape":
        x0, y0, x1, y1 = outline.bounds()
        return cls(np.array([x0, y0]), max(x1 - x0, y1 - y0), [c - (x0, y0) for c in outline.contours])

    def same_as(self, other: "_Shape") -> bool:
        """The same control points relative to the corners, within SHAPE_TOLERANCE."""
        return len(self.relative) == len(other.relative) and \
            all(x.shape == y.shape for x, y in zip(self.relative, other.relative)) and \
            max(np.abs(x - y).max(initial=0.0) for x, y in zip(self.relative, other.relative)) <= \
            SHAPE_TOLERANCE * self.size


def _shape_key(outline: Outline, letter: str):
    """Where to look for the same shape: the letter, fill rule and contours' point counts (no
    coordinate, which float noise could move across a rounding step); `_Shape.same_as` then decides."""
    return letter, outline.fill_rule, tuple(len(c) for c in outline.contours)


class ModeCache:
    """Solved glyphs by shape (the letter and its outline relative to its corner: the font, size
    and any distortion all show in it), so that Compute Modes again on an edited text solves only
    the glyphs that changed. Keeps the `size` shapes most recently used."""

    def __init__(self, size: int = 4 * MAX_GLYPHS):
        self.size = size
        self._curves: OrderedDict = OrderedDict()  # shape key -> [(its _Shape, what was solved)]

    def clear(self) -> None:
        self._curves.clear()

    def _found(self, outline: Outline, letter: str):
        key = _shape_key(outline, letter)
        if key not in self._curves:
            return None, None
        shape = _Shape.of(outline)
        for found in self._curves[key]:
            if found[0].same_as(shape):
                self._curves.move_to_end(key)
                return shape, found
        return shape, None

    def get(self, outline: Outline, letter: str):
        """What was solved for this shape (as `put`), or None."""
        found = self._found(outline, letter)[1]
        return None if found is None else found[1]

    def find(self, outline: Outline, letter: str) -> ModalCurve | None:
        """The curve solved for this shape, moved to where `outline` stands; or None."""
        shape, found = self._found(outline, letter)
        if found is None:
            return None
        first_shape, first = found
        return first.translated(shape.corner - first_shape.corner)

    def put(self, outline: Outline, letter: str, curve) -> None:
        """`curve` (a ModalCurve; or any answer, as a title's own record of the shapes it asked for)
        kept for this shape."""
        key = _shape_key(outline, letter)
        self._curves.setdefault(key, []).append((_Shape.of(outline), curve))
        self._curves.move_to_end(key)
        while sum(len(shapes) for shapes in self._curves.values()) > self.size:
            oldest = next(iter(self._curves))
            self._curves[oldest].pop(0)
            if not self._curves[oldest]:
                del self._curves[oldest]
