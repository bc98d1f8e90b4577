"""Drives that need no model: one click fills the periodic drive with a recognisable motion.

Each preset names which modes move, at which harmonic, how far (the peak of α as a fraction of
a_max, so a preset means the same at any a_max) and with which part phases. They read the modes'
kinds and layers only, so they work on every letter, every face and every part count.
"""
from __future__ import annotations

import numpy as np

from .drive import A_MAX, HARMONICS, Drive, phase_groups
from .joints import Joints

PRESETS = {
    "sway": "Every part tilts together and the letter bends, like a reed in the wind",
    "flap": "Neighbouring parts swing against each other, like wings",
    "wave": "A bend runs through the parts one after another",
    "jiggle": "Quick, small wobbles of every part's own bending (2nd and 3rd harmonics)",
    "breathe": "Every part swells and relaxes in unison",
    "gait": "A random but repeatable stride: every mode, harmonics falling off (seeded)",
}
GAIT_SCALE = {"rigid": 0.06, "whole": 0.1, "local": 0.08}  # peak share per layer at k = 1
MAX_STRENGTH = 4.0  # the largest preset peak (0.2 of a_max) stays below a_max at this strength


def amplitude_for_peak(peak: float, a_max: float, harmonics: int) -> float:
    """The single-harmonic amplitude whose α peaks at `peak`·a_max (inverting the drive's tanh)."""
    if not 0 <= abs(peak) < 1:
        raise ValueError(f"a peak must lie in (-1, 1) of a_max, got {peak}")
    return a_max * np.sqrt(harmonics) * float(np.arctanh(peak))


def preset_drive(name: str, modes, a_max: float = A_MAX, seed: int = 0, harmonics: int = HARMONICS,
                 strength: float = 1.0, joints: Joints | None = None) -> Drive:
    """The drive for preset `name` on these modes (ModeInfo-like: .part, .kind, .layer); `strength`
    scales every peak (1 is the preset as designed). With the letter's `joints` (its basis's
    `joints()`), the parts' turns and shifts keep every joint together (`Joints.keep_together`)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    if harmonics < 3:
        raise ValueError(f"the presets use harmonics 1-3; got H = {harmonics}")
    group, groups = phase_groups(modes)
    parts = [g for g in groups if g != "whole"]
    amplitudes = np.zeros((len(modes), harmonics))
    phases = np.zeros(len(groups))

    def peak(kind_or_layer, k, share):
        for m, mode in enumerate(modes):
            if kind_or_layer in (mode.kind, mode.layer):
                amplitudes[m, k - 1] = amplitude_for_peak(strength * share, a_max, harmonics)

    def part_phases(of_part):
        for g, name_ in enumerate(groups):
            if name_ != "whole":
                phases[g] = of_part(parts.index(name_))

    if name == "sway":
        peak("rotate", 1, 0.12)
        peak("move_x", 1, 0.1)
        peak("whole", 1, 0.15)
    elif name == "flap":
        peak("rotate", 1, 0.2)
        part_phases(lambda r: np.pi * (r % 2))
    elif name == "wave":
        peak("rotate", 1, 0.1)
        peak("flex1", 1, 0.15)
        peak("whole", 1, 0.1)
        part_phases(lambda r: -2 * np.pi * r / len(parts))
    elif name == "jiggle":
        peak("flex1", 2, 0.1)
        peak("flex2", 3, 0.08)
        peak("whole", 3, 0.08)
        part_phases(lambda r: 2.39996 * r)  # the golden angle: no two parts in step
    elif name == "breathe":
        peak("flex1", 1, 0.15)
        peak("whole", 1, 0.12)
    else:  # gait
        rng = np.random.default_rng(seed)
        k = np.arange(1, harmonics + 1)
        share = strength * np.array([GAIT_SCALE[m.layer] for m in modes])[:, None] / k[None, :] ** 2
        amplitudes = rng.normal(0.0, 1.0, amplitudes.shape) * a_max * np.sqrt(harmonics) * share
        phases = rng.uniform(-np.pi, np.pi, len(groups))
    if joints is not None:
        amplitudes = joints.keep_together(amplitudes, phases[group])
    return Drive(amplitudes, phases, group, a_max=a_max)
