"""The coarse mesh the modes are solved on: 48 smoothed boundary points, a quality CDT inside.

Modes should move large regions, not boundary detail, so the boundary is deliberately coarse
(paper §3.2.1). The interior density is chosen for smooth modes at a few hundred vertices: a
maximum triangle area of (ink area / TRIANGLES_PER_MESH) with a 30° minimum angle gives 250–400
vertices on a 192 px letter, where the softest modes no longer change visibly with refinement
and a 4-part basis still solves in tens of milliseconds.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
import triangle
from scipy.ndimage import gaussian_filter1d
from shapely.geometry import Polygon

from ..errors import OutlineError
from .outline import polygons_of, touching_point

BOUNDARY_POINTS = 48
SMOOTHING_SIGMA = 0.6  # in boundary samples; rounds corners without pulling thin strokes apart
TRIANGLES_PER_MESH = 300
MIN_ANGLE = 30.0
# Triangle refines forever where two boundary vertices nearly coincide; it stops at this cap. A
# glyph needs a few hundred Steiner points, so a mesh past half of it found such a spot
MAX_STEINER_POINTS = 20 * TRIANGLES_PER_MESH
MAX_BOUNDARY_POINTS = 384  # thin-stroked faces need more than 48 points to stay a valid polygon


@dataclass
class Mesh:
    vertices: np.ndarray  # (N, 2) canvas px
    triangles: np.ndarray  # (T, 3) int, counter-clockwise in canvas coordinates
    boundary_rings: list[np.ndarray]  # the smoothed coarse boundary, one (n, 2) array per ring
    boundary_points: int  # how many points the coarse boundary finally used

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    def triangle_areas(self) -> np.ndarray:
        a, b, c = (self.vertices[self.triangles[:, i]] for i in range(3))
        return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))


def region_rings(region) -> list[np.ndarray]:
    """Every exterior and interior ring of the ink, as open (n, 2) arrays."""
    rings = []
    for poly in polygons_of(region):
        for ring in [poly.exterior, *poly.interiors]:
            rings.append(np.asarray(ring.coords)[:-1])
    return rings


def allocate_by_length(lengths: np.ndarray, total: int, minimum: int = 4) -> np.ndarray:
    """Split `total` samples over rings in proportion to length (largest remainder), each ≥ minimum."""
    share = np.maximum(lengths / lengths.sum() * total, minimum)
    counts = np.floor(share).astype(int)
    order = np.argsort(-(share - counts), kind="stable")
    for i in order[: max(total - counts.sum(), 0)]:
        counts[i] += 1
    return counts


def ring_length(ring: np.ndarray) -> float:
    """Perimeter of a closed ring given open (its first point not repeated)."""
    return float(np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1).sum())


def resample_ring(ring: np.ndarray, n: int) -> np.ndarray:
    """n points spread uniformly by arc length around a closed ring."""
    closed = np.vstack([ring, ring[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    targets = np.arange(n) * s[-1] / n
    return np.column_stack([np.interp(targets, s, closed[:, 0]), np.interp(targets, s, closed[:, 1])])


def coarse_boundary(region, n_points: int = BOUNDARY_POINTS, sigma: float = SMOOTHING_SIGMA) -> list[np.ndarray]:
    rings = region_rings(region)
    lengths = np.array([ring_length(r) for r in rings])
    counts = allocate_by_length(lengths, n_points)
    return [gaussian_filter1d(resample_ring(r, n), sigma, axis=0, mode="wrap") for r, n in zip(rings, counts)]


def _coarse_region(rings: list[np.ndarray], region):
    """Rebuild polygons from coarse rings, pairing each hole with the exterior that holds it."""
    ring_polys = [Polygon(r) for r in rings]
    if not all(p.is_valid and p.area > 0 for p in ring_polys):
        return None
    built, index = [], 0
    for poly in polygons_of(region):
        ext = ring_polys[index]
        inner = ring_polys[index + 1: index + 1 + len(poly.interiors)]
        index += 1 + len(poly.interiors)
        if not all(ext.contains(h) for h in inner):
            return None
        built.append(Polygon(ext.exterior.coords, [h.exterior.coords for h in inner]))
    coarse = shapely.MultiPolygon(built) if len(built) > 1 else built[0]
    return coarse if coarse.is_valid and touching_point(coarse) is None else None


def mesh_region(region, n_points: int = BOUNDARY_POINTS, triangles_per_mesh: int = TRIANGLES_PER_MESH) -> Mesh:
    """Coarse boundary + constrained Delaunay quality mesh of the ink, counters as holes.

    If the 48-point boundary of a thin-stroked glyph crosses itself, the count doubles until the
    coarse polygon is valid and keeps every component of the ink (reported as `boundary_points`).
    """
    count = n_points
    while True:
        rings = coarse_boundary(region, count)
        coarse = _coarse_region(rings, region)
        if coarse is not None and coarse.area > 0.5 * region.area:
            break
        if count >= MAX_BOUNDARY_POINTS:
            raise OutlineError(
                f"the glyph's strokes are too thin or too close to mesh even with {count} boundary points; "
                "use a bolder face or a larger letter")
        count *= 2

    vertices, segments, holes = [], [], []
    offset = 0
    for poly in polygons_of(coarse):
        for ring in [poly.exterior, *poly.interiors]:
            pts = _dedupe_ring(np.asarray(ring.coords)[:-1])
            n = len(pts)
            vertices.append(pts)
            segments.append(offset + np.column_stack([np.arange(n), (np.arange(n) + 1) % n]))
            offset += n
        for hole in poly.interiors:
            # a point of the counter itself, not of ink inside it (a dotted zero's dot)
            holes.append(Polygon(hole).difference(coarse).representative_point().coords[0])
    pslg = {"vertices": np.vstack(vertices), "segments": np.vstack(segments)}
    if holes:
        pslg["holes"] = np.asarray(holes)
    max_area = coarse.area / triangles_per_mesh
    try:
        out = triangle.triangulate(pslg, f"pq{MIN_ANGLE:g}a{max_area:.6f}QS{MAX_STEINER_POINTS}")
    except RuntimeError as exc:  # Triangle "ran out of precision" splitting a segment
        raise OutlineError(f"the glyph's outline could not be meshed ({exc}); it may nearly touch itself: "
                           "move the contours apart or merge them") from None
    if len(out["vertices"]) - len(pslg["vertices"]) > MAX_STEINER_POINTS // 2:
        corners = np.asarray(out["vertices"])[np.asarray(out["triangles"])]
        tiniest = corners[np.argmin(np.abs(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])))]
        x, y = tiniest.mean(axis=0)
        raise OutlineError(f"the glyph's outline nearly touches itself near ({x:.4g}, {y:.4g}) on the canvas, "
                           "too finely to mesh; move the contours apart or merge them")
    verts, tris = np.asarray(out["vertices"], float), np.asarray(out["triangles"], int)
    mesh = Mesh(verts, tris, [np.asarray(p.exterior.coords)[:-1] for p in polygons_of(coarse)], count)
    areas = mesh.triangle_areas()
    if np.any(areas < 0):  # canvas y points down, so triangle's CCW output can arrive flipped
        flip = areas < 0
        mesh.triangles[flip] = mesh.triangles[flip][:, [0, 2, 1]]
    return _drop_unused_vertices(mesh)


def _dedupe_ring(points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Triangle can crash on repeated vertices; drop consecutive (and closing) duplicates."""
    keep = np.linalg.norm(points - np.roll(points, 1, axis=0), axis=1) > tol
    return points[keep]


def _drop_unused_vertices(mesh: Mesh) -> Mesh:
    used = np.unique(mesh.triangles)
    if len(used) == len(mesh.vertices):
        return mesh
    remap = -np.ones(len(mesh.vertices), dtype=int)
    remap[used] = np.arange(len(used))
    return Mesh(mesh.vertices[used], remap[mesh.triangles], mesh.boundary_rings, mesh.boundary_points)
