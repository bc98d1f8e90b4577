"""A clip: the same N outline points logged in each of T frames, `[T, N, 2]`, with contour ids.

Every method the paper compares logs its outline this way, so motion is read straight off the
table rather than estimated from pixels. Points of one contour are consecutive and in order along
it, and the contour closes from its last point back to its first. The points are either samples
along each contour (a closed polyline) or, with `cubic`, the cubic Bézier control points the
backend logs: three per segment (the on-curve point, its outgoing handle, the next point's incoming
handle). The motion metrics read the points as they are, as the paper reads control points; only
drawing the ink flattens the cubics. Coordinates are canvas pixels, y down (the backend's
convention), unless `y_up` says they are font/Blender units; only drawing the ink cares which.

On disk:

- `.npz`: `points` float `[T, N, 2]`, `contour_ids` int `[N]`; optional 0-d `letter`, `family`,
  `y_up`, `cubic`, `fill_rule`.
- `.json`, flat (what `Clip.save` writes)::

      {"frames": [[[x, y], ...], ...],      # T frames, each the same N points
       "contour_ids": [0, 0, ..., 1, ...],  # one per point
       "letter": "K", "family": "DejaVu Sans", "y_up": false, "cubic": false, "fill_rule": "nonzero"}

- `.json`, nested: `"frames"` as T lists of contours, each a list of [x, y] points, the same
  contour sizes in every frame. This is the backend's `result.json` (sds_backend.protocol), whose
  points are cubic control points: a file carrying the protocol's `"protocol"` field is read as
  `cubic` unless it says otherwise. Its other fields (the drive, the caption, ...) are ignored.
"""
from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import ModalCoreError
from ..geometry.outline import FILL_RULES, Outline

MIN_FRAMES = 4  # jerk is a third difference: it needs four frames for one sample
MIN_CONTOUR_POINTS = 3
MIN_CUBIC_POINTS = 6  # two segments
FLATTEN_PIECES = 8  # chords per cubic when drawing a cubic clip's ink
META_FIELDS = ("letter", "family", "y_up", "cubic", "fill_rule")
META_TYPES = {"letter": str, "family": str, "y_up": bool, "cubic": bool, "fill_rule": str}
# px, font units or Blender units all sit far below this; beyond it a float keeps no digit of a
# frame-to-frame motion and every metric would read n/a
MAX_COORDINATE = 1e9


class ClipError(ModalCoreError):
    """The clip table cannot be measured: wrong shape, non-finite, too short, unreadable file."""


@dataclass(frozen=True)
class Clip:
    points: np.ndarray  # (T, N, 2)
    contour_ids: np.ndarray  # (N,) contiguous runs 0, 0, ..., 1, 1, ...
    letter: str | None = None
    family: str | None = None
    y_up: bool = False
    cubic: bool = False  # points are Bézier control points, three per segment
    fill_rule: str = "nonzero"

    def __post_init__(self):
        points = np.asarray(self.points, dtype=float)
        ids = np.asarray(self.contour_ids)
        if points.ndim != 3 or points.shape[2] != 2:
            raise ClipError(f"a clip is a table [frames, points, 2]; got shape {points.shape}. "
                            "Log the same outline points, as (x, y) pairs, in every frame")
        n_frames, n_points = points.shape[:2]
        if n_frames < MIN_FRAMES:
            raise ClipError(f"the clip has {n_frames} frame(s); the metrics need at least {MIN_FRAMES} "
                            "(jerk is a third time difference). Export the whole loop")
        bad = ~np.isfinite(points).all(axis=(1, 2))
        if bad.any():
            raise ClipError(f"frame(s) {np.flatnonzero(bad)[:8].tolist()} hold NaN or infinite coordinates; "
                            "the outline blew up there. Re-export the clip or drop those frames")
        largest = float(np.abs(points).max()) if points.size else 0.0
        if largest > MAX_COORDINATE:
            raise ClipError(f"the clip's coordinates reach {largest:.3g}, beyond {MAX_COORDINATE:.0e}; log them "
                            "in px, font units or Blender units (rescale the clip)")
        for name, kind in META_TYPES.items():
            value = getattr(self, name)
            if value is not None and type(value) is not kind:
                raise ClipError(f"the clip's {name!r} must be a {kind.__name__}, got {value!r}")
        if ids.shape != (n_points,) or not np.issubdtype(ids.dtype, np.integer):
            raise ClipError(f"contour_ids must be {n_points} integers, one per point; got shape {ids.shape} "
                            f"of {ids.dtype}")
        starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
        if len(np.unique(ids)) != len(starts):
            raise ClipError("a contour's points are not consecutive in contour_ids; list each contour's "
                            "points together, in order along it")
        sizes = np.diff(np.r_[starts, n_points])
        smallest = int(np.argmin(sizes))
        if sizes[smallest] < MIN_CONTOUR_POINTS:
            raise ClipError(f"contour {smallest} has {sizes[smallest]} point(s); a closed contour needs at "
                            f"least {MIN_CONTOUR_POINTS}. Drop it or sample it more densely")
        if self.cubic and (np.any(sizes % 3) or sizes.min() < MIN_CUBIC_POINTS):
            raise ClipError(f"contours of {sizes.tolist()} control points cannot be closed cubics, which have "
                            "three per segment and at least two segments; log the on-curve point and both "
                            "handles of every segment, or mark the clip as not cubic")
        if self.fill_rule not in FILL_RULES:
            raise ClipError(f"unknown fill rule {self.fill_rule!r}; use one of {FILL_RULES}")
        object.__setattr__(self, "points", points)
        # contiguous runs renumbered 0..C-1, so a contour's id is its index
        object.__setattr__(self, "contour_ids", np.repeat(np.arange(len(sizes)), sizes))

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_frames(cls, frames: Sequence[Sequence[np.ndarray]], **meta) -> "Clip":
        """From per-frame lists of contours, each `(n_k, 2)` points (the same n_k in every frame)."""
        if len(frames) == 0:
            raise ClipError("the clip has no frames; export at least one loop")
        sizes = [len(c) for c in frames[0]]
        for t, frame in enumerate(frames):
            if [len(c) for c in frame] != sizes:
                raise ClipError(f"frame {t} has contours of {[len(c) for c in frame]} points, frame 0 of "
                                f"{sizes}; every frame must log the same points")
        try:
            points = np.stack([np.concatenate([np.asarray(c, float).reshape(-1, 2) for c in f]) for f in frames])
        except (TypeError, ValueError) as exc:
            raise ClipError(f"every point must be a pair of numbers [x, y] ({exc})") from exc
        return cls(points, np.repeat(np.arange(len(sizes)), sizes), **meta)

    @classmethod
    def from_outlines(cls, outlines: Sequence[Outline], pieces_per_segment: int = 8, **meta) -> "Clip":
        """Frames that are outlines of one topology (a deformed glyph), sampled along their cubics."""
        meta.setdefault("fill_rule", outlines[0].fill_rule)
        return cls.from_frames([o.flatten(pieces_per_segment) for o in outlines], **meta)

    # -- geometry ----------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return self.points.shape[0]

    def rest_shape(self) -> np.ndarray:
        """The frame mean (paper: for a zero-mean drive, the template itself)."""
        return self.points.mean(axis=0)

    def edges(self) -> np.ndarray:
        return contour_edges(self.contour_ids)

    def outline_weights(self) -> np.ndarray:
        return outline_weights(self.rest_shape(), self.edges())

    def radius(self) -> float:
        """The letter's radius at rest: typical distance from its centre out to its outline."""
        return letter_radius(self.rest_shape(), self.outline_weights())

    def frame_contours(self, t: int) -> list[np.ndarray]:
        """Frame t's ink boundary as closed polylines, y down (as an image is drawn)."""
        points = self.points[t] * (1.0, -1.0) if self.y_up else self.points[t]
        if not self.cubic:
            return np.split(points, np.flatnonzero(np.diff(self.contour_ids)) + 1)
        return Outline(cubic_segments(points, self.contour_ids), self.fill_rule).flatten(FLATTEN_PIECES)

    # -- files -------------------------------------------------------------------------------
    def save(self, path) -> None:
        path = Path(path)
        meta = {k: getattr(self, k) for k in META_FIELDS if getattr(self, k) is not None}
        if path.suffix.lower() == ".npz":
            np.savez_compressed(path, points=self.points, contour_ids=self.contour_ids, **meta)
        elif path.suffix.lower() == ".json":
            path.write_text(json.dumps({"frames": self.points.tolist(),
                                        "contour_ids": self.contour_ids.tolist(), **meta}))
        else:
            raise ClipError(f"cannot write {path.name!r}: a clip is saved as .npz or .json")


def cubic_segments(points: np.ndarray, contour_ids: np.ndarray) -> list[np.ndarray]:
    """The protocol's control points (…, N, 2), three per segment (on-curve, out, in handle), as
    cubics per contour (…, n, 4, 2), for one frame or a stack of them."""
    out = []
    for c in np.split(points, np.flatnonzero(np.diff(contour_ids)) + 1, axis=-2):
        on = c[..., 0::3, :]
        out.append(np.stack([on, c[..., 1::3, :], c[..., 2::3, :], np.roll(on, -1, axis=-2)], axis=-2))
    return out


def contour_edges(contour_ids: np.ndarray) -> np.ndarray:
    """(N, 2) point pairs: each point to the next along its contour, the last back to the first.

    No edge ever joins two contours.
    """
    ids = np.asarray(contour_ids)
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    ends = np.r_[starts[1:], len(ids)] - 1
    following = np.arange(1, len(ids) + 1)
    following[ends] = starts
    return np.column_stack([np.arange(len(ids)), following])


def outline_weights(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Each point's share of the outline's length (half of its two edges), summing to 1.

    Averages "over the outline" then do not depend on how densely each stretch was sampled;
    for evenly spaced points they are the plain averages over points the paper describes.
    """
    i, j = edges.T
    length = np.linalg.norm(points[j] - points[i], axis=1)
    weights = 0.5 * (length + np.bincount(j, length, minlength=len(points)))
    total = weights.sum()
    if total <= 0:
        raise ClipError("the rest outline has no length (every point in one place); "
                        "log the outline's points, not one repeated point")
    return weights / total


def letter_radius(points: np.ndarray, weights: np.ndarray) -> float:
    """Outline-weighted mean distance from the outline's centroid."""
    centre = weights @ points
    return float(weights @ np.linalg.norm(points - centre, axis=1))


def load_clip(path) -> Clip:
    """A clip from `.npz` or `.json` (including the backend's `result.json`); see the module doc."""
    path = Path(path)
    if not path.is_file():
        raise ClipError(f"clip file {str(path)!r} does not exist; pass a .npz or .json clip")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return _clip_from_npz(path)
    if suffix == ".json":
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            reason = "nested too deeply" if isinstance(exc, RecursionError) else exc
            raise ClipError(f"{path.name!r} is not valid JSON ({reason}); pass a clip written by "
                            "Clip.save or the backend's result.json") from None
        except MemoryError:
            raise ClipError(f"{path.name!r} ({path.stat().st_size / 1e9:.2g} GB) does not fit in memory; "
                            "measure a shorter clip or fewer points") from None
        return clip_from_dict(data, path.name)
    raise ClipError(f"cannot read {path.name!r}: a clip is a .npz or .json file")


def _clip_from_npz(path: Path) -> Clip:
    try:
        with np.load(path, allow_pickle=False) as data:
            fields = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ClipError(f"{path.name!r} is not a readable .npz ({exc or type(exc).__name__})") from None
    except MemoryError:
        raise ClipError(f"{path.name!r} ({path.stat().st_size / 1e9:.2g} GB) does not fit in memory; "
                        "measure a shorter clip or fewer points") from None
    for key in ("points", "contour_ids"):
        if key not in fields:
            raise ClipError(f"{path.name!r} has no {key!r} array; a clip .npz holds 'points' [T, N, 2] "
                            "and 'contour_ids' [N]")
        # np.load hands a member that is no .npy (a raw pickle, say) back as bytes, unexecuted
        if not (isinstance(fields[key], np.ndarray) and fields[key].dtype.kind in "iuf"):
            raise ClipError(f"{path.name!r} is not a readable .npz (its {key!r} member is not a numeric "
                            "array); write the clip with Clip.save or numpy.savez")
    meta = {}
    for key in META_FIELDS:
        if key in fields:
            if fields[key].shape != ():
                raise ClipError(f"{path.name!r}: {key!r} must be one value, got an array of shape {fields[key].shape}")
            meta[key] = fields[key].item()
    return Clip(fields["points"], fields["contour_ids"], **meta)


def clip_from_dict(data, source: str = "the clip") -> Clip:
    if not isinstance(data, dict) or "frames" not in data:
        raise ClipError(f"{source} has no 'frames'; a clip JSON holds 'frames' (T frames of [x, y] points, "
                        "flat with 'contour_ids' or as lists of contours)")
    frames = data["frames"]
    if not (isinstance(frames, list) and frames and all(isinstance(f, list) and f for f in frames)):
        raise ClipError(f"{source}: 'frames' must be a non-empty list of frames, each a list of points "
                        "or of contours")
    meta = {k: data[k] for k in META_FIELDS if data.get(k) is not None}
    if "protocol" in data:
        meta.setdefault("cubic", True)  # the backend logs cubic control points
    if _is_nested(frames):
        return Clip.from_frames(frames, **meta)
    counts = [len(f) for f in frames]
    if len(set(counts)) > 1:
        odd = next(t for t, n in enumerate(counts) if n != counts[0])
        raise ClipError(f"{source}: frame {odd} has {counts[odd]} points but frame 0 has {counts[0]}; "
                        "every frame must log the same N outline points")
    if "contour_ids" not in data:
        raise ClipError(f"{source} says nothing about contours; add 'contour_ids' (one per point) or give "
                        "each frame as a list of contours")
    try:
        points = np.asarray(frames, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ClipError(f"{source}: every point must be a pair of numbers [x, y] ({exc})") from exc
    return Clip(points, np.asarray(data["contour_ids"]), **meta)


def _is_nested(frames: list) -> bool:
    """Frames as lists of contours (each a list of points) rather than lists of points."""
    first = frames[0][0]
    return isinstance(first, list) and bool(first) and isinstance(first[0], list)
