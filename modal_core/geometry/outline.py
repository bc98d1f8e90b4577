"""Outlines: closed contours of cubic Bézier segments, their filled region and canvas placement.

An outline is what both a font and Blender hand us. Every segment is a cubic (lines and
quadratics are elevated exactly), so later stages (subdivision, interpolation of control points,
the rasterizer) see one representation. Coordinates are y-up in font/object units until
`to_canvas` maps them into the 320 px canvas (y down, like an image).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.ops import polygonize, unary_union

from ..errors import OutlineError

CANVAS_SIZE = 320.0
GLYPH_HEIGHT = 192.0  # the anchors set a letter about 192 px tall on the 320 px canvas
GLYPH_MAX_WIDTH = 272.0  # a very wide letter (W in a heavy face) is fitted by width instead
FILL_RULES = ("nonzero", "evenodd")
# a face of the contours' arrangement smaller than this share of the glyph's bounding box is a
# sliver where two contours cross twice a hair apart (no ink anyone sees; it stalls the mesher)
SLIVER_AREA = 1e-7


@dataclass(frozen=True)
class CanvasTransform:
    """canvas = (scale * x + tx, -scale * y + ty): y flips because the canvas is an image."""

    scale: float
    tx: float
    ty: float

    def to_canvas(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=float)
        out = np.empty_like(points)
        out[..., 0] = self.scale * points[..., 0] + self.tx
        out[..., 1] = -self.scale * points[..., 1] + self.ty
        return out

    def from_canvas(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=float)
        out = np.empty_like(points)
        out[..., 0] = (points[..., 0] - self.tx) / self.scale
        out[..., 1] = (self.ty - points[..., 1]) / self.scale
        return out

    def vectors_from_canvas(self, vectors: np.ndarray) -> np.ndarray:
        """Displacements (not positions) back to source units."""
        vectors = np.asarray(vectors, dtype=float)
        out = np.empty_like(vectors)
        out[..., 0] = vectors[..., 0] / self.scale
        out[..., 1] = -vectors[..., 1] / self.scale
        return out

    def to_dict(self) -> dict:
        return {"scale": self.scale, "tx": self.tx, "ty": self.ty}


def line_to_cubic(p0, p1) -> np.ndarray:
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    return np.array([p0, p0 + (p1 - p0) / 3.0, p0 + 2.0 * (p1 - p0) / 3.0, p1])


def quadratic_to_cubic(p0, q, p1) -> np.ndarray:
    """Exact degree elevation."""
    p0, q, p1 = (np.asarray(p, float) for p in (p0, q, p1))
    return np.array([p0, p0 + 2.0 / 3.0 * (q - p0), p1 + 2.0 / 3.0 * (q - p1), p1])


@dataclass
class Outline:
    """Closed contours, each an array `(n_segments, 4, 2)` of cubic control points.

    Segment i ends where segment i + 1 starts, and the last segment ends at the first start.
    """

    contours: list[np.ndarray]
    fill_rule: str = "nonzero"
    source: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.fill_rule not in FILL_RULES:
            raise OutlineError(f"unknown fill rule {self.fill_rule!r}; use one of {FILL_RULES}")
        self.contours = [np.asarray(c, dtype=float).reshape(-1, 4, 2) for c in self.contours]
        self.validate()

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_bezier_points(cls, splines, fill_rule: str = "nonzero", source=None) -> "Outline":
        """From Blender's form: per cyclic spline, arrays `co`, `handle_left`, `handle_right` (n, 2)."""
        contours = []
        for k, (co, left, right) in enumerate(splines):
            co, left, right = (np.asarray(a, float).reshape(-1, 2) for a in (co, left, right))
            if not (len(co) == len(left) == len(right)):
                raise OutlineError(f"spline {k}: co, handle_left and handle_right differ in length")
            if len(co) < 2:
                raise OutlineError(f"spline {k} has {len(co)} point(s); a closed contour needs 2 or more")
            contours.append(bezier_segments(co, left, right))
        return cls(contours, fill_rule=fill_rule, source=dict(source or {}))

    def to_bezier_points(self):
        """Inverse of `from_bezier_points`: per contour (co, handle_left, handle_right)."""
        out = []
        for c in self.contours:
            co = c[:, 0]
            right = c[:, 1]
            left = np.roll(c[:, 2], 1, axis=0)
            out.append((co.copy(), left, right.copy()))
        return out

    # -- checks ------------------------------------------------------------------------------
    def validate(self) -> None:
        if not self.contours:
            raise OutlineError("the outline has no contours (an empty glyph such as a space); pick a letter with ink")
        for k, c in enumerate(self.contours):
            if len(c) == 0:
                raise OutlineError(f"contour {k} has no segments")
            if not np.all(np.isfinite(c)):
                raise OutlineError(f"contour {k} has non-finite (NaN or infinite) coordinates")
            ends, starts = c[:, 3], np.roll(c[:, 0], -1, axis=0)
            size = max(float(np.ptp(c.reshape(-1, 2), axis=0).max()), 1e-300)
            gap = float(np.abs(ends - starts).max())
            if gap > 1e-6 * size:
                raise OutlineError(
                    f"contour {k} is open (a gap of {gap:.3g} units between consecutive segments); "
                    "close the path (in Blender: toggle Cyclic) before computing modes")

    # -- geometry ----------------------------------------------------------------------------
    @property
    def control_points(self) -> np.ndarray:
        return np.concatenate([c.reshape(-1, 2) for c in self.contours])

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounds of the flattened ink (control points can lie outside the curve)."""
        pts = np.concatenate(self.flatten(16))
        return float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()), float(pts[:, 1].max())

    def flatten(self, pieces_per_segment: int = 16) -> list[np.ndarray]:
        """Each contour as a closed polyline `(n_segments * pieces, 2)` (the closing point omitted)."""
        t = np.linspace(0.0, 1.0, pieces_per_segment, endpoint=False)
        basis = np.stack([(1 - t) ** 3, 3 * t * (1 - t) ** 2, 3 * t ** 2 * (1 - t), t ** 3], axis=1)
        return [np.einsum("pk,skd->spd", basis, c).reshape(-1, 2) for c in self.contours]

    def signed_areas(self, pieces_per_segment: int = 16) -> np.ndarray:
        return np.array([shoelace_area(p) for p in self.flatten(pieces_per_segment)])

    def transformed(self, transform: CanvasTransform) -> "Outline":
        return Outline([transform.to_canvas(c) for c in self.contours], self.fill_rule, dict(self.source))

    def canvas_transform(self, canvas: float = CANVAS_SIZE, height: float = GLYPH_HEIGHT,
                         max_width: float = GLYPH_MAX_WIDTH) -> CanvasTransform:
        """Set the ink about `height` px tall (or `max_width` wide if wider), centred on the canvas."""
        x0, y0, x1, y1 = self.bounds()
        w, h = x1 - x0, y1 - y0
        size = max(w, h)
        if not (1e-4 <= size <= 1e7):
            raise OutlineError(
                f"the outline is {size:.3g} units across; expected between 1e-4 and 1e7 units. "
                "Apply the object's scale or rescale the curve")
        if min(w, h) <= 1e-9 * size:
            raise OutlineError("the outline has no area (all points lie on a line); pick a glyph with ink")
        scale = min(height / h, max_width / w)
        return CanvasTransform(scale, canvas / 2 - scale * (x0 + x1) / 2, canvas / 2 + scale * (y0 + y1) / 2)


def bezier_segments(co, left, right) -> np.ndarray:
    """A closed spline's cubics (n, 4, 2, ...) from its points and handles (n, 2, ...) in Blender's
    form; for displacements (n, 2, n_modes) too, since a cubic is linear in its control points."""
    nxt = np.roll(np.arange(len(co)), -1)
    return np.stack([co, right, left[nxt], co[nxt]], axis=1)


def shoelace_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def winding_numbers(points: np.ndarray, polygons: list[np.ndarray]) -> np.ndarray:
    """Winding number of every point with respect to all closed polylines together."""
    points = np.asarray(points, float).reshape(-1, 2)
    total = np.zeros(len(points), dtype=int)
    px, py = points[:, 0:1], points[:, 1:2]
    for poly in polygons:
        a, b = poly, np.roll(poly, -1, axis=0)
        ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
        cross = (bx - ax) * (py - ay) - (px - ax) * (by - ay)
        up = (ay <= py) & (by > py) & (cross > 0)
        down = (ay > py) & (by <= py) & (cross < 0)
        total += up.sum(axis=1) - down.sum(axis=1)
    return total


def filled(winding: np.ndarray, fill_rule: str) -> np.ndarray:
    """Where winding numbers are ink under a fill rule."""
    return winding != 0 if fill_rule == "nonzero" else winding % 2 == 1


def _arrangement(outline: Outline, pieces_per_segment: int):
    """The faces of the contours' linework (slivers dropped), a point inside each, its winding
    number, and the sliver area."""
    rings = [p for p in outline.flatten(pieces_per_segment) if len(p) >= 2]
    lines = unary_union([LineString(np.vstack([r, r[:1]])) for r in rings])
    x0, y0, x1, y1 = lines.bounds
    sliver = SLIVER_AREA * max((x1 - x0) * (y1 - y0), 1e-300)
    faces = [f for f in polygonize(lines) if f.area > sliver]
    reps = np.array([f.representative_point().coords[0] for f in faces]).reshape(-1, 2)
    return faces, reps, winding_numbers(reps, rings), sliver


def filled_region(outline: Outline, pieces_per_segment: int = 16):
    """The ink as a shapely (Multi)Polygon, resolved by the outline's fill rule.

    The contours' linework is split into the faces of its arrangement; a face is ink when its
    winding number passes the fill rule. This resolves overlapping contours (common in variable
    fonts) and counters alike.
    """
    faces, _, wn, sliver = _arrangement(outline, pieces_per_segment)
    if not faces:
        raise OutlineError("the outline encloses no area; pick a glyph with ink")
    inside = filled(wn, outline.fill_rule)
    region = _without_slivers(unary_union([f for f, keep in zip(faces, inside) if keep]), sliver)
    if region.is_empty or region.area <= 0:
        raise OutlineError("the outline encloses no filled area under its fill rule; check contour directions")
    region = shapely.normalize(region)
    if not region.is_valid:
        raise OutlineError(
            f"the outline touches itself ({shapely.is_valid_reason(region)}); separate the touching contours")
    _reject_touching_rings(region)
    return region


def fill_rule_like(outline: Outline, ink, pieces_per_segment: int = 16) -> tuple[str, bool]:
    """The fill rule under which `outline` fills most nearly `ink` (a shapely region, e.g. the
    triangles a renderer drew for it), and False; or, when that reading cannot be meshed (an
    overlap drawn as a hole that touches the outline), the other rule and True.

    The rules differ only where contours overlap. There a renderer's own reading is the one its
    users see, unless it pinches the ink to nothing: then the font's (TrueType and CFF fill by
    nonzero winding: overlaps are ink).
    """
    faces, reps, wn, _ = _arrangement(outline, pieces_per_segment)
    if not faces:
        return outline.fill_rule, False
    drawn = shapely.contains_xy(ink, reps[:, 0], reps[:, 1])
    area = np.array([f.area for f in faces])
    ranked = sorted(FILL_RULES, key=lambda rule: (area[filled(wn, rule) != drawn].sum(), rule != outline.fill_rule))
    errors = []
    for rule in ranked:
        try:
            filled_region(Outline(outline.contours, rule), pieces_per_segment)
            return rule, rule != ranked[0]
        except OutlineError as exc:
            errors.append(exc)
    raise errors[0]  # what is wrong with the outline as it is drawn


def _without_slivers(region, sliver: float):
    """The region without holes of sliver size (left where a sliver face was not ink)."""
    kept = [Polygon(p.exterior, [h for h in p.interiors if Polygon(h).area > sliver]) for p in polygons_of(region)]
    return unary_union([p for p in kept if p.area > sliver])


def touching_point(region):
    """Where two rings of the ink meet (they pinch a mesh to nothing there), or None."""
    rings = [ring for poly in polygons_of(region) for ring in [poly.exterior, *poly.interiors]]
    for i in range(len(rings)):
        for j in range(i + 1, len(rings)):
            if rings[i].intersects(rings[j]):
                return rings[i].intersection(rings[j]).representative_point().coords[0]
    return None


def _reject_touching_rings(region) -> None:
    point = touching_point(region)
    if point is not None:
        raise OutlineError(f"the outline touches itself near ({point[0]:.4g}, {point[1]:.4g}); "
                           "move the contours apart or merge them")


def polygons_of(region) -> list[Polygon]:
    return list(region.geoms) if hasattr(region, "geoms") else [region]
