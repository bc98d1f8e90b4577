"""Where a letter's parts meet, and the part motions that keep them together there.

Each part's rigid modes turn it about its own pivot. Two parts that move apart where they are
joined strain the joint: a W's middle apex pinches to half its width when its inner strokes flap
against each other, and a part joined at both ends (an A's leg, R's bowl) that turns on its own
tears one joint or the other. `Joints` holds, for every joint, how far each rigid mode moves the
two parts apart there per unit α; `keep_together` projects a drive's rigid amplitudes onto the
ones that move no joint apart at any instant of the loop. What is left is articulation a hinge
allows: a part joined once swings about its joint, parts in step move together, and a part held
at both ends by neighbours moving out of step keeps still (its bend modes still play).

Measured on the bank (420 clips, `python -m modal_core.metrics.smoothness_report --no-modes`):
see the README's smoothness section.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ..geometry.outline import GLYPH_HEIGHT
from ..geometry.parts import mesh_pieces
from .fem import lumped_vertex_area

JOINT_CORE = 0.25  # a joint is where w_p·w_q is above this share of its peak
MIN_JOINT_VERTICES = 3
JUNCTION_RADIUS = 0.2  # of the glyph height: joints this close are one junction (K's three parts meet at one point)
RIGID_FIT_WEIGHT = 0.3  # a part's rigid mode is read back as a rigid motion where its blend weight exceeds this
# The constraint takes motion away; what is left is scaled back up towards the rigid amplitudes'
# size before, by at most this, so a preset still moves about as far (bank Articulated 4.58 % of the
# radius, 4.81 unconstrained; 4.53 at 1.5, 4.2 without)
MAX_RESTORE = 2.0


@dataclass(frozen=True)
class Joints:
    points: np.ndarray  # (J, 2) canvas px, one per joint
    parts: np.ndarray  # (J, 2) the two part indices joined there
    separation: np.ndarray  # (2J, n_modes) how far each mode moves the two parts apart there, per unit α

    def keep_together(self, amplitudes: np.ndarray, mode_phases: np.ndarray, still=None) -> np.ndarray:
        """The rigid amplitudes (n_modes, H) nearest `amplitudes` that keep every joint together at
        every time, the modes' phases (n_modes,) unchanged; other modes' amplitudes as given. Modes
        marked `still` (n_modes,) — a held part's — stay as given and the others hinge on them.

        A mode plays a_mk sin(2πkt + φ_m), so the separation vanishes at every t exactly when, per
        harmonic, both Σ_m S_m a_mk cos φ_m and Σ_m S_m a_mk sin φ_m do: two linear constraints on
        each harmonic's column of amplitudes, and the projection onto their null space.
        """
        rigid = np.any(self.separation != 0, axis=0)
        if still is not None:
            rigid &= ~np.asarray(still, bool)
        if not len(self.points) or not rigid.any():
            return amplitudes
        s = self.separation[:, rigid]
        phase = mode_phases[rigid]
        c = np.vstack([s * np.cos(phase)[None], s * np.sin(phase)[None]])
        keep = np.eye(rigid.sum()) - np.linalg.pinv(c, rcond=1e-8) @ c
        out = np.array(amplitudes, float)
        before = np.linalg.norm(out[rigid])
        out[rigid] = keep @ out[rigid]
        after = np.linalg.norm(out[rigid])
        if after > 1e-12 * max(before, 1e-300):
            out[rigid] *= min(before / after, MAX_RESTORE)
        # what the projection took away entirely is zero, not round-off (a still driver, no term)
        out[rigid] = np.where(np.abs(out[rigid]) < 1e-12 * max(before, 1e-300), 0.0, out[rigid])
        return out


def _joint_points(vertices, triangles, weights) -> tuple[list[tuple[int, int]], list[np.ndarray]]:
    """Each connected band where two parts blend (an R's bowl meets its stem twice: two joints)."""
    area = lumped_vertex_area(vertices, triangles)
    edges = np.vstack([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    # parts that touch: an edge between vertices of each (the blend's tails reach every part)
    label = weights.argmax(axis=0)[edges]
    touching = set(map(tuple, np.sort(label[label[:, 0] != label[:, 1]], axis=1).tolist()))
    pairs, points = [], []
    for p, q in sorted(touching):
        both = weights[p] * weights[q]
        inside = both > JOINT_CORE * both.max()
        piece = mesh_pieces(triangles, len(vertices), inside)
        for c in np.unique(piece[inside]):
            band = np.flatnonzero(inside & (piece == c))
            if len(band) >= MIN_JOINT_VERTICES:
                mass = both[band] * area[band]
                pairs.append((p, q))
                points.append(mass @ vertices[band] / mass.sum())
    # joints of one junction are one hinge point: three parts pinned pairwise at three nearby
    # points would be a rigid triangle and could not articulate at all
    if points:
        at = np.array(points)
        near = np.linalg.norm(at[:, None] - at[None], axis=-1) < JUNCTION_RADIUS * GLYPH_HEIGHT
        points = [at[row].mean(axis=0) for row in near]
    return pairs, points


def rigid_motion(field: np.ndarray, vertices: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """(vx, vy, ω) about the origin of a part's rigid mode (its rigid field times its blend weight)."""
    where = weight > RIGID_FIT_WEIGHT
    x = vertices[where]
    basis = np.zeros((2 * len(x), 3))
    basis[0::2, 0], basis[1::2, 1] = 1.0, 1.0
    basis[0::2, 2], basis[1::2, 2] = -x[:, 1], x[:, 0]
    return np.linalg.lstsq(basis, (field.reshape(-1, 2)[where] / weight[where, None]).ravel(), rcond=None)[0]


def find_joints(vertices, triangles, weights, fields, modes, part_names) -> Joints:
    """The joints of a letter's parts: mesh `vertices` (N, 2) and `triangles`, blend `weights`
    (P, N), the mode `fields` (2N, n_modes) and their `modes` (.part, .layer)."""
    vertices, weights = np.asarray(vertices, float), np.asarray(weights, float)
    pairs, points = _joint_points(vertices, np.asarray(triangles), weights)
    separation = np.zeros((2 * len(points), len(modes)))
    for m, mode in enumerate(modes):
        if mode.layer != "rigid":
            continue
        r = list(part_names).index(mode.part)
        vx, vy, turn = rigid_motion(np.asarray(fields)[:, m], vertices, weights[r])
        for j, ((p, q), h) in enumerate(zip(pairs, points)):
            if r in (p, q):
                sign = 1.0 if r == p else -1.0
                separation[2 * j:2 * j + 2, m] = sign * np.array([vx - turn * h[1], vy + turn * h[0]])
    return Joints(np.reshape(points, (-1, 2)), np.reshape(pairs, (-1, 2)).astype(int), separation)
