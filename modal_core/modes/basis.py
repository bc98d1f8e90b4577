"""The hierarchical mode basis (paper §3.2): per-part rigid modes, the softest whole-letter mode,
per-part localized eigenmodes; mass-weighted Gram–Schmidt in that order; unit RMS.

Two forms of the same span. `fields` are the modes as solved: a part's hinge, the letter's
softest bend, a part's own softest bends, each smooth because it is an energy minimum; they are
what the sliders, presets and drivers play. `orthogonal_fields` are the paper's: each projected
off all modes before it. A projected mode keeps only its residue (1–40 % of it), which is stiff
and sits in the joint bands and at free tips, so played at unit size it shows lumps and notches;
the optimizer learns in coordinates orthogonal within each part (`amplitude_map`), and what it
learns is played on the solved modes.

Modes live on the coarse mesh's degrees of freedom ([x0, y0, x1, y1, ...], canvas px) and are
carried to any outline points by `ModalBasis.at_points`. The lumped mass has unit total, so an
M-orthonormal mode is also a mode of unit (mass-weighted) RMS displacement.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from ..drive.periodic import phase_groups
from ..errors import ModalCoreError
from ..geometry.mesh import Mesh, mesh_region
from ..geometry.outline import CanvasTransform, Outline, filled_region
from ..geometry.parts import Partition, partition
from .eigen import ZERO_EIGENVALUE, relative_residuals, shift_scale, softest_modes
from .fem import lumped_vertex_mass, rigid_fields, stiffness_matrix
from .interpolate import interpolation_matrix
from .joints import Joints, find_joints

PENALTY_FACTOR = 10.0  # μ = 10 · mean(diag K)
RIGID_KINDS = ("move_x", "move_y", "rotate")
NEGLIGIBLE_RESIDUAL = 1e-6  # share of a mode's energy below which it only repeats earlier modes
SPARE_EIGENMODES = 1  # extra localized eigenmodes solved per part, to replace one that repeats


MAX_EIGENMODES_PER_PART = 8  # a part of a few dozen mesh vertices carries no more distinct bends


@dataclass(frozen=True)
class BasisOptions:
    """The full model, or one of the paper's basis ablations (Table 2)."""

    orthogonalize: bool = True
    global_only: bool = False  # every mode a whole-letter eigenmode, same count
    eigenmodes_per_part: int = 2  # 4 for the "four eigenmodes per part" ablation

    def __post_init__(self):
        n = self.eigenmodes_per_part
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_EIGENMODES_PER_PART:
            raise ModalCoreError(f"eigenmodes per part must be a whole number from 1 to {MAX_EIGENMODES_PER_PART} "
                                 f"(2 is the paper's, 4 its ablation), got {n!r}")

    def to_dict(self) -> dict:
        return {"orthogonalize": self.orthogonalize, "global_only": self.global_only,
                "eigenmodes_per_part": self.eigenmodes_per_part}


@dataclass(frozen=True)
class ModeInfo:
    name: str  # "upper_arm.rotate", "whole.bend"
    part: str  # a part name or "whole"
    kind: str  # move_x, move_y, rotate, bend, flex1, flex2, ...
    layer: str  # "rigid", "whole", "local"
    eigenvalue: float  # NaN for the closed-form rigid modes
    retained: float  # share of the solved mode's energy left after projection off all modes before it


@dataclass
class ModalBasis:
    letter: str | None
    outline: Outline  # canvas px
    transform: CanvasTransform  # source units -> canvas px
    mesh: Mesh
    partition: Partition
    modes: list[ModeInfo]
    fields: np.ndarray  # (2N, n_modes) the modes as solved (closed form / eigensolver), unit RMS: what plays
    orthogonal_fields: np.ndarray  # (2N, n_modes) the paper's basis: each projected off all before it
    vertex_mass: np.ndarray  # (N,), unit total
    options: BasisOptions
    stiffness: sp.csr_matrix
    rigid_eigenvalues: np.ndarray  # the near-zero eigenvalues of K dropped from the whole-letter layer
    redundancy: float  # mean share of a part eigenmode's energy already in the span of earlier modes
    eigen_residual: float  # largest relative residual of any eigenpair used
    timings: dict = field(default_factory=dict)

    @property
    def n_modes(self) -> int:
        return self.fields.shape[1]

    @property
    def mode_names(self) -> list[str]:
        return [m.name for m in self.modes]

    def mass_matrix(self) -> sp.dia_matrix:
        return sp.diags(np.repeat(self.vertex_mass, 2))

    def joints(self) -> Joints:
        return find_joints(self.mesh.vertices, self.mesh.triangles, self.partition.blend, self.fields,
                           self.modes, self.partition.names)

    def gram(self) -> np.ndarray:
        """ΦᵀMΦ of the orthogonalized basis: the identity."""
        m = np.repeat(self.vertex_mass, 2)
        return self.orthogonal_fields.T @ (m[:, None] * self.orthogonal_fields)

    def amplitude_map(self) -> np.ndarray:
        """R (n_modes, n_modes), upper triangular: the optimizer's coordinates β are amplitudes of
        modes orthogonalized (mass-weighted Gram–Schmidt, in order) within each phase group — a
        part's rigid and own modes; the whole-letter mode alone — and it plays amplitudes R⁻¹β on
        the solved modes. One phase drives a whole group, so in the drive's linear range the
        played motion is exactly that of the group's orthogonal modes at β: a step along one
        coordinate never re-does what an earlier mode of the part already does (the paper's reason
        to orthogonalize). Across groups the phases differ, and no linear map of amplitudes could
        keep a per-mode sine drive; there the coordinates are the modes' own. The identity in
        the "no orthogonalization" ablation."""
        R = np.eye(self.n_modes)
        if not self.options.orthogonalize:
            return R
        dof_mass = np.repeat(self.vertex_mass, 2)
        group, _ = phase_groups(self.modes)
        for g in np.unique(group):
            members = np.flatnonzero(group == g)
            own = self.fields[:, members]
            q, _, _ = mass_weighted_gram_schmidt(own, dof_mass)
            R[np.ix_(members, members)] = np.triu(q.T @ (dof_mass[:, None] * own))
        return R

    def at_points(self, points: np.ndarray) -> np.ndarray:
        """Mode displacements at canvas points: (Q, 2, n_modes)."""
        W = interpolation_matrix(self.mesh.vertices, self.mesh.triangles, points)
        per_vertex = self.fields.reshape(-1, 2, self.n_modes)
        return np.stack([W @ per_vertex[:, d, :] for d in range(2)], axis=1)

    def blend_at(self, points: np.ndarray) -> np.ndarray:
        """Each part's blend weight (P, Q) at canvas points."""
        W = interpolation_matrix(self.mesh.vertices, self.mesh.triangles, points)
        return (W @ self.partition.blend.T).T

    def at_source_points(self, points: np.ndarray) -> np.ndarray:
        """Mode displacements at points in source units (font/Blender), in source units per unit α."""
        disp = self.at_points(self.transform.to_canvas(points))
        return self.transform.vectors_from_canvas(np.moveaxis(disp, 2, 1)).transpose(0, 2, 1)

    def summary(self) -> dict:
        whole = [m for m in self.modes if m.layer == "whole"]
        return {
            "letter": self.letter,
            "font": self.outline.source.get("font"),
            "parts": self.partition.names,
            "automatic_parts": self.partition.automatic,
            "n_modes": self.n_modes,
            "modes": [{"name": m.name, "kind": m.kind, "layer": m.layer,
                       "eigenvalue": None if np.isnan(m.eigenvalue) else m.eigenvalue,
                       "retained": m.retained} for m in self.modes],
            "rigid_eigenvalues": self.rigid_eigenvalues.tolist(),
            "mesh": {"vertices": self.mesh.n_vertices, "triangles": len(self.mesh.triangles),
                     "boundary_points": self.mesh.boundary_points},
            "redundancy": self.redundancy,
            "eigen_residual": self.eigen_residual,
            "whole_letter_in_rigid_span": [1.0 - m.retained for m in whole] if self.options.orthogonalize else None,
            "options": self.options.to_dict(),
            "timings_ms": {k: round(v * 1e3, 3) for k, v in self.timings.items()},
        }


def mass_weighted_gram_schmidt(raw: np.ndarray, dof_mass: np.ndarray, accept=None):
    """Project each column off the span of all kept columns before it (twice, for 1e-8
    orthonormality). `accept(j, share)` may refuse column j given the energy share it keeps; a
    refused column never enters the span.

    Returns the orthonormal kept columns, the indices kept, and each kept column's retained share.
    """
    q = np.zeros_like(raw)
    kept, retained = [], []
    for j in range(raw.shape[1]):
        n = len(kept)
        v = raw[:, j] / np.sqrt(np.dot(dof_mass * raw[:, j], raw[:, j]))
        for _ in range(2):
            v = v - q[:, :n] @ (q[:, :n].T @ (dof_mass * v))
        share = float(np.dot(dof_mass * v, v))
        if accept is not None and not accept(j, share):
            continue
        q[:, n] = v / np.sqrt(share) if share > 0 else 0.0
        kept.append(j)
        retained.append(share)
    return q[:, :len(kept)], kept, np.asarray(retained)


def _nonrigid(values, vectors, scale):
    keep = values > ZERO_EIGENVALUE * scale
    return values[keep], vectors[:, keep]


def _first_independent_eigenmodes(infos, per_part: int):
    """`accept` for Gram–Schmidt: every non-local mode, and per part its first `per_part`
    eigenmodes that do not merely repeat the modes before them (the last candidates are taken
    regardless, and refused later with a message, if too few are independent)."""
    taken: dict[str, int] = {}
    left = {}
    for part, _, layer, _ in infos:
        if layer == "local":
            left[part] = left.get(part, 0) + 1

    def accept(j: int, share: float) -> bool:
        part, _, layer, _ = infos[j]
        if layer != "local":
            return True
        left[part] -= 1
        needed = per_part - taken.get(part, 0)
        if needed > 0 and (share >= NEGLIGIBLE_RESIDUAL or left[part] < needed):
            taken[part] = taken.get(part, 0) + 1
            return True
        return False

    return accept


def _rigid_modes(vertices, vertex_mass, weights) -> np.ndarray:
    """Per part: x, y, and rotation about the part's joint, times its blend weight (a partition of unity).

    The paper turns a part about its centroid; with x and y, a turn about its joint (the weighted
    centroid of the band where it blends into its neighbours) spans the same three fields, but
    alone it swings the part like a hinge instead of shearing the joint by the lever arm from the
    centroid (lumps and pinches at every junction). A part with joints at both ends turns about a
    point between them.
    """
    cols = []
    for w in weights:
        band = w * (1.0 - w) * vertex_mass
        pivot_weights = band if band.sum() > 1e-9 * vertex_mass.sum() else w * vertex_mass
        pivot = pivot_weights @ vertices / pivot_weights.sum()
        cols.append(rigid_fields(vertices, pivot) * np.repeat(w, 2)[:, None])
    return np.hstack(cols)


def compute_basis(outline: Outline, letter: str | None = None, options: BasisOptions = BasisOptions()) -> ModalBasis:
    """The letter's hierarchical basis from its outline in source units (font or Blender)."""
    # The products here are small; threaded BLAS wakes its pool for each and costs more than it
    # saves (measured on 2 cores: 45 ms per letter single-threaded, 100-130 ms threaded).
    with threadpool_limits(limits=1, user_api="blas"):
        return _compute_basis(outline, letter, options)


def _compute_basis(outline: Outline, letter: str | None, options: BasisOptions) -> ModalBasis:
    timings = {}
    clock = time.perf_counter()

    def lap(stage):
        nonlocal clock
        now = time.perf_counter()
        timings[stage] = now - clock
        clock = now

    transform = outline.canvas_transform()
    canvas = outline.transformed(transform)
    region = filled_region(canvas)
    lap("outline")
    mesh = mesh_region(region)
    lap("mesh")
    V = mesh.vertices
    K = stiffness_matrix(V, mesh.triangles)
    vertex_mass = lumped_vertex_mass(V, mesh.triangles)
    dof_mass = np.repeat(vertex_mass, 2)
    M = sp.diags(dof_mass)
    scale = shift_scale(K, M)
    lap("fem")
    parts = partition(region, mesh, letter)
    lap("parts")

    n_parts, n_eig = parts.n_parts, options.eigenmodes_per_part
    n_rigid_global = 3 * len(np.unique(parts.vertex_pieces))  # each piece of ink moves rigidly on its own
    n_whole = 1 + (3 + n_eig) * n_parts if options.global_only else 1
    values, vectors = softest_modes(K, M, n_rigid_global + n_whole + 2, scale)
    residual = float(relative_residuals(K, M, values, vectors)[n_rigid_global:].max())
    if values[n_rigid_global - 1] > ZERO_EIGENVALUE * scale or values[n_rigid_global] <= ZERO_EIGENVALUE * scale:
        raise ModalCoreError(f"the glyph's stiffness has an unexpected number of zero-energy modes "
                             f"(expected {n_rigid_global}); the mesh may be degenerate")
    rigid_eigenvalues = values[:n_rigid_global]
    whole_values, whole_vectors = values[n_rigid_global:][:n_whole], vectors[:, n_rigid_global:][:, :n_whole]
    lap("whole_eigen")

    infos, columns = [], []
    if options.global_only:
        for i in range(n_whole):
            infos.append(("whole", f"bend{i + 1}", "whole", whole_values[i]))
        columns.append(whole_vectors)
    else:
        rigid = _rigid_modes(V, vertex_mass, parts.blend)
        for name in parts.names:
            infos += [(name, kind, "rigid", np.nan) for kind in RIGID_KINDS]
        infos.append(("whole", "bend", "whole", whole_values[0]))
        columns += [rigid, whole_vectors[:, :1]]
        mu = PENALTY_FACTOR * K.diagonal().mean()
        for r, name in enumerate(parts.names):
            pinned = K + sp.diags(mu * np.repeat(1.0 - parts.weights[r], 2))
            # pinned, a part has no zero modes unless a whole mesh component lies inside it
            wanted = n_eig + SPARE_EIGENMODES
            lv, lvec = _nonrigid(*softest_modes(pinned, M, wanted + 1, scale), scale)
            if lvec.shape[1] < wanted:
                lv, lvec = _nonrigid(*softest_modes(pinned, M, wanted + n_rigid_global + 1, scale), scale)
            lv, lvec = lv[:wanted], lvec[:, :wanted]
            residual = max(residual, float(relative_residuals(pinned, M, lv, lvec).max(initial=0.0)))
            if lvec.shape[1] < n_eig:
                raise ModalCoreError(f"part {name!r} is too small to carry {n_eig} eigenmodes; "
                                     "the glyph's mesh has too few vertices there")
            columns.append(lvec)
            infos += [(name, "candidate", "local", value) for value in lv]
    lap("part_eigen")

    # A part's softest eigenmode can repeat earlier modes outright (a part that is a whole
    # component of the glyph: its bend is the whole-letter mode); a spare takes its place.
    accept = None if options.global_only else _first_independent_eigenmodes(infos, n_eig)
    raw = np.hstack(columns)
    ortho, kept, retained = mass_weighted_gram_schmidt(raw, dof_mass, accept)
    raw, infos = raw[:, kept], [infos[j] for j in kept]
    flex: dict[str, int] = {}
    for i, (part, kind, layer, value) in enumerate(infos):
        if layer == "local":
            flex[part] = flex.get(part, 0) + 1
            infos[i] = (part, f"flex{flex[part]}", layer, value)
    layers = [layer for _, _, layer, _ in infos]
    local = [i for i, layer in enumerate(layers) if layer == "local"]
    redundancy = float(np.mean(1.0 - retained[local])) if local else float("nan")
    if np.any(retained < NEGLIGIBLE_RESIDUAL):
        bad = infos[int(np.argmin(retained))]
        raise ModalCoreError(f"mode {bad[0]}.{bad[1]} only repeats earlier modes; the part is too small "
                             "or the glyph too thin for its basis")
    solved = raw / np.sqrt(np.einsum("im,i,im->m", raw, dof_mass, raw))
    lap("orthogonalize")

    modes = [ModeInfo(f"{part}.{kind}", part, kind, layer, float(lam), float(kept))
             for (part, kind, layer, lam), kept in zip(infos, retained)]
    return ModalBasis(letter, canvas, transform, mesh, parts, modes, solved, ortho, vertex_mass, options,
                      K, rigid_eigenvalues, redundancy, residual, timings)
