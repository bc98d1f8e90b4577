"""Whether a modal curve is still what Compute Modes made of it: its shape keys, its points and its
stored basis, compared as plain data.

Every operator on a modal curve reads its shape keys by name and its basis record by field; a key
deleted, renamed or moved by hand, points edited, or a record changed by a script would make them
fail half-way (or write drivers onto the wrong keys). `basis_problem` says what is wrong first, so
nothing is written. `curve_record` is what Compute Modes adds to the basis record for the check:
the points per spline and the Basis shape they had.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .stored import StoredBasis

REST_TOLERANCE_PX = 0.01  # canvas px a Basis point may drift (float32 storage) before it counts as edited


@dataclass
class CurveState:
    """What the check reads off a curve object."""
    key_names: list[str]  # its shape keys, in order (the reference key first)
    spline_counts: list[int]  # Bézier points per spline; -1 for a spline of another type
    key_lengths: list[int]  # points each shape key holds, in key order
    basis_rest: np.ndarray  # (3n, 2) the reference key's co, then handle_left, then handle_right


def curve_record(spline_counts, rest) -> dict:
    """The fields of the basis record that the check compares against: `rest` (3n, 2) as
    `CurveState.basis_rest` reads it."""
    return {"spline_counts": np.asarray(spline_counts, np.int32),
            "rest": np.ascontiguousarray(rest, float).ravel()}


def _record_problem(record, mode_names: list[str]) -> str | None:
    """Why the record cannot be this curve's basis (unreadable, or inconsistent in itself)."""
    try:
        stored = StoredBasis.from_record(record)
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        return f"its stored basis is damaged ({type(exc).__name__}: {exc})"
    n_points = len(stored.point_parts)
    problems = (
        ([m.name for m in stored.modes] != mode_names, "its stored basis lists other modes than its sliders"),
        (stored.key_units.shape != (len(mode_names),) or not np.all(np.isfinite(stored.key_units))
         or np.any(stored.key_units <= 0), "its stored basis has unusable key units"),
        (stored.weights.shape[0] != len(stored.part_names), "its stored basis has part weights for other parts"),
        (n_points and not 0 <= stored.point_parts.min() <= stored.point_parts.max() < len(stored.part_names),
         "its stored basis labels points with parts it does not have"),
        ("spline_counts" in record and sum(int(n) for n in record["spline_counts"]) != n_points,
         "its stored basis counts other points than it labels"),
        ("rest" in record and len(record["rest"]) != 6 * n_points, "its stored rest shape has the wrong size"),
    )
    return next((message for failed, message in problems if failed), None)


def basis_problem(record, mode_names: list[str], expected_keys: list[str], curve: CurveState) -> str | None:
    """What no longer matches between a curve and its basis record, or None. `expected_keys`: the
    reference key and one key per mode, in the order Compute Modes made them (keys after them, like
    a sculpted base, are the designer's and are left alone)."""
    problem = _record_problem(record, mode_names)
    if problem:
        return problem
    if not curve.key_names:
        return "it has no shape keys (removed by hand?)"
    missing = next((name for name in expected_keys if name not in curve.key_names), None)
    if missing is not None:
        return f"shape key '{missing}' is missing (deleted or renamed by hand?)"
    if curve.key_names[:len(expected_keys)] != expected_keys:
        found, want = next((name, want) for name, want in zip(curve.key_names, expected_keys) if name != want)
        return f"shape key '{found}' is where '{want}' belongs (moved by hand?)"
    n_points = sum(curve.spline_counts)
    recorded = [int(n) for n in record["spline_counts"]] if "spline_counts" in record else None
    if min(curve.spline_counts, default=0) < 0 or (
            recorded != curve.spline_counts if recorded is not None else n_points != len(record["point_parts"])):
        return "its points were edited (added, deleted or made non-Bézier)"
    short = next((name for name, n in zip(curve.key_names, curve.key_lengths) if n != n_points), None)
    if short is not None:
        return f"shape key '{short}' holds other points than the curve"
    if "rest" in record:
        scale = float(record["transform"][0])  # canvas px per source unit
        drift = np.abs(curve.basis_rest - np.asarray(record["rest"], float).reshape(-1, 2)).max(initial=0.0) * scale
        if not drift <= REST_TOLERANCE_PX:  # NaN counts as moved
            return f"its Basis shape was edited (points moved by up to {drift:.2g} px)"
    return None
