"""One glyph from what Blender drew to its modal curve: the unit of work a solver process takes.

Blender hands over each glyph's outline read even-odd (its own fill rule) and the triangles its
fill drew; deciding the fill rule where contours overlap, solving the modes and measuring the
strokes all happen here, so that none of it holds Blender's interface (`solver_pool`).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import shapely

from ..geometry.outline import Outline, fill_rule_like
from ..modes.curve_modes import ModalCurve, modal_curve


@dataclass
class GlyphSource:
    letter: str
    where: str  # how a message names the glyph ("'K'", "the 3rd glyph ('L', character 3)")
    outline: Outline  # as Blender draws it, read with its fill rule
    ink: list[np.ndarray]  # the faces Blender's own fill drew for the glyph: their corners, (F, k, 2) per size k


@dataclass
class SolvedGlyph:
    curve: ModalCurve  # stroke rates measured
    warnings: list[str]


def read_outline(source: GlyphSource) -> tuple[Outline, list[str]]:
    """The outline under the fill rule that draws `source.ink`: where contours overlap (the built-in
    font's Q, Ж, €, Σ…) as Blender's fill drew them, or as the font means them where that drawing
    pinches the ink to nothing (then a warning says so)."""
    faces = [shapely.polygons(corners) for corners in source.ink]
    fill_rule, redrawn = fill_rule_like(source.outline, shapely.union_all(np.concatenate(faces) if faces else []))
    notes = [f"Blender draws {source.where} in this font with holes or gaps where its contours overlap; "
             "the modes treat the overlaps as ink, as the font means them"] if redrawn else []
    return Outline(source.outline.contours, fill_rule, source.outline.source), notes


def solve_glyph(source: GlyphSource) -> SolvedGlyph:
    """The glyph's modes on its curve, its stroke rates measured (every record holds them), and the
    warnings on the way (a letter with no part table entry, a piece of ink with no seed…)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        outline, notes = read_outline(source)
        curve = modal_curve(outline, source.letter)
        curve.stroke_rates()
    return SolvedGlyph(curve, notes + [str(warning.message) for warning in caught])
