"""The stagger: one drive that travels through a title, the way a text animator's offset does.

Each glyph plays the title's loop late by a fraction of it, amount · its place in the order
(left to right, right to left, from the centre out, or a seeded shuffle); the places are spread
evenly over [0, 1), so at amount 1 the wave covers exactly one loop and the last glyph leads into
the first. A delay of a whole-cycle drive is still periodic: the title loops seamlessly at any amount.
"""
from __future__ import annotations

import numpy as np

STAGGER_DIRECTIONS = {
    "LEFT_TO_RIGHT": "The motion starts at the first glyph and travels to the last",
    "RIGHT_TO_LEFT": "The motion starts at the last glyph and travels to the first",
    "CENTRE_OUT": "The motion starts at the middle of the title and travels out to both ends",
    "RANDOM": "Every glyph at its own seeded place in the loop",
}


def stagger_offsets(n_glyphs: int, amount: float, direction: str = "LEFT_TO_RIGHT", seed: int = 0) -> np.ndarray:
    """Each glyph's delay as a fraction of the loop (n_glyphs,), glyphs in reading order."""
    if direction not in STAGGER_DIRECTIONS:
        raise ValueError(f"unknown stagger direction {direction!r}; choose one of {', '.join(STAGGER_DIRECTIONS)}")
    if not np.isfinite(amount):
        raise ValueError("the stagger amount must be a finite number")
    order = np.arange(n_glyphs)
    if direction == "RIGHT_TO_LEFT":
        rank, levels = order[::-1], n_glyphs
    elif direction == "CENTRE_OUT":
        # glyphs as far from the middle share a place: 5 glyphs take places 2 1 0 1 2 of 3
        distance = np.abs(2 * order - (n_glyphs - 1))
        _, rank = np.unique(distance, return_inverse=True)
        levels = rank.max(initial=0) + 1
    elif direction == "RANDOM":
        rank, levels = np.random.default_rng(seed).permutation(n_glyphs), n_glyphs
    else:
        rank, levels = order, n_glyphs
    return amount * np.asarray(rank, float) / max(levels, 1)
