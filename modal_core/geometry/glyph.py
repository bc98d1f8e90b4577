"""Glyphs from font files (TrueType quadratic or CFF cubic) as `Outline`s in font units."""
from __future__ import annotations

import logging
import struct
from pathlib import Path

import numpy as np
from fontTools.pens.basePen import BasePen
from fontTools.ttLib import TTFont, TTLibError

from ..errors import FontError
from .outline import Outline, line_to_cubic, quadratic_to_cubic


# Some openly licensed fonts carry a zero 'created' date; fontTools logs it on every read.
logging.getLogger("fontTools.ttLib.tables._h_e_a_d").setLevel(logging.ERROR)


class _CubicContourPen(BasePen):
    """Collects closed contours as cubic segments; BasePen splits multi-point qCurveTo for us."""

    def __init__(self, glyph_set):
        super().__init__(glyph_set)
        self.contours: list[list[np.ndarray]] = []
        self._current: list[np.ndarray] = []
        self._open_contours = 0

    def _moveTo(self, pt):
        self._current = []

    def _lineTo(self, pt):
        p0 = self._getCurrentPoint()
        if tuple(p0) != tuple(pt):  # zero-length lines carry nothing
            self._current.append(line_to_cubic(p0, pt))

    def _qCurveToOne(self, pt1, pt2):
        self._current.append(quadratic_to_cubic(self._getCurrentPoint(), pt1, pt2))

    def _curveToOne(self, pt1, pt2, pt3):
        self._current.append(np.array([self._getCurrentPoint(), pt1, pt2, pt3], dtype=float))

    def _closePath(self):
        if self._current:
            start, end = self._current[0][0], self._current[-1][3]
            if np.any(start != end):
                self._current.append(line_to_cubic(end, start))
            self.contours.append(self._current)
        self._current = []

    def _endPath(self):
        self._open_contours += 1
        self._current = []


# what fontTools raises on a truncated or corrupt table (struct and index errors come from its
# binary parsers)
DAMAGED = (TTLibError, struct.error, IndexError, KeyError, ValueError, AssertionError, EOFError)


def open_font(path) -> TTFont:
    path = Path(path)
    if not path.is_file():
        raise FontError(f"font file {str(path)!r} does not exist; pass the path of a .ttf or .otf file")
    try:
        return TTFont(str(path), lazy=True)
    except (OSError, *DAMAGED) as exc:
        raise FontError(f"{str(path)!r} is not a readable TrueType/OpenType font ({exc}); "
                        "pass a .ttf or .otf file") from exc


def family_name(font: TTFont) -> str:
    name = font["name"].getBestFamilyName() if "name" in font else None
    return name or "unknown"


def load_glyph(font_path, char: str) -> Outline:
    """The outline of `char` in `font_path`, in font units (y up)."""
    return load_glyphs(font_path, [char])[0]


def load_glyphs(font_path, chars) -> list[Outline]:
    """The outlines of several characters of one font, which is opened (and parsed) once."""
    for char in chars:
        if not isinstance(char, str) or len(char) != 1:
            raise FontError(f"expected exactly one character, got {char!r}; one letter per object for now")
    font = open_font(font_path)
    try:
        try:  # a lazily opened font parses each table when it is first read
            cmap, glyph_set = font.getBestCmap() or {}, font.getGlyphSet()
        except DAMAGED as exc:
            if "no outlines" in str(exc):
                raise FontError(f"{str(font_path)!r} has no outline tables (a bitmap or colour-emoji font?); "
                                "pass a font with vector outlines (.ttf or .otf)") from None
            raise FontError(f"{str(font_path)!r} is damaged ({type(exc).__name__}: {exc}); "
                            "use an intact copy of the font") from None
        return [_glyph_outline(font, cmap, glyph_set, font_path, char) for char in chars]
    finally:
        font.close()


def _glyph_outline(font: TTFont, cmap: dict, glyph_set, font_path, char: str) -> Outline:
    glyph_name = cmap.get(ord(char))
    if glyph_name is None:
        raise FontError(f"the font {family_name(font)!r} has no glyph for {char!r} (U+{ord(char):04X}); "
                        "choose another font or character")
    pen = _CubicContourPen(glyph_set)
    try:
        glyph_set[glyph_name].draw(pen)
    except DAMAGED as exc:
        raise FontError(f"the glyph for {char!r} in {family_name(font)!r} is damaged ({type(exc).__name__}: {exc}); "
                        "use an intact copy of the font or another character") from None
    if pen._open_contours:
        raise FontError(f"the glyph for {char!r} has {pen._open_contours} open contour(s); fonts must close their paths")
    if not pen.contours:
        raise FontError(f"the glyph for {char!r} has no outline (no ink, like a space); pick a letter with ink")
    return Outline([np.stack(c) for c in pen.contours], fill_rule="nonzero",
                   source={"font": str(font_path), "char": char, "glyph": glyph_name})
