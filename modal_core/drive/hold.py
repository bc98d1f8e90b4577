"""Held parts: a projection of the drive that keeps chosen parts still while the others move.

The paper's limit: "an F signpost swings its sign but carries the post along with it". A part is
held when every point of its *core* (where its blend weight is at least HOLD_CORE; below that is
its joint band, where it must give a little for the free parts to turn) stays where it is.

Modes that share one time function (a periodic drive's phase group, a once-drive's pose ramp) can
cancel each other, so the constraint is a projection within each such group, never a penalty:
in a group's amplitude space (n modes), the held cores' displacement is ‖C a‖ (C: the modes'
displacement of the core's control points, read as an RMS over them) and the motion's own size
is ‖a‖_G (G = ΦᵀΦ / K, the RMS over all K control points: what the shape keys play, so the
curve's smoothing along the outline is counted). The generalized eigenvectors of CᵀC v = σ² G v split
the group into directions that move the cores by more than HOLD_TOLERANCE of their own size
(σ > HOLD_TOLERANCE: the held part's own modes, the whole-letter bend) and the ones that move them
less (the free parts' hinges and bends, whose blend tails barely reach the cores). The projection
removes the first kind, G-orthogonally, and keeps the second exactly: a part's free motion is
untouched, and no amplitudes the optimizer or a designer chooses can move a held core by more
than HOLD_TOLERANCE of their motion's size.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg


HOLD_CORE = 0.9  # a held part's blend weight at and above which its points keep still
HOLD_TOLERANCE = 0.02  # core RMS per letter RMS a kept direction may have (the free parts' blend tails)


@dataclass(frozen=True)
class Hold:
    """The held cores' displacement per mode: ‖footprint @ a‖ is their RMS displacement for
    amplitudes a; `gram` the modes' inner products over every control point (a·gram·a the RMS²)."""
    footprint: np.ndarray  # (R, n_modes)
    gram: np.ndarray  # (n_modes, n_modes)
    held: tuple[str, ...] = ()  # the held parts' names (their rigid modes are what the joints hinge on)

    def projection(self, groups) -> np.ndarray:
        """P (n_modes, n_modes), block-diagonal over `groups` (each mode's time-function group): P @ a
        keeps the directions of every group that leave the held cores still."""
        groups = np.asarray(groups)
        n = len(groups)
        P = np.eye(n)
        for g in np.unique(groups):
            members = np.flatnonzero(groups == g)
            c = self.footprint[:, members]
            G = self.gram[np.ix_(members, members)]
            values, vectors = scipy.linalg.eigh(c.T @ c, G + 1e-12 * np.trace(G) * np.eye(len(members)))
            moving = vectors[:, values > HOLD_TOLERANCE ** 2]  # G-orthonormal
            P[np.ix_(members, members)] -= moving @ moving.T @ G
        # what the projection takes away entirely is zero, not round-off (a still driver, no term)
        P[np.abs(P) < 1e-12] = 0.0
        return P

    def project(self, values, groups) -> np.ndarray:
        """`values` (n_modes, ...) — amplitudes per harmonic, a pose — with the held cores kept still."""
        values = np.asarray(values, float)
        out = self.projection(groups) @ values.reshape(len(values), -1)
        out[np.abs(out) < 1e-12 * max(np.abs(values).max(initial=0.0), 1e-300)] = 0.0
        return out.reshape(values.shape)


def hold_of(displacements, core, held=()) -> Hold | None:
    """The hold of the points in `core` (K,) for modes that move K points by `displacements`
    (K, 2, n_modes) per unit α — the curve's control points, as its shape keys play them. None
    when no point is held."""
    core = np.asarray(core, bool)
    if not core.any():
        return None
    d = np.asarray(displacements, float)
    footprint = d[core].reshape(-1, d.shape[2]) / np.sqrt(core.sum())
    every = d.reshape(-1, d.shape[2])
    return Hold(footprint, every.T @ every / len(d), tuple(held))


def held_core(point_weights, part_names, held) -> np.ndarray:
    """Which of K points lie in a held part's core: `point_weights` (P, K), each part's blend weight
    at each point; `held`, part names."""
    unknown = [name for name in held if name not in part_names]
    if unknown:
        raise ValueError(f"cannot hold {', '.join(map(repr, unknown))}: the letter's parts are "
                         f"{', '.join(part_names)}")
    core = np.zeros(np.shape(point_weights)[1], bool)
    for name in held:
        core |= np.asarray(point_weights)[list(part_names).index(name)] >= HOLD_CORE
    return core
