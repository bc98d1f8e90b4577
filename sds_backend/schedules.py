"""The paper's learning-rate schedules (appendix "Implementation details")."""
from __future__ import annotations

import math


def motion_learning_rate(step: int, peak: float, warmup: int, total: int, final_fraction: float) -> float:
    """Linear warm-up to `peak` over `warmup` steps, then cosine decay to `final_fraction · peak`."""
    if step < warmup:
        return peak * (step + 1) / warmup
    progress = min((step - warmup) / max(total - warmup, 1), 1.0)
    return peak * (final_fraction + (1 - final_fraction) * 0.5 * (1 + math.cos(math.pi * progress)))


def shape_learning_rate(step: int, start: int, peak: float, final: float, warmup: int, total: int) -> float:
    """Zero before `start`; linear warm-up to `peak`, then log-linear decay to `final` at `total`."""
    if step < start:
        return 0.0
    s = step - start
    if s < warmup:
        return peak * (s + 1) / warmup
    progress = min((s - warmup) / max(total - start - warmup, 1), 1.0)
    return math.exp(math.log(peak) + (math.log(final) - math.log(peak)) * progress)
