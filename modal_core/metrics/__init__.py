"""The paper's metrics and letter matcher (appendix "Metrics and letter fidelity"), numpy/scipy only.

clip (the [T, N, 2] table and its files) → motion (Global, Articulated, Jerk, Dead time, Stretch,
Concentration, harmonic power) · bank + matcher (reads as letter) · stroke (the moves & legible
bar) · concept (the optional image-model scores) → evaluate (all of them for one clip).
`python -m modal_core.metrics CLIP` prints them; `python -m modal_core.metrics.report` reproduces
the matcher's accuracy and the paper's basis claims.
"""
from .bank import BankError
from .clip import Clip, ClipError, load_clip
from .evaluate import ClipEvaluation, evaluate_clip
from .matcher import LetterReading, reads_as_letter
from .motion import MotionMetrics, motion_metrics

__all__ = ["BankError", "Clip", "ClipError", "ClipEvaluation", "LetterReading", "MotionMetrics",
           "evaluate_clip", "load_clip", "motion_metrics", "reads_as_letter"]
