"""The once-drive: an action over a set number of frames that may end in another pose than it
starts (the paper's "non-returning component in the drive").

    u = clamp((frame − first) / length, 0, 1)
    α_m(frame) = s_m + (e_m − s_m) · E(v) + env(u) · P_m(frame),   env(u) = sin²(π u) = (1 − cos 2πu) / 2

s and e are the start and end poses (α, px), E the easing of the ramp between them, v the ramp's
own progress (u, or for an act the second half of it: v = clamp(2u − 1, 0, 1)), and P the
periodic drive's motion (`periodic.Drive`) playing from the first frame. env vanishes with zero
slope at both ends, so the first frame is exactly the start pose, the last exactly the end pose,
the start pose holds before and the end pose after, and the motion swells in and out without a
kick. The actions are which poses the ramp joins:

- entrance: from a pose to rest, the motion playing on the way;
- exit: from rest to a pose, the motion playing on the way;
- act: rest, the motion, then the pose reached over the second half and held.

Each mode's α is one Blender simple expression of one shared driver variable, TIME: the frames
since the first frame, played once per letter (`keys.shared_variables`), so a frame number of
a million is written once, not in the ramp, the envelope and every harmonic. Even so, three
harmonics beside a ramp and an envelope pass Blender's 255 characters at the drives'
EXPRESSION_DIGITS (267 at worst), so a once-drive writes its amplitudes, phases and poses to
ONCE_DIGITS significant digits (227 at worst, 247 inside a real turn's sine): each off by 5e-6 of
itself moves α by < 2e-4 px at a_max. Rates and frames keep every digit: their rounding grows
with the frames played.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .expression import checked, number, signed
from .periodic import Drive

ONCE_DIGITS = 6
FRAME_DIGITS = 15  # the first frame, in the one place it is written: a stagger of 1/3 frame at frame 1e6
TIME = "t"  # the driver variable of the frames since the first frame

ACTIONS = {
    "ENTRANCE": "From the pose to rest, the motion playing on the way in",
    "EXIT": "From rest to the pose, the motion playing on the way out",
    "ACT": "Rest, the motion, then the pose over the second half, held",
}
EASINGS = {
    "LINEAR": "At a constant rate",
    "SMOOTH": "Slow at both ends (smoothstep)",
    "EASE_IN": "Slow out of the start, fast into the end",
    "EASE_OUT": "Fast out of the start, slow into the end",
}


def eased(v: np.ndarray, easing: str) -> np.ndarray:
    """E(v) on the ramp's progress v ∈ [0, 1]: 0 at 0, 1 at 1."""
    if easing == "LINEAR":
        return v
    if easing == "SMOOTH":
        return v * v * (3 - 2 * v)
    if easing == "EASE_IN":
        return v * v
    if easing == "EASE_OUT":
        return v * (2 - v)
    raise ValueError(f"unknown easing {easing!r}; choose one of {', '.join(EASINGS)}")


def action_poses(action: str, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) poses of an action on `pose` (α, px)."""
    if action not in ACTIONS:
        raise ValueError(f"unknown action {action!r}; choose one of {', '.join(ACTIONS)}")
    rest = np.zeros_like(pose)
    return (pose, rest) if action == "ENTRANCE" else (rest, pose)


@dataclass(frozen=True)
class Once:
    """A once-drive on a timeline (`drive.keys.Motion`): `length` frames from `first_frame`, then
    its end pose held."""
    motion: Drive  # the periodic part, one loop every `loop_frames` frames from the first frame
    start: np.ndarray  # α (n_modes,) px at the first frame and before
    end: np.ndarray  # α (n_modes,) px at the last frame and after
    first_frame: float
    length: float
    loop_frames: float
    easing: str = "SMOOTH"
    ramp_from: float = 0.0  # the fraction of the length at which the ramp from start to end begins
    loops = False

    def __post_init__(self):
        n = len(self.motion.amplitudes)
        for name in ("start", "end"):
            pose = np.asarray(getattr(self, name), float)
            if pose.shape != (n,) or not np.all(np.isfinite(pose)):
                raise ValueError(f"the {name} pose must be {n} finite α values (one per mode), got {pose.shape}")
            object.__setattr__(self, name, pose)
        if not (self.length > 0 and self.loop_frames > 0):
            raise ValueError(f"a once-drive needs a positive length and loop (frames), got {self.length} "
                             f"and {self.loop_frames}")
        if not 0 <= self.ramp_from < 1:
            raise ValueError(f"the ramp must begin within the action (0 ≤ ramp_from < 1), got {self.ramp_from}")
        eased(np.zeros(1), self.easing)  # the easing's name checked

    @classmethod
    def of_action(cls, action: str, motion: Drive, pose, first_frame: float, length: float, loop_frames: float,
                  easing: str = "SMOOTH") -> "Once":
        start, end = action_poses(action, np.asarray(pose, float))
        return cls(motion, start, end, first_frame, length, loop_frames, easing, 0.5 if action == "ACT" else 0.0)

    @property
    def ramp_first(self) -> float:
        return self.first_frame + self.ramp_from * self.length

    @property
    def last_frame(self) -> float:
        return self.first_frame + self.length

    def progress(self, frames) -> np.ndarray:
        return np.clip((np.asarray(frames, float) - self.first_frame) / self.length, 0.0, 1.0)

    def envelope(self, frames) -> np.ndarray:
        """sin²(π u), as (1 − cos 2πu) / 2: exactly 0 at both ends (cos 2π is 1 in floating point,
        sin π is not 0), so the poses before, at and after the ends are exactly the poses."""
        return 0.5 - 0.5 * np.cos(2 * np.pi * self.progress(frames))

    def ramp(self, frames) -> np.ndarray:
        """E(v) at `frames`: 0 up to the ramp's first frame, 1 from the last frame on."""
        ramp_length = self.last_frame - self.ramp_first
        return eased(np.clip((np.asarray(frames, float) - self.ramp_first) / ramp_length, 0.0, 1.0), self.easing)

    def alpha(self, frames) -> np.ndarray:
        frames = np.atleast_1d(np.asarray(frames, float))
        periodic = self.motion.coefficients((frames - self.first_frame) / self.loop_frames)
        return (self.start[None] + (self.end - self.start)[None] * self.ramp(frames)[:, None]
                + self.envelope(frames)[:, None] * periodic)

    # -- as a simple expression ------------------------------------------------------------------
    @property
    def variables(self) -> dict[str, str]:
        """The one driver variable every mode's expression reads: the frames since the first (written
        once, so to every digit a double holds)."""
        return {TIME: f"frame{signed(-self.first_frame, FRAME_DIGITS)}" if self.first_frame else "frame"}

    def _ramp_expression(self, low: float, high: float) -> str:
        """low + (high − low)·E as a simple expression of TIME ("" when it is 0 throughout)."""
        step = high - low
        a, span = number(self.ramp_from * self.length), number((1 - self.ramp_from) * self.length)
        if step == 0.0:
            return number(low, ONCE_DIGITS) if low else ""
        scale = (1 - self.ramp_from) * self.length
        if self.easing == "SMOOTH":
            ramp, base = f"{number(step, ONCE_DIGITS)}*smoothstep({a},{number(self.length)},{TIME})", low
        elif self.easing == "LINEAR":
            ramp, base = f"{number(step / scale, ONCE_DIGITS)}*clamp({TIME}{signed(-self.ramp_from * self.length)}" \
                         f",0,{span})", low
        elif self.easing == "EASE_IN":
            ramp, base = f"{number(step / scale ** 2, ONCE_DIGITS)}*pow(clamp({TIME}" \
                         f"{signed(-self.ramp_from * self.length)},0,{span}),2)", low
        else:  # EASE_OUT, from the end back: high − step·(1 − v)²
            ramp, base = f"{number(-step / scale ** 2, ONCE_DIGITS)}*pow(clamp({number(self.length)}-{TIME}" \
                         f",0,{span}),2)", high
        return f"{number(base, ONCE_DIGITS)}{signed_text(ramp)}" if base else ramp

    def expression(self, mode: int, scale: float = 1.0) -> str:
        """scale · α_mode as a simple expression of TIME (`variables`)."""
        text = self._ramp_expression(scale * self.start[mode], scale * self.end[mode])
        if np.any(self.motion.amplitudes[mode] != 0):
            envelope = f"pow(sin({number(np.pi / self.length, ONCE_DIGITS)}*clamp({TIME},0,{number(self.length)})),2)"
            periodic = self.motion.simple_expression(mode, 0.0, self.loop_frames, scale, ONCE_DIGITS, time=TIME)
            text += signed_text(f"{envelope}*{periodic}") if text else f"{envelope}*{periodic}"
        return checked(text or "0", f"mode {mode}", "play fewer harmonics in a once-drive")


def signed_text(term: str) -> str:
    """`term` added to an expression before it: "+term", or "-…" as it stands when it starts negative."""
    return term if term.startswith("-") else "+" + term
