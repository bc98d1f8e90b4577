"""Stroke width measured from the bank: the scale of the moves & legible bar.

A glyph's stroke width is twice the median distance from its medial axis to its outline (the axis
of `modal_core.geometry.medial_axis`). It is expressed in units of the letter's radius, the unit Articulated
is measured in, so "articulated ≥ half a stroke width" compares like with like; the share of glyph
height is kept for comparison with the paper's "14.7 % of glyph size".
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..geometry.medial_axis import medial_axis
from ..geometry.outline import Outline, filled_region
from .bank import bank_glyphs, check_letter
from .clip import contour_edges, letter_radius, outline_weights

BAR_STROKES = 0.5  # moves & legible: articulated motion of at least half a stroke width


@dataclass(frozen=True)
class StrokeMeasure:
    width: float  # px
    radius: float  # px, the letter's radius as the motion metrics measure it
    height: float  # px, the ink's height

    @property
    def in_radii(self) -> float:
        return self.width / self.radius

    @property
    def in_heights(self) -> float:
        return self.width / self.height


def glyph_stroke(outline: Outline) -> StrokeMeasure:
    contours = outline.flatten(8)
    points = np.vstack(contours)
    ids = np.repeat(np.arange(len(contours)), [len(c) for c in contours])
    radius = letter_radius(points, outline_weights(points, contour_edges(ids)))
    width = 2.0 * float(np.median(medial_axis(filled_region(outline)).radius))
    return StrokeMeasure(width, radius, float(np.ptp(points[:, 1])))


@lru_cache(maxsize=None)
def letter_stroke_widths(letter: str) -> tuple[StrokeMeasure, ...]:
    """The letter's stroke in every face of the bank (about 15 ms a face)."""
    check_letter(letter)
    return tuple(glyph_stroke(g.canvas) for g in bank_glyphs() if g.letter == letter)


def moves_bar(letter: str) -> float:
    """Half the bank's median stroke width of `letter`, in percent of its radius (Articulated's unit)."""
    return 100.0 * BAR_STROKES * float(np.median([s.in_radii for s in letter_stroke_widths(letter)]))
