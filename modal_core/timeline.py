"""The drive on a timeline of frames, in the units of a shape-key slider.

Blender caps a shape key's slider at ±10 and clamps driven values to the slider's range, while α
lives in canvas px (a_max = 20.7). So a shape key holds the displacement of α = KEY_UNIT px and its
value is α / KEY_UNIT. The drive is linear in (amplitudes, a_max) together —
(a_max/u)·tanh(Σ (A/u) sin(·) / ((a_max/u)√H)) = α/u — so the same `Drive` code, scaled, gives the
slider values and their driver expressions; nothing is re-derived.
"""
from __future__ import annotations

import numpy as np

from .drive import A_MAX, Drive

KEY_UNIT = A_MAX  # px of α at slider value 1: a slider at ±1 is the drive's saturation
SLIDER_LIMIT = 2.0  # sliders run over ±2 units; a_max may go up to KEY_UNIT · SLIDER_LIMIT


def in_slider_units(drive: Drive, unit: float = KEY_UNIT) -> Drive:
    """The same motion with α measured in slider units."""
    return Drive(drive.amplitudes / unit, drive.phases, drive.phase_group, drive.a_max / unit, drive.speed)


def loop_time(frames, start_frame: float, loop_frames: float) -> np.ndarray:
    """Frames → loop time t (fractions of the loop; 0 at the start frame)."""
    return (np.asarray(frames, float) - start_frame) / loop_frames


def slider_values(drive: Drive, frames, start_frame: float, loop_frames: float, unit: float = KEY_UNIT) -> np.ndarray:
    """Every mode's slider value (len(frames), n_modes) at those frames."""
    return in_slider_units(drive, unit).coefficients(loop_time(frames, start_frame, loop_frames))


def slider_expressions(drive: Drive, start_frame: float, loop_frames: float, unit: float = KEY_UNIT) -> list[str]:
    """Every mode's slider value as a Blender simple expression of `frame`."""
    scaled = in_slider_units(drive, unit)
    return [scaled.simple_expression(m, start_frame, loop_frames) for m in range(len(drive.amplitudes))]


def loop_frames_closed(start_frame: int, loop_frames: int) -> np.ndarray:
    """The frames a baked loop keys: one loop and its closing frame, which repeats the first."""
    return np.arange(start_frame, start_frame + loop_frames + 1)
