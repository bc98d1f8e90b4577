"""The strike: the letter struck, ringing down at its own pitches ("strike a chord", literally).

An impulse at frame f_s sets every mode ringing as a damped oscillator of its own eigenvalue λ_m
(the FEM problem K φ = λ M φ the mode was solved from), with the same damping ratio ζ for all:

    α_m(f) = a_m · Σ_s exp(−d_m τ_s) · sin(w_m τ_s),   τ_s = max(f − f_s, 0)  (frames)

    w_m = 2π · pitch · √(λ_m / λ_0) / fps        the ring, radians per frame
    d_m = ζ · w_m / √(1 − ζ²)                     its decay: exp(−ζ ω_m τ), ω_m the undamped rate

λ_0 is the softest eigenvalue of the letter, which rings at `pitch` (Hz: what the eye sees, the
damped ring); every other mode rings at √(λ_m / λ_0) times it, so the ratios are the letter's own.
Re-strikes superpose: each strike adds the same ring from its frame on.

Which modes ring. The whole-letter mode and each part's localized bends (flex1, flex2) are true
eigenmodes and ring. The closed-form rigid modes (each part's moves and turn) have no eigenvalue:
they are not zero-energy one by one, only their sum over the parts is rigid, so played alone at
pitches of their own they would pull the joints apart; and the letter's free rigid motion (zero
eigenvalue) would not ring at all, only drift. They stay at rest. Rings faster than SHOWN of the
frame rate (fps / 4: four frames a cycle) are left out: the frames would alias them into a slower
flicker that is not the letter's pitch; the pitch itself must lie below that.

Each mode's size: an equal impulse J on every mode (unit modal mass: the modes are mass-normalized)
rings at J / ω, so a_m ∝ 1 / w_m: the softest swings furthest, the stiff bends quiver. At strength
1 the softest mode's ring is STRIKE_PEAK of a_max; the whole strike is then played smaller by one
factor, if need be, so that no slider is asked for more than its range holds (A_MAX_LIMIT) and
the strokes as drawn stay within the width bar (`presets.bar_factor`). Held parts: with every
mode ringing at its own pitch, each mode is its own time-function group of `Hold.project`, so a
mode that moves a held core is left out whole.

In Blender a mode's driver is `a·(exp(−d·max(frame−f,0))·sin(w·max(frame−f,0)) + …)`, one term of
about 75 characters per strike: three strikes fit Blender's 255 characters (the count is checked
and a longer list refused with how many fit); a bake keys any number. The motion lasts until the
slowest ring has decayed to RING_DOWN after the last strike: that is what Bake keys.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .expression import MAX_EXPRESSION, checked, number, signed
from .hold import Hold
from .keys import span_frames
from .periodic import A_MAX
from .presets import bar_factor
from .timeline import A_MAX_LIMIT

STRIKE_PEAK = 0.25  # the softest mode's ring at strength 1, of a_max: a strike plainly seen, strokes well within the bar
SHOWN = 0.25  # of the frame rate: faster rings are left out (fewer than four frames a cycle)
RING_DOWN = 0.01  # the strike ends when its slowest ring has decayed to this share
MAX_DAMPING = 0.9  # damping ratios at and above 1 do not ring at all


def strike_frames(text: str) -> tuple[int, ...]:
    """The frames of a list like "1, 49, 97" (commas or spaces), in order; ValueError naming what is
    wrong and how to write it."""
    words = [w for w in re.split(r"[,\s;]+", text.strip()) if w]
    example = "write whole frame numbers separated by commas, like 1, 49, 97"
    if not words:
        raise ValueError(f"Strike frames are empty: {example}")
    bad = [w for w in words if not re.fullmatch(r"[+-]?\d+", w)]
    if bad:
        raise ValueError(f"Strike frames: {bad[0]!r} is not a whole frame number; {example}")
    frames = sorted(int(w) for w in words)
    twice = sorted({f for f in frames if frames.count(f) > 1})
    if twice:
        raise ValueError(f"Strike frames: frame {twice[0]} is struck twice; list each frame once "
                         "(raise the Strength for a harder strike)")
    return tuple(frames)


def ring_rates(eigenvalues, pitch: float, damping: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Each mode's ring w (rad per frame) and decay d (per frame), zero for a mode that stays at rest:
    no eigenvalue (the rigid modes), or a ring faster than SHOWN of the frame rate."""
    lam = np.asarray(eigenvalues, float)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"the frame rate must be positive, got {fps}")
    if not (np.isfinite(pitch) and 0 < pitch <= SHOWN * fps):
        raise ValueError(f"a pitch of {pitch:g} Hz cannot be seen at {fps:g} frames per second: choose a pitch "
                         f"above 0 and at most {SHOWN * fps:g} Hz (four frames a cycle), or raise the frame rate")
    if not (np.isfinite(damping) and 0 < damping <= MAX_DAMPING):
        raise ValueError(f"a damping ratio of {damping:g} does not ring down: choose one above 0 (0 rings for "
                         f"ever) and at most {MAX_DAMPING:g} (1 and above do not ring at all)")
    rings = np.isfinite(lam) & (lam > 0)
    if not rings.any():
        raise ValueError("none of these modes has an eigenvalue to ring at; compute the modes again")
    hz = np.zeros(len(lam))
    hz[rings] = pitch * np.sqrt(lam[rings] / lam[rings].min())
    w = np.where(rings & (hz <= SHOWN * fps), 2 * np.pi * hz / fps, 0.0)
    return w, damping / np.sqrt(1 - damping ** 2) * w


@dataclass(frozen=True, eq=False)
class Strike:
    """Strikes on a timeline (`drive.keys.Motion`): every mode's ring from each strike frame on,
    played once; the motion ends when the slowest ring has died down to RING_DOWN."""
    amplitudes: np.ndarray  # (n_modes,) px: a_m, 0 for a mode at rest
    rates: np.ndarray  # (n_modes,) w_m, radians per frame
    decays: np.ndarray  # (n_modes,) d_m, per frame
    strikes: tuple[float, ...]  # the strike frames, in order
    loops = False

    def __post_init__(self):
        if not self.strikes or list(self.strikes) != sorted(self.strikes) or not np.all(np.isfinite(self.strikes)):
            raise ValueError(f"a strike needs finite strike frames in order, got {self.strikes}")

    @property
    def first_frame(self) -> float:
        return float(self.strikes[0])

    @property
    def length(self) -> float:
        playing = (self.amplitudes != 0) & (self.decays > 0)
        ring_down = np.log(1 / RING_DOWN) / self.decays[playing].min() if playing.any() else 0.0
        return float(self.strikes[-1] - self.strikes[0] + ring_down)

    def alpha(self, frames) -> np.ndarray:
        tau = np.maximum(np.asarray(frames, float)[:, None] - np.asarray(self.strikes, float)[None, :], 0.0)
        ring = np.exp(-self.decays * tau[..., None]) * np.sin(self.rates * tau[..., None])  # (F, S, n_modes)
        return self.amplitudes * ring.sum(axis=1)

    def expression(self, mode: int, scale: float = 1.0) -> str:
        a = self.amplitudes[mode] * scale
        if a == 0.0:
            return "0"
        text = self._written(mode, a, self.strikes)
        if len(text) > MAX_EXPRESSION:
            fit = max((k for k in range(len(self.strikes)) if len(self._written(mode, a, self.strikes[:k])) <=
                       MAX_EXPRESSION), default=0)
            checked(text, f"mode {mode}", f"{len(self.strikes)} strikes do not fit, {fit} do: strike at most {fit} "
                    "times, or Bake the strikes to keyframes (which take any number)")
        return text

    def _written(self, mode: int, a: float, strikes) -> str:
        def after(f):
            return f"max(frame{signed(-f)},0)" if f else "max(frame,0)"

        d, w = self.decays[mode], self.rates[mode]
        terms = "+".join(f"exp({number(-d)}*{after(f)})*sin({number(w)}*{after(f)})" for f in strikes)
        return f"{number(a)}*({terms})"


def strike(modes, strikes, pitch: float, damping: float, fps: float, strength: float = 1.0,
           hold: Hold | None = None, check=None) -> Strike:
    """The letter struck on `strikes` (frames) with modes (ModeInfo-like: .eigenvalue) ringing from
    `pitch` Hz at `fps` frames per second with damping ratio `damping`; `strength` scales every
    ring (1: the softest at STRIKE_PEAK of a_max). With a `hold`, modes that move its parts stay at
    rest; with the curve's `check` (a StrokeCheck), the drawn strokes stay within the width bar."""
    if not (np.isfinite(strength) and strength >= 0):
        raise ValueError(f"the strike's strength must be 0 or more, got {strength}")
    rates, decays = ring_rates([m.eigenvalue for m in modes], pitch, damping, fps)
    ringing = rates > 0
    amplitudes = np.zeros(len(modes))
    amplitudes[ringing] = strength * STRIKE_PEAK * A_MAX * rates[ringing].min() / rates[ringing]  # J / ω
    if hold is not None:
        amplitudes = hold.project(amplitudes, np.arange(len(modes)))
    struck = Strike(amplitudes, rates, decays, tuple(float(f) for f in strikes))
    alpha = struck.alpha(span_frames(struck))
    reach = np.abs(alpha).max(initial=0.0)
    factor = min(1.0, A_MAX_LIMIT / reach) if reach > 0 else 1.0
    if check is not None and reach > 0:
        factor *= bar_factor(check, lambda f: factor * f * alpha)
    return Strike(amplitudes * factor, rates, decays, struck.strikes) if factor != 1.0 else struck
