"""The periodic modal drive (paper §3.2.4, Eq. 4) and its form as a Blender simple expression.

    α_m(t) = a_max · tanh( Σ_{k=1..H} A_mk · sin(2π k f t + φ_{r(m)}) / (a_max · √H) ),  t ∈ [0, 1)

Integer harmonics of the loop (and an integer speed f) make every coefficient exactly periodic,
so the loop is seamless. One phase per part, shared by its rigid and local modes; the
whole-letter mode has a phase of its own.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .expression import EXPRESSION_DIGITS, checked, number, signed, since

A_MAX = 20.7  # px on the 320 px canvas
HARMONICS = 3
FRAMES_PER_LOOP = 16


@dataclass
class Drive:
    amplitudes: np.ndarray  # (n_modes, H) in px
    phases: np.ndarray  # (n_groups,) radians
    phase_group: np.ndarray  # (n_modes,) index into phases
    a_max: float = A_MAX
    speed: int = 1

    def __post_init__(self):
        self.amplitudes = np.asarray(self.amplitudes, float)
        self.phases = np.asarray(self.phases, float)
        self.phase_group = np.asarray(self.phase_group, int)
        if self.amplitudes.ndim != 2 or len(self.phase_group) != len(self.amplitudes):
            raise ValueError(f"amplitudes must be (n_modes, H) with one phase group per mode; got "
                             f"{self.amplitudes.shape} and {self.phase_group.shape}")
        if self.phase_group.min(initial=0) < 0 or self.phase_group.max(initial=0) >= len(self.phases):
            raise ValueError("a mode's phase group points outside the phases")
        if not (np.all(np.isfinite(self.amplitudes)) and np.all(np.isfinite(self.phases))):
            raise ValueError("the drive has non-finite amplitudes or phases")
        if self.a_max <= 0 or int(self.speed) != self.speed or self.speed < 1:
            raise ValueError("a_max must be positive and the speed a whole number ≥ 1 (the loop stays seamless)")

    @property
    def harmonics(self) -> int:
        return self.amplitudes.shape[1]

    def coefficients(self, t) -> np.ndarray:
        """α (len(t), n_modes) at loop times t (fractions of the loop)."""
        t = np.atleast_1d(np.asarray(t, float))
        k = np.arange(1, self.harmonics + 1)
        angle = 2 * np.pi * self.speed * k[None, None, :] * t[:, None, None] + self.phases[self.phase_group][None, :, None]
        raw = (self.amplitudes[None] * np.sin(angle)).sum(axis=2)
        return self.a_max * np.tanh(raw / (self.a_max * np.sqrt(self.harmonics)))

    def loop_times(self, frames: int = FRAMES_PER_LOOP) -> np.ndarray:
        return np.arange(frames) / frames

    def simple_expression(self, mode: int, start_frame: float, loop_frames: float, scale: float = 1.0,
                          digits: int = EXPRESSION_DIGITS, time: str | None = None) -> str:
        """scale · α_mode as a Blender *simple expression* of `frame` (no Python needed to play it),
        its amplitudes and phase to `digits` significant digits (rates and the start frame always to
        full precision: their rounding grows with the frames played);
        `time` is the frames since the start as the expression reads them (a shared driver
        variable), `since(start_frame)` unless given.

        tanh is outside Blender's simple-expression set, so tanh(x) = 2 / (1 + exp(-2x)) − 1; zero
        terms are left out, so three harmonics stay far inside Blender's 255-character limit.
        """
        time = since(start_frame) if time is None else time
        terms = []
        for k in range(1, self.harmonics + 1):
            a = self.amplitudes[mode, k - 1] / (self.a_max * np.sqrt(self.harmonics))
            if a == 0.0:
                continue
            w = 2 * np.pi * self.speed * k / loop_frames
            phase = (self.phases[self.phase_group[mode]] + np.pi) % (2 * np.pi) - np.pi
            terms.append(f"{number(a, digits)}*sin({number(w)}*{time}{signed(phase, digits)})")
        x = "+".join(terms).replace("+-", "-") if terms else "0"
        return checked(f"{number(self.a_max * scale, digits)}*(2/(1+exp(-2*({x})))-1)", f"mode {mode}",
                       f"use at most {self.harmonics} harmonics with a start frame under 1e9")

    def on_timeline(self, start_frame: float, loop_frames: float) -> "Loop":
        return Loop(self, start_frame, loop_frames)


@dataclass(frozen=True)
class Loop:
    """The periodic drive on a timeline (`drive.keys.Motion`): one loop of `loop_frames` frames
    from `first_frame`, repeating for ever."""
    drive: Drive
    first_frame: float
    length: float
    loops = True

    def alpha(self, frames) -> np.ndarray:
        return self.drive.coefficients((np.asarray(frames, float) - self.first_frame) / self.length)

    def expression(self, mode: int, scale: float = 1.0) -> str:
        return self.drive.simple_expression(mode, self.first_frame, self.length, scale)


def phase_groups(modes) -> tuple[np.ndarray, list[str]]:
    """Map every mode to its part's phase (and the whole-letter mode to its own)."""
    names: list[str] = []
    group = []
    for m in modes:
        if m.part not in names:
            names.append(m.part)
        group.append(names.index(m.part))
    return np.asarray(group), names


def still_drive(modes, harmonics: int = HARMONICS) -> Drive:
    group, names = phase_groups(modes)
    return Drive(np.zeros((len(modes), harmonics)), np.zeros(len(names)), group)
