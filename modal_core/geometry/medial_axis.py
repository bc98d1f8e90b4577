"""A pruned medial axis of the ink, as a graph, from the Voronoi diagram of its boundary.

Voronoi vertices of densely sampled boundary points that fall inside the ink approximate the
medial axis. A ridge is kept only where its two generating boundary samples are far apart along
the boundary compared with their straight-line distance (or lie on different rings): that is
the signature of the two sides of a stroke, while neighbouring samples on one smooth side (noise,
corners, serif tips) are close along the boundary too and get pruned.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import shapely
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Voronoi, cKDTree

from ..errors import OutlineError
from .mesh import region_rings, resample_ring, ring_length

SAMPLE_SPACING = 2.0  # px between boundary samples on the 320 px canvas
PRUNE_RATIO = 2.5  # keep ridges whose generators are ≥ this many chords apart along the boundary
MIN_AXIS_NODES = 8


@dataclass
class MedialAxis:
    nodes: np.ndarray  # (A, 2) axis points
    radius: np.ndarray  # (A,) distance to the boundary (half the local stroke width)
    graph: sp.csr_matrix  # (A, A) symmetric, edge weight = Euclidean length

    def __len__(self) -> int:
        return len(self.nodes)

    @cached_property
    def tree(self) -> cKDTree:
        """For nearest-axis-point queries (seeds, mesh vertices, outline points)."""
        return cKDTree(self.nodes)


def boundary_samples(region, spacing: float = SAMPLE_SPACING):
    """Samples along every ring with their ring id and arc-length position."""
    points, ring_id, arc, lengths = [], [], [], []
    for k, ring in enumerate(region_rings(region)):
        length = ring_length(ring)
        n = max(int(np.ceil(length / spacing)), 8)
        points.append(resample_ring(ring, n))
        ring_id.append(np.full(n, k))
        arc.append(np.arange(n) * length / n)
        lengths.append(length)
    return np.vstack(points), np.concatenate(ring_id), np.concatenate(arc), np.asarray(lengths)


def medial_axis(region, spacing: float = SAMPLE_SPACING) -> MedialAxis:
    """The pruned axis; blob-like shapes (a disc, a pentagon) prune to nothing, so prune less."""
    points, ring_id, arc, lengths = boundary_samples(region, spacing)
    vor = Voronoi(points)
    ridge_points = vor.ridge_points
    ridge_vertices = np.asarray(vor.ridge_vertices)
    finite = np.all(ridge_vertices >= 0, axis=1)
    ridge_points, ridge_vertices = ridge_points[finite], ridge_vertices[finite]

    # how far apart a ridge's two generators are along the boundary, in chords
    a, b = ridge_points[:, 0], ridge_points[:, 1]
    chord = np.linalg.norm(points[a] - points[b], axis=1)
    along = np.abs(arc[a] - arc[b])
    along = np.where(ring_id[a] == ring_id[b], np.minimum(along, lengths[ring_id[a]] - along), np.inf)
    separation = along / np.maximum(chord, 1e-12)
    inside = shapely.contains_xy(region, vor.vertices[:, 0], vor.vertices[:, 1])
    interior = inside[ridge_vertices[:, 0]] & inside[ridge_vertices[:, 1]]
    for prune_ratio in (PRUNE_RATIO, 1.5, 1.0):
        axis = _axis_graph(region, vor.vertices, ridge_vertices[interior & (separation > prune_ratio)])
        if len(axis) >= MIN_AXIS_NODES:
            return axis
    raise OutlineError("the glyph is too small or thin to find its medial axis; use a larger letter")


def _axis_graph(region, voronoi_vertices: np.ndarray, edges: np.ndarray) -> MedialAxis:
    used, edges = np.unique(edges, return_inverse=True)
    edges = edges.reshape(-1, 2)
    nodes = voronoi_vertices[used]
    lengths = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    n = len(nodes)
    graph = sp.coo_matrix((np.concatenate([lengths, lengths]) + 1e-12,
                           (np.concatenate([edges[:, 0], edges[:, 1]]), np.concatenate([edges[:, 1], edges[:, 0]]))),
                          shape=(n, n)).tocsr()
    radius = shapely.distance(region.boundary, shapely.points(nodes)) if n else np.zeros(0)
    return _drop_fragments(MedialAxis(nodes, np.asarray(radius), graph))


def _drop_fragments(axis: MedialAxis) -> MedialAxis:
    """Remove axis pieces shorter than a stroke width: pruning leftovers, not strokes."""
    n_comp, comp = connected_components(axis.graph, directed=False)
    if n_comp == 1:
        return axis
    if n_comp == 0:
        return axis
    edge_length = np.bincount(comp, weights=np.asarray(axis.graph.sum(axis=1)).ravel() / 2, minlength=n_comp)
    keep = edge_length[comp] >= 2.0 * np.median(axis.radius)
    if not keep.any():
        keep = comp == np.argmax(edge_length)
    index = np.flatnonzero(keep)
    return MedialAxis(axis.nodes[index], axis.radius[index], axis.graph[index][:, index].tocsr())
