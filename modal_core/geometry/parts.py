"""Articulation parts: the per-alphabet table, realized on a glyph through its medial axis.

Seeds from the table (glyph-box coordinates) snap to the medial axis; the axis is partitioned by
growing out from the seeds along the axis (multi-source shortest paths); every mesh vertex and
outline point takes the label of its nearest axis point in its own piece of ink. A character
outside the table gets 2–4 parts from its axis (farthest-point seeds, so branch tips), with a
warning. Every piece of ink (the dot of an i, an accent) is at least one part of its own, in or out
of the table: a part never spans a gap, so each piece keeps its own rigid motion.
"""
from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np
import scipy.sparse as sp
import shapely
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from ..errors import ModalCoreError
from ..modes.fem import lumped_vertex_area, scalar_laplacian
from .medial_axis import MedialAxis, medial_axis
from .mesh import Mesh

MIN_AUTO_PARTS, MAX_AUTO_PARTS = 2, 4
AUTOMATIC_JOINT_BAND = 0.15
DIFFUSION_STEPS = 4  # implicit heat steps that blur the part indicators (near-Gaussian profile)
MIN_PART_VERTICES = 6  # a part needs room for its two eigenmodes
# One colour per part, in part order, wherever parts are shown (gallery sheets, Blender's overlay).
PART_COLOURS = ["#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6", "#9a6324"]


@dataclass(frozen=True)
class PartSpec:
    name: str
    seed: tuple[float, float]  # (u, v) in the ink's box: u from the left, v up from the bottom
    joint_band: float  # width of the smooth weight transition, as a fraction of glyph height
    optional: bool = False  # a part only some faces draw apart (the dot of a dotted zero): see partition


@lru_cache(maxsize=1)
def part_table() -> dict[str, tuple[PartSpec, ...]]:
    data = json.loads(resources.files(__package__.rpartition(".")[0]).joinpath("data/parts.json").read_text())
    return {letter: tuple(PartSpec(p["name"], tuple(p["seed"]), float(p["joint_band"]), bool(p.get("optional", False)))
                          for p in parts)
            for letter, parts in data["letters"].items()}


@dataclass
class Partition:
    names: list[str]
    axis: MedialAxis
    axis_labels: np.ndarray  # (A,) part of every axis node
    seeds: np.ndarray  # (P, 2) snapped seed positions on the canvas
    vertex_labels: np.ndarray  # (N,) part of every mesh vertex
    weights: np.ndarray  # (P, N) the paper's w_r on mesh vertices: 1 inside, 0 outside, ramped across a joint band
    blend: np.ndarray  # (P, N) a smooth partition of unity: how much of each part's rigid motion a vertex follows
    automatic: bool
    vertex_pieces: np.ndarray  # (N,) piece of ink (mesh component) of every mesh vertex
    axis_pieces: np.ndarray  # (A,) piece of ink of every axis node
    vertex_tree: cKDTree  # mesh vertices, to find which piece an arbitrary point lies in

    @property
    def n_parts(self) -> int:
        return len(self.names)

    def label_points(self, points: np.ndarray) -> np.ndarray:
        """Part of arbitrary canvas points: the label of the nearest axis point in the point's piece
        of ink (the piece of its nearest mesh vertex), so a dot's outline never joins the stem."""
        points = np.asarray(points, float).reshape(-1, 2)
        pieces = self.vertex_pieces[self.vertex_tree.query(points)[1]]
        return self.axis_labels[_nearest_in_piece(self.axis, self.axis_pieces, points, pieces)]


def mesh_pieces(triangles: np.ndarray, n_vertices: int, inside: np.ndarray | None = None) -> np.ndarray:
    """The connected piece (mesh component) of every vertex; with `inside` (N,) bool, over the edges
    between vertices inside only (a vertex outside is a piece of its own)."""
    edges = np.vstack([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    if inside is not None:
        edges = edges[inside[edges[:, 0]] & inside[edges[:, 1]]]
    adjacency = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_vertices,) * 2)
    return connected_components(adjacency, directed=False)[1]


def _nearest_in_piece(axis: MedialAxis, axis_pieces: np.ndarray, points: np.ndarray, pieces: np.ndarray) -> np.ndarray:
    """Index of the nearest axis node in each point's own piece (every piece holds axis nodes)."""
    if len(np.unique(axis_pieces)) == 1:
        return axis.tree.query(points)[1]
    nearest = np.empty(len(points), int)
    for piece in np.unique(pieces):
        nodes = np.flatnonzero(axis_pieces == piece)
        here = pieces == piece
        nearest[here] = nodes[cKDTree(axis.nodes[nodes]).query(points[here])[1]]
    return nearest


def _axis_in_every_piece(region, mesh: Mesh, vertex_tree: cKDTree, vertex_pieces: np.ndarray, axis: MedialAxis):
    """The axis, plus one isolated node for each piece of ink the pruned axis misses (a dot or a
    short accent prunes to nothing): its vertex farthest from the outline. Returns the axis and
    the piece of every node."""
    node_pieces = vertex_pieces[vertex_tree.query(axis.nodes)[1]]
    missing = np.setdiff1d(np.unique(vertex_pieces), node_pieces)
    if not len(missing):
        return axis, node_pieces
    centres, radii = [], []
    for piece in missing:
        vertices = mesh.vertices[vertex_pieces == piece]
        depth = shapely.distance(region.boundary, shapely.points(vertices))
        centres.append(vertices[np.argmax(depth)])
        radii.append(depth.max())
    graph = sp.block_diag((axis.graph, sp.csr_matrix((len(missing), len(missing))))).tocsr()
    return (MedialAxis(np.vstack([axis.nodes, centres]), np.concatenate([axis.radius, radii]), graph),
            np.concatenate([node_pieces, missing]))


def _seed_positions(specs, bounds) -> np.ndarray:
    x0, y0, x1, y1 = bounds
    uv = np.array([s.seed for s in specs], float)
    return np.column_stack([x0 + uv[:, 0] * (x1 - x0), y1 - uv[:, 1] * (y1 - y0)])  # canvas y points down


def _snap_distinct(axis: MedialAxis, positions: np.ndarray) -> np.ndarray:
    """Nearest axis node per seed, never the same node for two seeds."""
    k = min(len(axis), len(positions) + 1)
    _, order = axis.tree.query(positions, k=k)
    order = np.asarray(order).reshape(len(positions), k)
    chosen: list[int] = []
    for candidates in order:
        chosen.append(next(int(c) for c in candidates if c not in chosen))
    return np.asarray(chosen)


def _grow(axis: MedialAxis, seed_nodes: np.ndarray, axis_pieces: np.ndarray) -> np.ndarray:
    """Label every axis node by its nearest seed along the axis; axis fragments no seed reaches,
    by proximity within their piece of ink (every piece holds a seed)."""
    dist, _, sources = dijkstra(axis.graph, directed=False, indices=seed_nodes,
                                return_predecessors=True, min_only=True)
    part_of_seed = np.full(len(axis), -1)
    part_of_seed[seed_nodes] = np.arange(len(seed_nodes))
    labels = np.full(len(axis), -1)
    reached = np.isfinite(dist)
    labels[reached] = part_of_seed[sources[reached]]
    for piece in np.unique(axis_pieces[~reached]):
        known = np.flatnonzero(reached & (axis_pieces == piece))
        lost = np.flatnonzero(~reached & (axis_pieces == piece))
        labels[lost] = labels[known[cKDTree(axis.nodes[known]).query(axis.nodes[lost])[1]]]
    return labels


def automatic_part_count(axis: MedialAxis) -> int:
    """One part per branch tip of the axis, 2 to 4."""
    degree = np.diff(axis.graph.indptr)
    return int(np.clip((degree == 1).sum(), MIN_AUTO_PARTS, MAX_AUTO_PARTS))


def _automatic_seeds(axis: MedialAxis, n_parts: int) -> np.ndarray:
    """Farthest-point seeds along the axis: the tips of its branches."""
    n_parts = min(n_parts, len(axis))
    far = 1e9  # axis components not connected count as very far, so each gets a seed early
    start = int(np.argmin(axis.nodes[:, 1] * 1e6 + axis.nodes[:, 0]))  # topmost, then leftmost
    d = dijkstra(axis.graph, directed=False, indices=start)
    seeds = [int(np.argmax(np.where(np.isfinite(d), d, far)))]
    nearest = np.full(len(axis), np.inf)
    while len(seeds) < n_parts:
        d = dijkstra(axis.graph, directed=False, indices=seeds[-1])
        nearest = np.minimum(nearest, np.where(np.isfinite(d), d, far))
        nearest[seeds] = -1.0
        seeds.append(int(np.argmax(nearest)))
    return np.asarray(seeds)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def pinning_weights(vertices: np.ndarray, labels: np.ndarray, bands: list[float], glyph_height: float) -> np.ndarray:
    """The paper's w_r per part, for pinning its eigenproblem: the hard indicator, or a smoothstep
    of the signed distance to the part's edge across its joint band."""
    weights = np.zeros((len(bands), len(vertices)))
    for r, band in enumerate(bands):
        inside = labels == r
        if band <= 0 or inside.all():
            weights[r] = inside
            continue
        d_in = cKDTree(vertices[~inside]).query(vertices[inside])[0]
        d_out = cKDTree(vertices[inside]).query(vertices[~inside])[0]
        signed = np.zeros(len(vertices))
        signed[inside], signed[~inside] = d_in, -d_out
        weights[r] = _smoothstep(0.5 + signed / (band * glyph_height))
    return weights


def blend_weights(mesh: Mesh, labels: np.ndarray, bands: list[float], glyph_height: float) -> np.ndarray:
    """Per part, how much of its rigid motion each vertex follows: the parts' indicators diffused
    over the mesh, a smooth partition of unity.

    Heat diffusion (implicit steps of M + τL, L the scalar P1 Laplacian) blurs each hard indicator
    along the glyph, never across a gap, and keeps Σ_r w_r = 1 exactly (constants do not
    diffuse), so the parts' rigid modes together move the letter rigidly, with no shear where
    they meet (the paper's w_r ramp from 0.19 to 0.81 across one element there, a shear every
    rigid mode showed as a notch). The transition rises from 10 % to 90 % over the mean of the parts' joint bands (a
    fraction of the glyph's height).
    """
    hard = (labels[None, :] == np.arange(len(bands))[:, None]).astype(float)
    if len(bands) == 1:
        return hard
    # a Gaussian step rises from 10 % to 90 % over 2.563 σ; n implicit steps of τ approximate
    # the heat kernel of time nτ, σ² = 2nτ
    sigma = np.mean(bands) * glyph_height / 2.563
    tau = sigma ** 2 / (2 * DIFFUSION_STEPS)
    mass = sp.diags(lumped_vertex_area(mesh.vertices, mesh.triangles))  # px², as L is per px⁰
    step = splu((mass + tau * scalar_laplacian(mesh.vertices, mesh.triangles)).tocsc())
    weights = hard.T
    for _ in range(DIFFUSION_STEPS):
        weights = step.solve(np.ascontiguousarray(mass @ weights))
    # the P1 Laplacian of an obtuse mesh dips a hair below 0 in places: clip, and stay a partition
    weights = np.clip(weights.T, 0.0, None)
    return weights / weights.sum(axis=0, keepdims=True)


def partition(region, mesh: Mesh, letter: str | None) -> Partition:
    vertex_pieces, vertex_tree = mesh_pieces(mesh.triangles, mesh.n_vertices), cKDTree(mesh.vertices)
    axis, axis_pieces = _axis_in_every_piece(region, mesh, vertex_tree, vertex_pieces, medial_axis(region))
    nearest_axis_node = _nearest_in_piece(axis, axis_pieces, mesh.vertices, vertex_pieces)
    n_pieces = len(np.unique(vertex_pieces))
    height = region.bounds[3] - region.bounds[1]
    specs = part_table().get(letter) if letter else None
    if specs:
        seed_nodes = _snap_distinct(axis, _seed_positions(specs, region.bounds))
        # an optional part is kept only where its seed lands on a piece of ink no other part holds
        required = np.array([not s.optional for s in specs])
        kept = required | ~np.isin(axis_pieces[seed_nodes], axis_pieces[seed_nodes[required]])
        specs, seed_nodes = [s for s, keep in zip(specs, kept) if keep], seed_nodes[kept]
        names, bands = [s.name for s in specs], [s.joint_band for s in specs]
        # a piece of ink the table has no seed for (this face draws the letter in more pieces)
        # still moves on its own: one more part, seeded at its deepest axis node
        for piece in np.setdiff1d(np.unique(axis_pieces), axis_pieces[seed_nodes]):
            nodes = np.flatnonzero(axis_pieces == piece)
            seed_nodes = np.append(seed_nodes, nodes[np.argmax(axis.radius[nodes])])
            names.append(f"piece{len(names) + 1}")
            bands.append(AUTOMATIC_JOINT_BAND)
            warnings.warn(f"{letter!r} has a piece of ink with no seed in the part table; it moves as "
                          f"its own part {names[-1]!r}", stacklevel=2)
        axis_labels = _grow(axis, seed_nodes, axis_pieces)
        vertex_labels = axis_labels[nearest_axis_node]
        counts = np.bincount(vertex_labels, minlength=len(names))
        if counts.min() < MIN_PART_VERTICES:
            raise ModalCoreError(f"part {names[int(np.argmin(counts))]!r} of {letter!r} covers almost none of "
                                 "this glyph; the typeface's form is far from the part table's")
    else:
        warnings.warn(f"{letter!r} has no entry in the part table (A–Z, a–z, 0–9); "
                      "parts were found automatically from the medial axis", stacklevel=2)
        # fewer parts until each covers a real piece of the glyph (a short branch may hold none),
        # never fewer than the pieces of ink: farthest-point seeding gives each piece a seed first
        for n_parts in range(max(automatic_part_count(axis), n_pieces), n_pieces - 1, -1):
            seed_nodes = _automatic_seeds(axis, n_parts)
            axis_labels = _grow(axis, seed_nodes, axis_pieces)
            vertex_labels = axis_labels[nearest_axis_node]
            if np.bincount(vertex_labels, minlength=n_parts).min() >= MIN_PART_VERTICES:
                break
        names = [f"part{i + 1}" for i in range(len(seed_nodes))]
        bands = [AUTOMATIC_JOINT_BAND] * len(seed_nodes)
    return Partition(names, axis, axis_labels, axis.nodes[seed_nodes], vertex_labels,
                     pinning_weights(mesh.vertices, vertex_labels, bands, height),
                     blend_weights(mesh, vertex_labels, bands, height), automatic=not specs,
                     vertex_pieces=vertex_pieces, axis_pieces=axis_pieces, vertex_tree=vertex_tree)
