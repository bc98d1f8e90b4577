"""The drive on a timeline of frames, in the units of a shape-key slider.

α lives in canvas px (a_max = 20.7) and every mode has unit RMS over the letter, so α alone says
little about how far a mode moves the outline: a part's mode moves its part far more than a
whole-letter one. So each mode's shape key holds its displacement at α = its own key unit, the α
at which the mode's farthest-moving outline point travels KEY_REACH (8 % of the glyph's height):
every slider at 1 is a strong but tasteful pose of the same size, and its value is α / unit.
Blender caps a slider at ±10 and clamps driven values to the slider's range, so a unit is never
below A_MAX_LIMIT / SLIDER_CAP (the drive can always reach its a_max) and each slider's range
covers what the drive can reach. The drive is linear in (amplitudes, a_max) together, so the
same `Drive` code, scaled per mode, gives slider values and their driver expressions.
"""
from __future__ import annotations

import numpy as np

from ..geometry.outline import GLYPH_HEIGHT
from .periodic import A_MAX, Drive

KEY_REACH = 0.08 * GLYPH_HEIGHT  # canvas px that a mode's farthest point travels at slider 1
A_MAX_LIMIT = A_MAX  # the largest a_max a Blender drive may use (px of α)
SLIDER_CAP = 10.0  # Blender's own bound on a shape key's slider
SLIDER_LIMIT = 2.0  # every slider reaches at least ±2 poses


def key_units(reach: np.ndarray) -> np.ndarray:
    """Px of α per slider unit for modes whose farthest outline point moves `reach` canvas px per px of α."""
    return np.maximum(KEY_REACH / np.maximum(np.asarray(reach, float), 1e-300), A_MAX_LIMIT / SLIDER_CAP)


def slider_ranges(units: np.ndarray) -> np.ndarray:
    """Each slider's ±range: at least SLIDER_LIMIT, and all a drive up to A_MAX_LIMIT reaches."""
    return np.minimum(SLIDER_CAP, np.maximum(SLIDER_LIMIT, A_MAX_LIMIT / np.asarray(units, float)))


def loop_time(frames, start_frame: float, loop_frames: float) -> np.ndarray:
    """Frames → loop time t (fractions of the loop; 0 at the start frame)."""
    return (np.asarray(frames, float) - start_frame) / loop_frames


def slider_values(drive: Drive, frames, start_frame: float, loop_frames: float, units: np.ndarray) -> np.ndarray:
    """Every mode's slider value (len(frames), n_modes) at those frames."""
    return drive.coefficients(loop_time(frames, start_frame, loop_frames)) / np.asarray(units, float)[None, :]


def slider_expressions(drive: Drive, start_frame: float, loop_frames: float, units: np.ndarray) -> list[str]:
    """Every mode's slider value as a Blender simple expression of `frame`."""
    return [drive.simple_expression(m, start_frame, loop_frames, scale=1.0 / unit) for m, unit in enumerate(units)]


def loop_frames_closed(start_frame: int, loop_frames: int) -> np.ndarray:
    """The frames a baked loop keys: one loop and its closing frame, which repeats the first."""
    return np.arange(start_frame, start_frame + loop_frames + 1)
