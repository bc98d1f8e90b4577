"""Every metric of one clip, as rows a person (or a table script) can read.

The letter columns need to know which letter the clip is and which family it started from; both
can come with the clip or be given. Without an uppercase letter they are skipped with a note, as
the image-model scores are without weights; a letter given outright must be one the matcher knows.
"""
from __future__ import annotations

from dataclasses import dataclass

from .bank import find_family, is_bank_letter
from .clip import Clip
from .concept import OptionalScore, optional_scores
from .matcher import LetterReading, reads_as_letter
from .motion import HARMONIC_BANDS, MotionMetrics, motion_metrics
from .stroke import moves_bar


@dataclass(frozen=True)
class Row:
    name: str
    value: float | bool | None  # None: skipped, see note
    unit: str
    better: str  # "lower", "higher" or "" (descriptive)
    note: str = ""


@dataclass(frozen=True)
class ClipEvaluation:
    motion: MotionMetrics
    reading: LetterReading | None
    bar: float | None  # % of radius: half the bank's stroke width of the letter
    optional: list[OptionalScore]
    skipped_letter: str = "give the clip's letter (--letter)"  # why there is no reading

    @property
    def moves_and_legible(self) -> bool | None:
        if self.reading is None:
            return None
        return self.motion.articulated >= self.bar and self.reading.legible

    def rows(self) -> list[Row]:
        m = self.motion
        rows = [
            Row("Global", m.global_motion, "% of radius", "lower"),
            Row("Articulated", m.articulated, "% of radius", "higher"),
            Row("Jerk", m.jerk, "per frame²", "lower"),
            Row("Dead time", 100.0 * m.dead_time, "% of samples", "lower"),
            Row("Stretch", m.stretch, "× rest length", "lower"),
            Row("Concentration", m.concentration, "share", "", "most-moving quarter of the outline"),
        ]
        rows += [Row(f"Harmonic power {band}", share, "share", "")
                 for band, share in zip(HARMONIC_BANDS, m.harmonic_power)]
        if self.reading is None:
            skipped = f"skipped: {self.skipped_letter}"
            rows += [Row("Reads as letter", None, "% of frames", "higher", skipped),
                     Row("Moves & legible", None, "", "higher", skipped)]
        else:
            held_out = self.reading.held_out_family or "nothing"
            rows += [Row("Reads as letter", 100.0 * self.reading.share, "% of frames", "higher",
                         f"as {self.reading.letter}, {held_out} held out"),
                     Row("Moves & legible", self.moves_and_legible, "", "higher",
                         f"articulated ≥ {self.bar:.1f} % of radius (half a stroke) and reads as "
                         f"{self.reading.letter} in most frames")]
        rows += [Row(s.name.replace("_", " ").capitalize(), s.value, "", "higher", s.note) for s in self.optional]
        return rows

    def to_dict(self) -> dict:
        return {"motion": self.motion.to_dict(),
                "reading": None if self.reading is None else self.reading.to_dict(),
                "moves_bar": self.bar, "moves_and_legible": self.moves_and_legible,
                "optional": [s.to_dict() for s in self.optional],
                "rows": [vars(r) for r in self.rows()]}


def evaluate_clip(clip: Clip, letter: str | None = None, family: str | None = None) -> ClipEvaluation:
    """All metrics; `letter` and `family` default to the ones the clip carries.

    A family the clip carries but the bank lacks (the clip was set in a user's own font) holds
    nothing out; a family given here must be in the bank, so a typo never quietly holds out nothing.
    """
    if family is None and clip.family is not None:
        family = find_family(clip.family)
    motion = motion_metrics(clip)
    if letter is None and not is_bank_letter(clip.letter):  # a lowercase or digit clip still has its motion
        why = "give the clip's letter (--letter)" if clip.letter is None else \
            f"the clip's letter {clip.letter!r} is not one of the uppercase A-Z the matcher knows"
        return ClipEvaluation(motion, None, None, optional_scores(), why)
    letter = letter if letter is not None else clip.letter
    return ClipEvaluation(motion, reads_as_letter(clip, letter, family), moves_bar(letter), optional_scores())
