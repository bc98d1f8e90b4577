"""A differentiable rasterizer for closed cubic Bézier outlines, in plain torch (no diffvg).

Every frame of a batch is a glyph outline: closed contours of cubic segments in canvas pixels
(x right, y down; pixel (i, j) is the square [j, j + 1] × [i, i + 1]). All frames share one
topology (which segments form which contour), so a batch is a tensor `[F, S, 4, 2]` and a
`Topology`. The output is the box-filtered coverage of every pixel, `[F, H, W]` in [0, 1], a
differentiable function of every control point.

How (the method of font rasterizers such as font-rs and stb_truetype):

1. Flatten each cubic into a fixed number of straight pieces. The piece ends are fixed linear
   combinations of the control points, so the computation has the same shape for every frame and
   its gradient reaches every control point.
2. Split the pieces wherever they cross an integer row line, then an integer column line, so that
   every piece lies in one pixel cell. The number of crossings varies per piece; the split is a
   ragged expansion (`repeat_interleave`), never a Python loop.
3. A piece descending by `dy` in cell (row, col) covers the part of that row to its right. Within
   its own cell that is `dy · (1 - f)`, where `f` is the piece's mean x inside the cell; every cell
   further right gets all of `dy`. So add `dy · (1 - f)` to the cell and `dy · f` to its right
   neighbour, and a cumulative sum along x spreads the rest. The result is the integral of the
   winding number over each pixel: exact area coverage, which is what diffvg's prefilter
   approximates.
4. Map the winding integral `w` to coverage: nonzero `min(|w|, 1)`, even-odd
   `1 - |1 - (|w| mod 2)|`. This is exact wherever a pixel sees winding numbers 0 and ±1 only (every
   pixel of a font glyph without overlapping contours); in a pixel where two overlapping contours
   cross, the clamp of the integral is an approximation, as in every font rasterizer.

Geometry left of the canvas still carries its winding to the row (its pieces are clamped onto
x = 0); geometry right of the canvas, above it or below it contributes nothing and is dropped.
Memory is bounded: a batch that would cut into more than `MAX_PIECES_PER_CHUNK` cell pieces is
rasterized a few frames at a time under activation checkpointing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from torch.utils.checkpoint import checkpoint

FILL_RULES = ("nonzero", "evenodd")

# Pieces per cubic when flattening. A piece's chord strays from the curve by about 1 / pieces² of the
# segment's bend: at 32, round letters 192 px tall stay within 0.01 of the curve's coverage (at 16,
# 0.04). The cost hardly depends on it: cutting pieces at pixel lines dominates.
PIECES_PER_SEGMENT = 32

# A gap of g px between a segment's end and the next segment's start leaks at most g of coverage
# into the pixels right of it; this keeps float32 round-off of a shared point legal and real gaps out.
CLOSURE_TOLERANCE_PX = 1e-3

# Frames are rasterized in chunks of at most this many cell pieces (step 2), each chunk under
# activation checkpointing, when a batch would need more: about 100 MB of forward + backward state.
# A glyph on a 320 px canvas needs about 2 000 pieces per frame; the bound matters for outlines an
# optimizer has crumpled or blown up.
MAX_PIECES_PER_CHUNK = 1_000_000


class RasterError(ValueError):
    """Input the rasterizer cannot draw faithfully; the message names the problem and the fix."""


@dataclass(frozen=True)
class Topology:
    """Which of a frame's segments form which closed contour.

    `contour_lengths[k]` is the number of cubic segments of contour k; contour k is the segments
    `sum(contour_lengths[:k])` onwards, in order, its last segment ending where its first starts.
    The rasterizer itself only needs the set of pieces; the topology lets it check that every
    contour is closed, since an open one would leak winding into the rest of the row.
    """

    contour_lengths: tuple[int, ...]

    def __post_init__(self):
        lengths = tuple(int(n) for n in self.contour_lengths)
        if not lengths:
            raise RasterError("the topology has no contours (an empty frame, such as a space); "
                              "rasterize a glyph with ink")
        if min(lengths) < 1:
            raise RasterError(f"contour {lengths.index(min(lengths))} has {min(lengths)} segments; "
                              "every contour needs at least one segment (drop empty contours)")
        object.__setattr__(self, "contour_lengths", lengths)

    @classmethod
    def of_outline(cls, outline) -> "Topology":
        """The topology of a `modal_core.Outline`."""
        return cls(tuple(len(c) for c in outline.contours))

    @property
    def num_segments(self) -> int:
        return sum(self.contour_lengths)

    def next_segment(self) -> np.ndarray:
        """For every segment, the index of the segment that follows it in its contour."""
        following = np.arange(1, self.num_segments + 1)
        ends = np.cumsum(self.contour_lengths)
        following[ends - 1] = ends - np.asarray(self.contour_lengths)
        return following


def frames_from_outlines(outlines: Sequence, *, dtype=torch.float32, device=None
                         ) -> tuple[torch.Tensor, Topology]:
    """Stack `modal_core.Outline`s (already in canvas pixels) into a batch `[F, S, 4, 2]`.

    All outlines must have the same topology: the same number of contours with the same number of
    segments each, as the frames of one animated glyph do.
    """
    if len(outlines) == 0:
        raise RasterError("no frames were given; pass at least one outline")
    topology = Topology.of_outline(outlines[0])
    for f, outline in enumerate(outlines[1:], start=1):
        lengths = Topology.of_outline(outline).contour_lengths
        if lengths != topology.contour_lengths:
            raise RasterError(
                f"frame {f} has contours of {list(lengths)} segments but frame 0 has "
                f"{list(topology.contour_lengths)}; all frames must share one topology — build them by "
                "moving the control points of one outline, or resample the outlines to the same segments")
    frames = np.stack([np.concatenate(outline.contours) for outline in outlines])
    return torch.as_tensor(frames, dtype=dtype, device=device), topology


def flatten_cubics(segments: torch.Tensor, pieces_per_segment: int) -> torch.Tensor:
    """Straight pieces `[..., S * pieces, 2, 2]` (start, end) along cubic segments `[..., S, 4, 2]`.

    Each segment is cut at the uniform parameters t = k / pieces; both ends of a segment are its
    own end control points exactly, so a closed contour flattens to a closed polyline.
    """
    t = torch.linspace(0.0, 1.0, pieces_per_segment + 1, dtype=segments.dtype, device=segments.device)
    bernstein = torch.stack([(1 - t) ** 3, 3 * t * (1 - t) ** 2, 3 * t ** 2 * (1 - t), t ** 3], dim=1)
    points = torch.einsum("pk,...skd->...spd", bernstein, segments)
    pieces = torch.stack([points[..., :-1, :], points[..., 1:, :]], dim=-2)
    return pieces.flatten(-4, -3)


def coverage(frames: torch.Tensor, topology: Topology | Sequence[int], height: int, width: int, *,
             fill_rule: str = "nonzero", pieces_per_segment: int = PIECES_PER_SEGMENT) -> torch.Tensor:
    """Box-filtered coverage `[F, height, width]` in [0, 1] of a batch of outlines.

    `frames` is `[F, S, 4, 2]`, float32 or float64, on any device: the cubic segments of every
    frame in canvas pixels, grouped into contours by `topology` (or its list of contour lengths).
    `fill_rule` is "nonzero" (what fonts use) or "evenodd". Differentiable with respect to `frames`.
    """
    topology = topology if isinstance(topology, Topology) else Topology(tuple(topology))
    _check_arguments(frames, topology, height, width, fill_rule, pieces_per_segment)
    pieces = flatten_cubics(frames, pieces_per_segment)
    chunks = _frame_chunks(pieces.detach(), height, width)
    if len(chunks) == 1:
        winding = _winding_integral(pieces, height, width)
    else:
        checkpointed = torch.is_grad_enabled() and pieces.requires_grad
        winding = torch.cat([
            checkpoint(_winding_integral, pieces[chunk], height, width, use_reentrant=False)
            if checkpointed else _winding_integral(pieces[chunk], height, width)
            for chunk in chunks])
    magnitude = winding.abs()
    if fill_rule == "nonzero":
        return magnitude.clamp(max=1.0)
    return 1.0 - (1.0 - torch.remainder(magnitude, 2.0)).abs()


def composite(coverage: torch.Tensor, ink=(0.0, 0.0, 0.0), background=(1.0, 1.0, 1.0)) -> torch.Tensor:
    """RGB frames `[F, 3, H, W]`: `ink` over `background` where `coverage` `[F, H, W]` says.

    `ink` and `background` are RGB colours (three numbers or a tensor `[3]`) or images broadcastable
    to `[F, 3, H, W]`; the result is differentiable with respect to all three inputs.
    """
    ink = _as_rgb(ink, coverage)
    background = _as_rgb(background, coverage)
    return background + coverage[:, None] * (ink - background)


# -- internals ----------------------------------------------------------------------------------

def _as_rgb(color, like: torch.Tensor) -> torch.Tensor:
    color = torch.as_tensor(color, dtype=like.dtype, device=like.device)
    if color.shape == (3,):
        color = color[:, None, None]
    try:
        torch.broadcast_shapes(color.shape, (like.shape[0], 3, *like.shape[1:]))
    except RuntimeError as exc:
        raise RasterError(f"a colour of shape {tuple(color.shape)} does not fit frames of shape "
                          f"{(like.shape[0], 3, *like.shape[1:])}; pass three numbers or an image "
                          "[3, H, W] or [F, 3, H, W]") from exc
    return color


def _check_arguments(frames, topology: Topology, height, width, fill_rule, pieces_per_segment) -> None:
    if fill_rule not in FILL_RULES:
        raise RasterError(f"unknown fill rule {fill_rule!r}; use one of {FILL_RULES}")
    if not (isinstance(height, int) and isinstance(width, int) and height > 0 and width > 0):
        raise RasterError(f"the canvas must be positive integer pixels, got {height!r} × {width!r}")
    if not (isinstance(pieces_per_segment, int) and pieces_per_segment >= 1):
        raise RasterError(f"pieces_per_segment must be a positive integer, got {pieces_per_segment!r}")
    if not isinstance(frames, torch.Tensor):
        raise RasterError(f"frames must be a torch tensor [F, S, 4, 2], got {type(frames).__name__}; "
                          "use frames_from_outlines or torch.as_tensor")
    if frames.dtype not in (torch.float32, torch.float64):
        raise RasterError(f"frames are {frames.dtype}; convert them to float32 or float64")
    if frames.ndim != 4 or frames.shape[2:] != (4, 2):
        raise RasterError(f"frames have shape {tuple(frames.shape)}; expected [F, S, 4, 2] "
                          "(frames, segments, four control points, x and y)")
    if frames.shape[0] == 0:
        raise RasterError("the batch has no frames; pass at least one")
    if frames.shape[1] == 0:
        raise RasterError("the frames have no segments (an empty frame, such as a space); "
                          "rasterize a glyph with ink")
    if frames.shape[1] != topology.num_segments:
        raise RasterError(f"the frames have {frames.shape[1]} segments but the topology has "
                          f"{topology.num_segments} (contours of {list(topology.contour_lengths)}); "
                          "pass the topology these frames were built with")
    points = frames.detach()
    finite = torch.isfinite(points).all(dim=3).all(dim=2)
    if not bool(finite.all()):
        frame, segment = (int(i) for i in torch.nonzero(~finite)[0])
        raise RasterError(f"frame {frame}, segment {segment} has NaN or infinite coordinates; the "
                          "outline is broken upstream (often a diverging optimizer: lower its step size)")
    following = torch.as_tensor(topology.next_segment(), device=points.device)
    gap = (points[:, :, 3] - points[:, following, 0]).abs().amax(dim=2)
    if bool((gap > CLOSURE_TOLERANCE_PX).any()):
        frame, segment = (int(i) for i in torch.nonzero(gap > CLOSURE_TOLERANCE_PX)[0])
        contour = int(np.searchsorted(np.cumsum(topology.contour_lengths), segment, side="right"))
        raise RasterError(
            f"frame {frame}: contour {contour} is open — segment {segment} ends {float(gap[frame, segment]):.3g} px "
            f"from where the next segment starts; close the contour (each segment must end where the next "
            f"begins, the last where the first begins) or pass the topology the frames were built with")


def _integer_crossings(low: torch.Tensor, high: torch.Tensor, upper: int):
    """First and last integer strictly between `low` and `high` and within [0, upper], and how many."""
    first = torch.clamp(torch.floor(low) + 1, min=0)
    last = torch.clamp(torch.ceil(high) - 1, max=upper)
    count = torch.clamp(last - first + 1, min=0, max=upper + 1).long()
    return first, last, count


def _frame_chunks(pieces: torch.Tensor, height: int, width: int) -> list[slice]:
    """Consecutive frames grouped so each group needs at most MAX_PIECES_PER_CHUNK cell pieces.

    The count per frame is an upper bound (each straight piece, plus its row and column crossings
    inside the canvas), computed before splitting anything.
    """
    x, y = pieces[..., 0], pieces[..., 1]
    bound = pieces.shape[1] + sum(
        _integer_crossings(c.amin(dim=2), c.amax(dim=2), size)[2].sum(dim=1)
        for c, size in ((x, width), (y, height)))
    chunks, start, total = [], 0, 0
    for frame, pieces_in_frame in enumerate(bound.tolist()):
        if frame > start and total + pieces_in_frame > MAX_PIECES_PER_CHUNK:
            chunks.append(slice(start, frame))
            start, total = frame, 0
        total += pieces_in_frame
    chunks.append(slice(start, len(bound)))
    return chunks


def _split_at_integer_lines(starts: torch.Tensor, ends: torch.Tensor, axis: int, upper: int):
    """Split straight pieces `[N, 2]` wherever coordinate `axis` crosses an integer in [0, upper].

    Returns the new pieces' starts and ends, in order along each original piece, and the index of
    the original piece each came from. Beyond [0, upper] nothing is split: what lies there stays
    one piece, which the caller drops or clamps. A crossing point has its `axis` coordinate set to
    the integer exactly and the other interpolated, so its gradient flows through the interpolation.
    """
    n = starts.shape[0]
    a0, a1 = starts[:, axis].detach(), ends[:, axis].detach()
    first, last, count = _integer_crossings(torch.minimum(a0, a1), torch.maximum(a0, a1), upper)
    index = torch.arange(n, device=starts.device)
    num_crossings = int(count.sum())  # the one host sync of the split

    crossing_owner = torch.repeat_interleave(index, count, output_size=num_crossings)
    first_crossing = torch.cumsum(count, 0) - count
    rank = torch.arange(crossing_owner.shape[0], device=starts.device) - first_crossing[crossing_owner]
    line = torch.where((a1 > a0)[crossing_owner], first[crossing_owner] + rank, last[crossing_owner] - rank)
    s, e = starts[crossing_owner], ends[crossing_owner]
    other = 1 - axis
    t = (line - s[:, axis]) / (e[:, axis] - s[:, axis])  # never 0/0: a crossing lies strictly inside
    interpolated = s[:, other] + t * (e[:, other] - s[:, other])
    crossings = torch.stack((line, interpolated) if axis == 0 else (interpolated, line), dim=1)

    # piece i becomes count[i] + 1 pieces: start → crossing 0 → … → crossing count[i] - 1 → end
    owner = torch.repeat_interleave(index, count + 1, output_size=n + num_crossings)
    part = torch.arange(owner.shape[0], device=starts.device) - first_crossing[owner] - owner
    table = torch.cat([starts, ends, crossings])
    crossing_slot = 2 * n + first_crossing[owner] + part
    start_slot = torch.where(part == 0, owner, crossing_slot - 1)
    end_slot = torch.where(part == count[owner], n + owner, crossing_slot)
    return table[start_slot], table[end_slot], owner


def _winding_integral(pieces: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Integral of the winding number over every pixel, `[F, height, width]`, of pieces `[F, E, 2, 2]`."""
    num_frames, num_pieces = pieces.shape[:2]
    frame = torch.arange(num_frames, device=pieces.device).repeat_interleave(num_pieces)
    starts, ends = pieces[:, :, 0].reshape(-1, 2), pieces[:, :, 1].reshape(-1, 2)

    starts, ends, owner = _split_at_integer_lines(starts, ends, axis=1, upper=height)
    # No piece crosses a row line now, so the row that contains it is the floor of its smaller y,
    # an exact value. (The floor of its midpoint is not: in float32 a piece from one float step
    # short of a line to the line has a midpoint that rounds onto the line, i.e. into the next row.)
    # A piece lying on a pixel line borders two cells. Its contribution has the same value seen from
    # either, but each side gives a different one-sided derivative; count it half in each, so its
    # gradient is their mean (what central differences measure) instead of vanishing when the side
    # it was assigned to is empty. Fonts put whole edges on pixel lines (`canvas_transform` sets the
    # baseline and cap height on whole pixels). Whether a piece lies on a row line is decided here,
    # before the column split: there a nearly level piece's column crossing can round onto the row
    # line, and that sliver belongs to its own row only.
    y0, y1 = starts[:, 1].detach(), ends[:, 1].detach()
    row = torch.floor(torch.minimum(y0, y1))
    on_row_line = (y0 == y1) & (y0 == row)
    # Pieces above or below the canvas touch no pixel. Row `height` stays: a piece lying on the
    # canvas's bottom line borders the last row.
    kept = torch.nonzero((row >= 0) & (row <= height)).squeeze(1)  # one host sync, not one per tensor
    starts, ends, frame, row, on_row_line = (
        starts[kept], ends[kept], frame[owner[kept]], row[kept], on_row_line[kept])

    starts, ends, owner = _split_at_integer_lines(starts, ends, axis=0, upper=width)
    frame, row, on_row_line = frame[owner], row[owner], on_row_line[owner]
    x0, x1 = starts[:, 0].detach(), ends[:, 0].detach()
    col = torch.floor(torch.minimum(x0, x1))  # the column that contains the piece, as for rows
    on_col_line = (x0 == x1) & (x0 == col)
    rows = torch.stack([row, row - on_row_line.to(row.dtype)])
    mid_x = 0.5 * (starts[:, 0] + ends[:, 0])
    # Left of the canvas a piece clamps onto x = 0 (col 0, f = 0): it keeps its whole cover for the
    # row. Right of it, col W - 1 with f = 1 puts everything in the spare column W, which is dropped.
    cols = torch.stack([col, col - on_col_line.to(col.dtype)]).clamp(0, width - 1)
    f = mid_x.clamp(0, width) - cols
    on_canvas = (rows >= 0) & (rows < height)
    dy = torch.where(on_canvas, 0.5 * (ends[:, 1] - starts[:, 1]), 0.0)

    cell = (frame * height + rows.clamp(0, height - 1).long()) * (width + 1) + cols.long()
    accumulated = torch.zeros(num_frames * height * (width + 1), dtype=pieces.dtype, device=pieces.device)
    accumulated = accumulated.index_add(0, torch.cat([cell, cell + 1]).reshape(-1),
                                        torch.cat([dy - dy * f, dy * f]).reshape(-1))
    return accumulated.view(num_frames, height, width + 1)[:, :, :width].cumsum(dim=2)
