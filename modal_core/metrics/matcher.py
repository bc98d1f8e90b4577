"""Reads as letter: which uppercase letter each frame's ink looks like (paper appendix, "Metrics").

Each frame's ink is binarized, cropped to its bounds and scaled into a fixed box with its aspect
kept, then compared by intersection over union with all 26 letters of every face in the bank.
A letter scores the IoU of its best face, so the question is whether the form reads as *some* A,
not one specific A; the clip's own family is held out, so a method that leaves its source outline
alone earns no credit for having started from it.

A 48 px box is enough: measured on this bank with this code, the held-out accuracy on clean
glyphs is 88.2 %, 88.5 % and 88.5 % at 32, 48 and 64 px; neither sampling pixel coverage nor
searching small shifts raises it past 89 %. What it misses is mostly the script and display faces.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..geometry.outline import filled, winding_numbers
from .bank import ALPHABET, bank_family, bank_glyphs, check_letter
from .clip import Clip

BOX = 48  # px, the side of the box every frame and template is scaled into
PIECES_PER_SEGMENT = 4  # a template's cubic flattened to this many chords: < 0.1 px off at 48 px


def ink_mask(contours: list[np.ndarray], fill_rule: str = "nonzero") -> np.ndarray:
    """(BOX², ) bool: the ink of closed polylines (y down), cropped and fitted into the box.

    Sampled at pixel centres by the winding number, so no rasterizer beyond the outline's own is
    needed. An outline collapsed to a point or a line has no ink.
    """
    points = np.vstack(contours)
    low, high = points.min(axis=0), points.max(axis=0)
    size = float((high - low).max())
    if not size > 0:
        return np.zeros(BOX * BOX, dtype=bool)
    offsets = (np.arange(BOX) + 0.5 - BOX / 2) * size / BOX
    xs, ys = np.meshgrid(offsets + (low[0] + high[0]) / 2, offsets + (low[1] + high[1]) / 2)
    winding = winding_numbers(np.column_stack([xs.ravel(), ys.ravel()]), contours)
    return filled(winding, fill_rule)


@dataclass(frozen=True)
class Templates:
    masks: np.ndarray  # (G, BOX²) float32: every bank glyph
    letters: np.ndarray  # (G,) str
    families: np.ndarray  # (G,) str
    slugs: np.ndarray  # (G,) str


@lru_cache(maxsize=1)
def templates() -> Templates:
    glyphs = bank_glyphs()
    masks = np.stack([ink_mask(g.canvas.flatten(PIECES_PER_SEGMENT), g.canvas.fill_rule) for g in glyphs])
    return Templates(masks.astype(np.float32), np.array([g.letter for g in glyphs]),
                     np.array([g.family for g in glyphs]), np.array([g.slug for g in glyphs]))


def letter_scores(masks: np.ndarray, held_out_family: str | None = None) -> np.ndarray:
    """(F, 26): for each frame mask and letter, the IoU of that letter's best face outside the held-out family."""
    bank = templates()
    queries = np.atleast_2d(masks).astype(np.float32)
    overlap = queries @ bank.masks.T
    union = queries.sum(axis=1)[:, None] + bank.masks.sum(axis=1)[None, :] - overlap
    iou = overlap / union  # every template has ink, so the union is never 0
    allowed = bank.families != held_out_family
    return np.stack([iou[:, allowed & (bank.letters == c)].max(axis=1) for c in ALPHABET], axis=1)


def read_letters(masks: np.ndarray, held_out_family: str | None = None) -> list[str]:
    """The letter each mask reads as ('' where a frame has no ink at all)."""
    scores = letter_scores(masks, held_out_family)
    return [ALPHABET[i] if s > 0 else "" for i, s in zip(scores.argmax(axis=1), scores.max(axis=1))]


@dataclass(frozen=True)
class LetterReading:
    letter: str
    held_out_family: str | None
    frames: list[str]  # what each frame reads as

    @property
    def share(self) -> float:
        """The share of frames that read as the intended letter."""
        return float(np.mean([f == self.letter for f in self.frames]))

    @property
    def legible(self) -> bool:
        """Reads as its letter in most frames."""
        return self.share > 0.5

    def to_dict(self) -> dict:
        return {"letter": self.letter, "held_out_family": self.held_out_family, "frames": self.frames,
                "share": self.share, "legible": self.legible}


def reads_as_letter(clip: Clip, letter: str, family: str | None = None) -> LetterReading:
    """How often the clip's frames read as `letter`, with `family` (a bank family or slug) held out."""
    check_letter(letter)
    held_out = bank_family(family) if family is not None else None
    masks = np.stack([ink_mask(clip.frame_contours(t), clip.fill_rule) for t in range(clip.n_frames)])
    return LetterReading(letter, held_out, read_letters(masks, held_out))


@dataclass(frozen=True)
class FaceAccuracy:
    family: str
    slug: str
    misses: dict  # letter -> what it was read as

    @property
    def accuracy(self) -> float:
        return 1.0 - len(self.misses) / len(ALPHABET)


def bank_accuracy() -> list[FaceAccuracy]:
    """Clean glyphs of every face read with that face's family held out (the paper: 88 %)."""
    bank = templates()
    rows = []
    for slug in dict.fromkeys(bank.slugs):
        own = bank.slugs == slug
        family = str(bank.families[own][0])
        read = read_letters(bank.masks[own], family)
        misses = {str(c): r for c, r in zip(bank.letters[own], read) if r != c}
        rows.append(FaceAccuracy(family, str(slug), misses))
    return rows
