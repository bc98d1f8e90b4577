"""Real turns: a part's rigid turn played as a rotation, not its linearization.

A part's rotate mode is its blend weight times a turn about its hinge p, J(x − p) per radian, at
`rate` radians per px of α: played linearly, a point driven to 90° lands √2·r… from the hinge,
lengthened rather than turned. The real turn of the same weighted part is

    u(x) = w(x) · [ (cos θ − 1)(x − p) + sin θ · J(x − p) ],   θ = rate · α,

so the rotate key plays sin θ / rate (exactly the mode as it is, in α's units) and one more key per
turned mode, its *turn key*, holds the pull towards the hinge of a half turn, w·(−2)(x − p), played
at (1 − cos θ) / 2 ∈ [0, 1]. Since w(x)(x − p) = −J · w(x) J(x − p), that key is the rotate key's
own displacement turned by −90° and scaled, at every point and handle alike (the curve's handles
move by a linear map of the field, which commutes with J): nothing is solved again, in Blender or
in the backend. Where w = 1 a part turns exactly (its edges keep their lengths at any angle);
across its joint band it blends into its neighbour.

A separate piece (the dot of i, an accent) has no joint to tear, so it may *spin*: whole turns
added over the motion's length, θ = rate · α + 2π n (frame − first) / length, seamless in a loop.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..modes.joints import rigid_motion
from .expression import number, signed, since

TURN_KEY = "turn"  # a turned mode's second key: "<mode key>.turn"


def turn_rates(vertices, weights, fields, modes, part_names) -> np.ndarray:
    """Radians per px of α of every rotate mode (n_modes,), 0 for the others: the turn its field
    makes where its part is rigid (read back like the joints read it)."""
    rates = np.zeros(len(modes))
    for m, mode in enumerate(modes):
        if mode.layer == "rigid" and mode.kind == "rotate":
            weight = np.asarray(weights)[list(part_names).index(mode.part)]
            rates[m] = rigid_motion(np.asarray(fields)[:, m], np.asarray(vertices, float), weight)[2]
    return rates


def turn_offsets(rotate_offsets: np.ndarray, rate: float, unit: float, y_up: bool = False) -> np.ndarray:
    """A turn key's offsets from rest (…, 2): the pull of a half turn, from the rotate key's
    offsets (its displacement at α = `unit`): (2 / (rate · unit)) · J · offsets. `rate` is the
    canvas's (y down, as `turn_rates` reads it); in a y-up frame (Blender's, the font's) the same
    turn runs the other way round, so J changes sign there."""
    offsets = np.asarray(rotate_offsets, float)
    sign = -1.0 if y_up else 1.0
    return (sign * 2.0 / (rate * unit)) * np.stack([-offsets[..., 1], offsets[..., 0]], axis=-1)


@dataclass(frozen=True)
class Turns:
    """Which rotate modes play as real turns, their rates, and the spins of separate pieces."""
    modes: tuple[int, ...]  # indices of the turned rotate modes
    rates: tuple[float, ...]  # radians per px of α, one per turned mode
    spins: tuple[int, ...] = field(default=())  # whole turns per motion length, one per turned mode (or none)

    def __post_init__(self):
        if len(self.rates) != len(self.modes) or (self.spins and len(self.spins) != len(self.modes)):
            raise ValueError("a turn needs one rate (and one spin, if any) per turned mode")
        if not all(np.isfinite(r) and r != 0 for r in self.rates):
            raise ValueError("every turned mode needs a finite, non-zero rate: is it a rotate mode?")
        if any(int(s) != s for s in self.spins):
            raise ValueError("spins are whole turns (a fraction would not come round seamlessly)")

    def spin(self, i: int) -> int:
        return int(self.spins[i]) if self.spins else 0

    def angles(self, motion, frames, alpha=None) -> np.ndarray:
        """θ (len(frames), n_turned) of every turned mode under `motion` (a `keys.Motion`)."""
        alpha = motion.alpha(frames) if alpha is None else alpha
        angle = alpha[:, list(self.modes)] * np.asarray(self.rates)[None]
        if self.spins:
            progress = (np.asarray(frames, float) - motion.first_frame) / motion.length
            angle = angle + 2 * np.pi * np.asarray(self.spins, float)[None] * progress[:, None]
        return angle

    def angle_expression(self, motion, i: int) -> str:
        """θ of turned mode i as a simple expression of `frame`."""
        text = motion.expression(self.modes[i], scale=self.rates[i])
        n = self.spin(i)
        if n:
            text += f"{signed(2 * np.pi * n / motion.length)}*{since(motion.first_frame)}"
        return text

    def reach(self, i: int, unit: float) -> float:
        """The rotate key's largest slider value under a turn: 1 / (rate · unit)."""
        return 1.0 / abs(self.rates[i] * unit)

    @staticmethod
    def key_values(angle: np.ndarray, rate: float, unit: float) -> tuple[np.ndarray, np.ndarray]:
        """(rotate key, turn key) slider values at angles θ."""
        return np.sin(angle) / (rate * unit), 0.5 - 0.5 * np.cos(angle)

    @staticmethod
    def key_expressions(angle: str, rate: float, unit: float) -> tuple[str, str]:
        return f"{number(1.0 / (rate * unit))}*sin({angle})", f"0.5-0.5*cos({angle})"
