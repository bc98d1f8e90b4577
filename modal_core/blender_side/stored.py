"""A letter's basis as plain arrays and strings: what a .blend file keeps, and what it gives back.

Blender keeps custom (ID) properties in the file: flat numeric arrays, strings, lists of strings
and nested dicts of those. `StoredBasis.to_record` writes exactly that; `from_record` reads it
back without the solver, so a saved file carries its modes (mesh, fields, part weights, the
canvas transform, every mode's name and kind), the part of every curve point, and how far each
mode changes each stroke's width on the curve as drawn (what the presets' budget reads).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.outline import CanvasTransform, Outline
from ..geometry.parts import PART_COLOURS, mesh_pieces
from ..modes.basis import ModalBasis, ModeInfo
from ..modes.curve_modes import ModalCurve, modal_curve
from ..drive.turns import turn_rates
from ..modes.interpolate import interpolation_matrix
from ..modes.joints import Joints, find_joints

RECORD_VERSION = 2  # 2: the solved modes, per-mode key units and the optimizer's amplitude map


@dataclass
class StoredBasis:
    letter: str
    transform: CanvasTransform  # source units -> canvas px
    vertices: np.ndarray  # (N, 2) canvas px
    triangles: np.ndarray  # (T, 3)
    fields: np.ndarray  # (2N, n_modes) canvas px per unit α
    weights: np.ndarray  # (P, N) part blend weights (a partition of unity), for colours
    part_names: list[str]
    modes: list[ModeInfo]
    point_parts: np.ndarray  # (K,) part index of every curve control point, in spline order
    key_units: np.ndarray  # (n_modes,) px of α that each mode's shape key holds (its slider at 1)
    amplitude_map: np.ndarray  # (n_modes, n_modes) the optimizer's orthogonal coordinates (ModalBasis)
    # (2, P, n_modes) `stroke_width_rates` of the curve; None in a record written before them (no budget)
    stroke_rates: np.ndarray | None = None

    @classmethod
    def from_basis(cls, basis: ModalBasis, points: np.ndarray, key_units: np.ndarray,
                   curve: ModalCurve | None = None) -> "StoredBasis":
        """`points`: the curve's control points (source units), labelled with their part; `curve`:
        the basis's `ModalCurve` if at hand (else it is built again)."""
        labels = basis.partition.label_points(basis.transform.to_canvas(np.asarray(points, float)))
        if curve is None:
            t = basis.transform
            source = Outline([t.from_canvas(c) for c in basis.outline.contours], basis.outline.fill_rule)
            curve = modal_curve(source, basis.letter, basis=basis)
        return cls(basis.letter or "", basis.transform, basis.mesh.vertices, basis.mesh.triangles, basis.fields,
                   basis.partition.blend, list(basis.partition.names), list(basis.modes), labels,
                   np.asarray(key_units, float), basis.amplitude_map(), curve.stroke_rates())

    def to_record(self) -> dict:
        t = self.transform
        rates = {} if self.stroke_rates is None else {"stroke_rates": np.ravel(self.stroke_rates).astype(float)}
        return {
            "version": RECORD_VERSION,
            "letter": self.letter,
            "transform": [t.scale, t.tx, t.ty],
            "vertices": np.ascontiguousarray(self.vertices, float).ravel(),
            "triangles": np.ascontiguousarray(self.triangles, np.int32).ravel(),
            "fields": np.ascontiguousarray(self.fields, float).ravel(),
            "weights": np.ascontiguousarray(self.weights, float).ravel(),
            "part_names": list(self.part_names),
            "point_parts": np.ascontiguousarray(self.point_parts, np.int32),
            "mode_names": [m.name for m in self.modes],
            "mode_parts": [m.part for m in self.modes],
            "mode_kinds": [m.kind for m in self.modes],
            "mode_layers": [m.layer for m in self.modes],
            "eigenvalues": np.array([m.eigenvalue for m in self.modes], float),
            "retained": np.array([m.retained for m in self.modes], float),
            "key_units": np.ascontiguousarray(self.key_units, float),
            "amplitude_map": np.ascontiguousarray(self.amplitude_map, float).ravel(),
        } | rates

    def joints(self) -> Joints:
        return find_joints(self.vertices, self.triangles, self.weights, self.fields, self.modes, self.part_names)

    def turn_rates(self) -> np.ndarray:
        """Radians per px of α of every rotate mode, 0 for the others (`drive.turns`)."""
        return turn_rates(self.vertices, self.weights, self.fields, self.modes, self.part_names)

    def weights_at(self, points) -> np.ndarray:
        """Each part's blend weight (P, K) at K points in source units."""
        W = interpolation_matrix(self.vertices, self.triangles, self.transform.to_canvas(np.asarray(points, float)))
        return (W @ self.weights.T).T

    def separate_parts(self) -> list[str]:
        """The parts that are pieces of ink of their own (the dot of i, an accent): whole components
        of the mesh that no other part shares."""
        piece = mesh_pieces(self.triangles, len(self.vertices))
        label = self.weights.argmax(axis=0)
        return [name for r, name in enumerate(self.part_names)
                if (label == r).any() and np.all(label[np.isin(piece, piece[label == r])] == r)]

    @staticmethod
    def is_current(record) -> bool:
        """Whether a record (or nothing) was written by this version: older ones lack the key units."""
        if record is None or "version" not in record:
            return False
        version = record["version"]  # anything but this version's number (text, a list…) is not current
        return isinstance(version, (int, np.integer)) and not isinstance(version, bool) and version == RECORD_VERSION

    @classmethod
    def from_record(cls, record) -> "StoredBasis":
        """From `to_record`'s dict or Blender's IDPropertyGroup of it."""
        version = int(record["version"])
        rates = np.asarray(record["stroke_rates"], float) if "stroke_rates" in record else None
        if version != RECORD_VERSION:
            raise ValueError(f"stored basis version {version} is not {RECORD_VERSION}; recompute the modes")
        vertices = np.asarray(record["vertices"], float).reshape(-1, 2)
        modes = [ModeInfo(*info, float(lam), float(kept)) for *info, lam, kept in zip(
            record["mode_names"], record["mode_parts"], record["mode_kinds"], record["mode_layers"],
            np.asarray(record["eigenvalues"]), np.asarray(record["retained"]))]
        return cls(str(record["letter"]), CanvasTransform(*(float(v) for v in record["transform"])), vertices,
                   np.asarray(record["triangles"], np.int64).reshape(-1, 3),
                   np.asarray(record["fields"], float).reshape(2 * len(vertices), len(modes)),
                   np.asarray(record["weights"], float).reshape(-1, len(vertices)),
                   [str(n) for n in record["part_names"]], modes, np.asarray(record["point_parts"], np.int64),
                   np.asarray(record["key_units"], float),
                   np.asarray(record["amplitude_map"], float).reshape(len(modes), len(modes)),
                   None if rates is None else rates.reshape(2, -1, len(modes)))

    def sliders_to_alpha(self, values) -> np.ndarray:
        """α (px) of every mode from its shape key's slider value."""
        return self.key_units * np.asarray(values, float)

    def mesh_displaced(self, alpha: np.ndarray) -> np.ndarray:
        """The mesh vertices (N, 2) in source units with the modes at α (canvas px)."""
        moved = self.vertices + (self.fields @ np.asarray(alpha, float)).reshape(-1, 2)
        return self.transform.from_canvas(moved)

    def vertex_colours(self) -> np.ndarray:
        """RGB (N, 3) in 0..1: each part's colour, blended by the part weights across joints."""
        palette = np.array([[int(c[i:i + 2], 16) / 255 for i in (1, 3, 5)] for c in PART_COLOURS])
        colours = palette[np.arange(len(self.part_names)) % len(palette)]
        w = self.weights / np.maximum(self.weights.sum(axis=0), 1e-12)
        return w.T @ colours
