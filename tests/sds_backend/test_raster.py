"""The rasterizer against independent references: the shoelace area, a scanline reference sampled
far finer than a pixel, finite differences, and the errors bad input must raise."""
from functools import lru_cache

import numpy as np
import pytest
import shapely
import torch

from modal_core import Outline, filled_region, load_glyph
from modal_core.geometry.outline import line_to_cubic
from sds_backend import raster
from sds_backend.bench import default_font_path, wobbling_frames
from sds_backend.raster import (PIECES_PER_SEGMENT, RasterError, Topology, composite, coverage, flatten_cubics,
                                frames_from_outlines)

SIZE = 320
LETTERS = "ABOQK"


@lru_cache(maxsize=None)
def canvas_glyph(char: str) -> Outline:
    outline = load_glyph(default_font_path(), char)
    return outline.transformed(outline.canvas_transform())


def shifted(outline: Outline, dx: float, dy: float) -> Outline:
    return Outline([c + np.array([dx, dy]) for c in outline.contours])


def polygon_segments(points) -> np.ndarray:
    """A closed polygon as cubic segments `(n, 4, 2)`."""
    points = np.asarray(points, float)
    return np.stack([line_to_cubic(points[i], points[(i + 1) % len(points)]) for i in range(len(points))])


def render(outlines, fill_rule="nonzero", pieces=PIECES_PER_SEGMENT, dtype=torch.float32, size=SIZE):
    frames, topology = frames_from_outlines(outlines, dtype=dtype)
    return coverage(frames, topology, size, size, fill_rule=fill_rule, pieces_per_segment=pieces).numpy()


def reference_coverage(polygons, height, width, fill_rule, rows_per_pixel=256):
    """Coverage of closed polylines from `rows_per_pixel` scanlines through every pixel row.

    Along each scanline the winding number is exact between sorted crossings and the fill rule is
    applied to it point by point, so the only error is the quadrature across the scanlines: at most
    about 1 / (2 · rows_per_pixel) per pixel, even where an edge runs along a row or column. (A 16 × 16
    grid of point samples errs by up to 1/32 there: on DejaVu's B and K that is 0.031 against exact
    areas, too coarse to check 0.02. The 256 scanlines are the heights of the 16 × 16 samples of an
    n-rooks pattern.) Independent of the rasterizer: numpy, one scanline at a time, no cell areas.
    """
    starts = np.concatenate(polygons)
    ends = np.concatenate([np.roll(p, -1, axis=0) for p in polygons])
    rows = rows_per_pixel
    # scanline g runs at y = (g + 0.5) / rows; an edge crosses it when y0 <= y < y1 (or y1 <= y < y0)
    low, high = np.minimum(starts[:, 1], ends[:, 1]), np.maximum(starts[:, 1], ends[:, 1])
    first = np.clip(np.ceil(rows * low - 0.5), 0, rows * height).astype(np.int64)
    stop = np.clip(np.ceil(rows * high - 0.5), 0, rows * height).astype(np.int64)
    count = stop - first
    edge = np.repeat(np.arange(len(starts)), count)
    line = first[edge] + np.arange(edge.size) - np.repeat(np.cumsum(count) - count, count)
    y = (line + 0.5) / rows
    s, e = starts[edge], ends[edge]
    x = s[:, 0] + (y - s[:, 1]) * (e[:, 0] - s[:, 0]) / (e[:, 1] - s[:, 1])
    direction = np.where(e[:, 1] > s[:, 1], 1, -1)

    order = np.lexsort((x, line))
    line, x, direction = line[order], x[order], direction[order]
    winding = np.cumsum(direction)
    new_line = np.r_[True, line[1:] != line[:-1]]
    line_start = np.maximum.accumulate(np.where(new_line, np.arange(len(line)), 0))
    winding -= (winding - direction)[line_start]  # every scanline starts outside, at winding 0
    inside = winding != 0 if fill_rule == "nonzero" else winding % 2 == 1
    was_inside = np.where(new_line, False, np.r_[False, inside[:-1]])
    flip = inside.astype(int) - was_inside.astype(int)  # +1 entering the fill, -1 leaving it

    # the inside length right of a flip at x, per pixel column: (1 - frac) in column floor(x), 1 after
    x = np.clip(x, 0, width)
    column = np.minimum(np.floor(x), width - 1).astype(np.int64)
    frac = x - column
    pixel_row = line // rows
    cells = np.zeros((height, width + 1))
    np.add.at(cells, (pixel_row, column), flip * (1 - frac) / rows)
    np.add.at(cells, (pixel_row, column + 1), flip * frac / rows)
    return np.cumsum(cells, axis=1)[:, :width]


def glyph_reference(outline: Outline, fill_rule: str, pieces: int) -> np.ndarray:
    return reference_coverage(outline.flatten(pieces), SIZE, SIZE, fill_rule)


# -- accuracy ---------------------------------------------------------------------------------

@pytest.mark.parametrize("char", LETTERS)
@pytest.mark.parametrize("fill_rule", raster.FILL_RULES)
def test_total_coverage_is_the_shoelace_area(char, fill_rule):
    outline = canvas_glyph(char)
    area = abs(outline.signed_areas(PIECES_PER_SEGMENT).sum())
    total = render([outline], fill_rule).astype(np.float64).sum()
    assert abs(total - area) <= 1e-4 * area


@pytest.mark.parametrize("char", LETTERS)
@pytest.mark.parametrize("fill_rule", raster.FILL_RULES)
def test_glyph_matches_the_scanline_reference(char, fill_rule):
    outline = canvas_glyph(char)
    ours = render([outline], fill_rule)[0]
    assert np.abs(ours - glyph_reference(outline, fill_rule, PIECES_PER_SEGMENT)).max() <= 0.02


@pytest.mark.parametrize("char", "OQ")
def test_default_flattening_follows_the_curve(char):
    # against a polyline 8× finer, i.e. the curve itself to within 1e-3 of coverage
    outline = canvas_glyph(char)
    assert np.abs(render([outline])[0] - glyph_reference(outline, "nonzero", 8 * PIECES_PER_SEGMENT)).max() <= 0.02


def test_counter_renders_as_a_hole():
    image = render([canvas_glyph("O")])[0]
    x0, y0, x1, y1 = canvas_glyph("O").bounds()
    centre_row, centre_col = int((y0 + y1) / 2), int((x0 + x1) / 2)
    assert image[centre_row, centre_col] == pytest.approx(0.0, abs=1e-6)
    assert image[centre_row, int(x0) + 8] == pytest.approx(1.0, abs=1e-6)  # the left stroke
    assert image[centre_row, int(x1) - 8] == pytest.approx(1.0, abs=1e-6)  # the right stroke


@pytest.mark.parametrize("fill_rule", raster.FILL_RULES)
def test_overlapping_contours_follow_the_fill_rule(fill_rule):
    # two O's overlapping: windings 0, 1 and 2 (the strokes cross the other letter's counter and ring)
    first, second = canvas_glyph("O"), shifted(canvas_glyph("O"), 41.3, 23.7)
    both = Outline(first.contours + second.contours)
    ours = render([both], fill_rule)[0]
    reference = glyph_reference(both, fill_rule, PIECES_PER_SEGMENT)
    # Where contours cross inside a pixel, area coverage clamps the winding integral (as all font
    # rasterizers do); everywhere else it must be exact.
    rings = [shapely.LinearRing(p) for p in both.flatten(PIECES_PER_SEGMENT)]
    crossings = np.concatenate([shapely.get_coordinates(shapely.intersection(a, b))
                                for a in rings[:2] for b in rings[2:]])
    rows, cols = np.mgrid[0:SIZE, 0:SIZE] + 0.5
    near = np.zeros((SIZE, SIZE), bool)
    for x, y in crossings:
        near |= (np.abs(cols - x) < 1.5) & (np.abs(rows - y) < 1.5)
    assert len(crossings) >= 4
    assert np.abs(ours - reference)[~near].max() <= 0.02
    assert np.abs(ours - reference).mean() <= 1e-3
    # where both letters' strokes overlap the winding is 2: ink under nonzero, a hole under even-odd
    overlap = (render([first])[0] == 1) & (render([second])[0] == 1)
    assert overlap.sum() > 100
    np.testing.assert_allclose(ours[overlap], 1.0 if fill_rule == "nonzero" else 0.0, atol=1e-5)


@pytest.mark.parametrize("dx, dy", [(-120.4, 0.0), (130.7, 0.0), (0.0, -110.2), (0.0, 121.9), (-95.5, 88.3)])
def test_geometry_off_the_canvas_is_clipped_exactly(dx, dy):
    outline = shifted(canvas_glyph("B"), dx, dy)
    ours = render([outline])[0]
    assert np.abs(ours - glyph_reference(outline, "nonzero", PIECES_PER_SEGMENT)).max() <= 0.02
    region = filled_region(outline, PIECES_PER_SEGMENT)
    visible = shapely.intersection(region, shapely.box(0, 0, SIZE, SIZE)).area
    assert abs(ours.astype(np.float64).sum() - visible) <= 1e-4 * visible


def test_degenerate_segments_and_pixel_aligned_edges_are_exact():
    # a square on pixel lines, with a zero-length segment, a segment of coincident control points
    # on a corner, horizontal and vertical edges; and a rectangle covering the whole canvas edge to edge
    square = polygon_segments([(2, 3), (6, 3), (6, 3), (6, 7), (2, 7)])
    square = np.concatenate([square[:1], np.full((1, 4, 2), [6.0, 3.0]), square[1:]])
    full = polygon_segments([(0, 0), (0, 10), (10, 10), (10, 0)])  # the other orientation
    overhang = polygon_segments([(-5, -5), (15, -5), (15, 15), (-5, 15)])
    images = {}
    for name, segments in {"square": square, "full": full, "overhang": overhang}.items():
        frames = torch.as_tensor(segments[None], dtype=torch.float32)
        images[name] = coverage(frames, [len(segments)], 10, 10).numpy()[0]
    expected = np.zeros((10, 10))
    expected[3:7, 2:6] = 1.0
    np.testing.assert_array_equal(images["square"], expected)
    np.testing.assert_array_equal(images["full"], np.ones((10, 10)))
    np.testing.assert_array_equal(images["overhang"], np.ones((10, 10)))


def test_frames_are_independent_and_batched_like_single_frames():
    outlines = [canvas_glyph("K"), shifted(canvas_glyph("K"), 7.25, -3.5), shifted(canvas_glyph("K"), -60, 0)]
    batch = render(outlines)
    for f, outline in enumerate(outlines):
        np.testing.assert_allclose(batch[f], render([outline])[0], atol=1e-6)


# -- gradients ----------------------------------------------------------------------------------

def closed_segments(control_points: torch.Tensor, topology: Topology) -> torch.Tensor:
    """Segments `[F, S, 4, 2]` from each segment's first three control points `[F, S, 3, 2]`.

    Each segment ends where the next one in its contour starts, so the contours stay closed however
    the points move: the parametrization an optimizer uses.
    """
    following = torch.as_tensor(topology.next_segment())
    return torch.cat([control_points, control_points[:, following, :1]], dim=2)


def small_case() -> tuple[torch.Tensor, Topology]:
    """Two frames of a curvy shape with a hole, partly left of the canvas, as float64 control points."""
    outer = [[[-1.3, 1.2], [2.0, -0.8], [6.1, 0.9]],
             [[7.4, 2.3], [8.9, 4.1], [5.2, 7.7]],
             [[3.3, 6.6], [1.1, 5.3], [-2.1, 3.7]]]
    hole = polygon_segments([(2.35, 2.6), (3.15, 4.45), (4.7, 2.9)])[:, :3]
    frame = np.concatenate([outer, hole])
    points = np.stack([frame, frame * 0.93 + np.array([0.41, 0.27])])
    return torch.tensor(points, dtype=torch.float64, requires_grad=True), Topology((3, 3))


@pytest.mark.parametrize("fill_rule", raster.FILL_RULES)
def test_gradients_match_finite_differences(fill_rule):
    points, topology = small_case()
    assert torch.autograd.gradcheck(
        lambda p: coverage(closed_segments(p, topology), topology, 7, 8, fill_rule=fill_rule,
                           pieces_per_segment=3), (points,), eps=1e-6, atol=1e-5)


def test_gradient_reaches_every_control_point():
    # including the edges on pixel lines: the canvas puts B's baseline and cap height on whole pixels
    frames, topology = frames_from_outlines([canvas_glyph("B")], dtype=torch.float64)
    frames.requires_grad_(True)
    weights = torch.rand(1, SIZE, SIZE, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    (coverage(frames, topology, SIZE, SIZE) * weights).sum().backward()
    assert torch.all(frames.grad.abs().sum(dim=3) > 0)
    assert frames[0, :, :, 1].max() == 256.0


def test_chunked_frames_give_the_same_image_and_gradient(monkeypatch):
    frames, topology = frames_from_outlines([canvas_glyph("Q"), shifted(canvas_glyph("Q"), 3.3, 1.1),
                                             shifted(canvas_glyph("Q"), -2.2, 4.4)])
    weights = torch.rand(3, SIZE, SIZE, generator=torch.Generator().manual_seed(1))

    def image_and_gradient():
        points = frames.clone().requires_grad_(True)
        image = coverage(points, topology, SIZE, SIZE)
        (image * weights).sum().backward()
        return image.detach(), points.grad

    whole = image_and_gradient()
    monkeypatch.setattr(raster, "MAX_PIECES_PER_CHUNK", 100)  # one frame per chunk, checkpointed
    chunked = image_and_gradient()
    torch.testing.assert_close(chunked[0], whole[0])
    torch.testing.assert_close(chunked[1], whole[1])


# -- float32 against float64 --------------------------------------------------------------------
# Gradients are taken w.r.t. the closed control points (`closed_segments`), as an optimizer moves
# them. The bench's leaf `frames` hold every contour point twice (one segment's end, the next one's
# start); moving one copy alone opens the contour, whose leaked winding puts the pixels right of it
# on the kink of |w| at 0 (outside) or of min(|w|, 1) at 1 (inside), where rounding picks the
# derivative in either precision: on the bench's B those per-copy gradients agree to a cosine of
# only -0.17 to 0.60, while those of the raw winding integral (no |w|, no clamp) agree to 1.0000.
FLOAT32_GRADIENT_RTOL = 1e-4  # float32 round-off alone measures 4e-6 to 1.3e-5 on the bench's B


def float32_and_float64_gradients(control_points, topology, height, width, pieces):
    """Gradients `[F, S, 3, 2]` of a fixed random weighting of the coverage, in float32 and float64,
    at the same (float32) control points."""
    weights = torch.rand(control_points.shape[0], height, width, dtype=torch.float64,
                         generator=torch.Generator().manual_seed(2))
    gradients = []
    for dtype in (torch.float32, torch.float64):
        points = control_points.detach().to(torch.float32).to(dtype).requires_grad_(True)
        image = coverage(closed_segments(points, topology), topology, height, width, pieces_per_segment=pieces)
        (image * weights.to(dtype)).sum().backward()
        gradients.append(points.grad.double())
    return gradients


def relative_errors(approximate: torch.Tensor, exact: torch.Tensor) -> list[float]:
    """‖approximate − exact‖ / ‖exact‖ per frame."""
    return [float((a - e).norm() / e.norm()) for a, e in zip(approximate, exact)]


@pytest.mark.parametrize("transposed", [False, True], ids=["row", "column"])
def test_float32_gradient_of_a_piece_ending_one_float_step_before_a_pixel_line(transposed):
    # The polyline passes through row line 3 at a vertex one float32 step above it (y down), so
    # the row split leaves a piece of one float step, from the vertex to the line. Its midpoint
    # rounds onto the line: floor of it is row 3, but the piece lies in row 2. Transposed, the
    # same for columns (there the wrong column was harmless: with f = 0 instead of 1 its cover still
    # landed in the same cell), which must stay the column that contains the piece.
    below_the_line = float(torch.nextafter(torch.tensor(3.0), torch.tensor(0.0)))
    assert float(0.5 * (torch.tensor(below_the_line) + 3.0)) == 3.0  # the case the midpoint gets wrong
    corners = np.array([(0.5, 0.5), (2.5, below_the_line), (4.5, 5.5), (5.5, 0.5)])
    points = torch.as_tensor(polygon_segments(corners[:, ::-1] if transposed else corners)[None, :, :3])
    g32, g64 = float32_and_float64_gradients(points, Topology((4,)), 6, 6, pieces=1)
    assert relative_errors(g32, g64)[0] <= FLOAT32_GRADIENT_RTOL


def test_float32_gradient_of_a_level_piece_whose_column_crossing_rounds_onto_a_row_line():
    # A nearly level edge crosses row line 3 a hair left of column line 3; where it meets x = 3 it is
    # 5e-8 above the row line, which float32 rounds onto it. That sliver lies in row 2 alone; taken
    # for an edge lying on the line, half of it went to row 1.
    corners = [(1.0, 3.01), (5.0 - 2e-5, 2.99), (5.5, 5.5), (0.5, 5.5)]
    points = torch.as_tensor(polygon_segments(corners)[None, :, :3])
    pieces = flatten_cubics(closed_segments(points.float(), Topology((4,))), 1)[0]
    starts, ends, _ = raster._split_at_integer_lines(pieces[:, 0], pieces[:, 1], axis=1, upper=6)
    starts, ends, _ = raster._split_at_integer_lines(starts, ends, axis=0, upper=6)
    assert bool(((starts[:, 1] == 3) & (ends[:, 1] == 3)).any())  # the sliver, in float32
    g32, g64 = float32_and_float64_gradients(points, Topology((4,)), 6, 6, pieces=1)
    assert relative_errors(g32, g64)[0] <= FLOAT32_GRADIENT_RTOL


@pytest.mark.parametrize("pieces", [16, PIECES_PER_SEGMENT])  # the bench's setting and the default
def test_float32_gradients_equal_float64_on_every_frame_of_the_bench(pieces):
    frames, topology = wobbling_frames(default_font_path(), "B", 16, torch.float64, "cpu")
    g32, g64 = float32_and_float64_gradients(frames[:, :, :3], topology, SIZE, SIZE, pieces)
    assert max(relative_errors(g32, g64)) <= FLOAT32_GRADIENT_RTOL


# -- API ----------------------------------------------------------------------------------------

def test_flatten_cubics_passes_through_the_curve_and_closes():
    segments = torch.as_tensor(np.concatenate(canvas_glyph("O").contours[:1]), dtype=torch.float64)
    pieces = flatten_cubics(segments, 5)
    assert pieces.shape == (len(segments) * 5, 2, 2)
    torch.testing.assert_close(pieces[1:, 0], pieces[:-1, 1])  # consecutive pieces join
    torch.testing.assert_close(pieces[-1, 1], pieces[0, 0])  # and the contour closes
    np.testing.assert_allclose(pieces[:, 0].numpy(), canvas_glyph("O").flatten(5)[0], atol=1e-9)


def test_composite_puts_ink_over_the_background():
    image = torch.tensor([[[0.0, 0.25, 1.0]]])
    rgb = composite(image, ink=(1.0, 0.0, 0.0), background=(0.0, 0.0, 1.0))
    assert rgb.shape == (1, 3, 1, 3)
    torch.testing.assert_close(rgb[0, :, 0, 1], torch.tensor([0.25, 0.0, 0.75]))
    background = torch.rand(3, 1, 3)
    torch.testing.assert_close(composite(image, background=background)[0, :, 0, 0], background[:, 0, 0])
    with pytest.raises(RasterError, match="colour"):
        composite(image, background=torch.rand(3, 4, 4))


def test_topology_knows_which_segment_follows():
    np.testing.assert_array_equal(Topology((3, 1, 2)).next_segment(), [1, 2, 0, 3, 5, 4])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu():
    frames, topology = frames_from_outlines([canvas_glyph("B"), shifted(canvas_glyph("B"), -50.5, 20.25)])
    on_cpu = coverage(frames, topology, SIZE, SIZE)
    on_gpu = coverage(frames.cuda(), topology, SIZE, SIZE)
    torch.testing.assert_close(on_gpu.cpu(), on_cpu, atol=1e-4, rtol=0)


# -- bad input ----------------------------------------------------------------------------------

def glyph_frames():
    return frames_from_outlines([canvas_glyph("B"), canvas_glyph("B")])


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_coordinates_are_refused(bad):
    frames, topology = glyph_frames()
    frames[1, 7, 2, 0] = bad
    with pytest.raises(RasterError, match="frame 1, segment 7 has NaN or infinite"):
        coverage(frames, topology, SIZE, SIZE)


def test_open_contour_is_refused():
    frames, topology = glyph_frames()
    frames[0, 9, 3] += torch.tensor([0.0, 2.0])  # segment 9 (contour 1) ends off the next one's start
    with pytest.raises(RasterError, match="contour 1 is open .* segment 9 ends 2 px"):
        coverage(frames, topology, SIZE, SIZE)


def test_wrong_topology_is_refused_as_an_open_contour():
    frames, _ = glyph_frames()
    with pytest.raises(RasterError, match="open"):
        coverage(frames, [10, 4, 11], SIZE, SIZE)


def test_empty_frames_are_refused():
    with pytest.raises(RasterError, match="no segments"):
        coverage(torch.zeros(2, 0, 4, 2), Topology((3,)), SIZE, SIZE)
    with pytest.raises(RasterError, match="no contours"):
        Topology(())
    with pytest.raises(RasterError, match="at least one segment"):
        Topology((4, 0))
    with pytest.raises(RasterError, match="no frames"):
        coverage(torch.zeros(0, 3, 4, 2), Topology((3,)), SIZE, SIZE)
    with pytest.raises(RasterError, match="no frames"):
        frames_from_outlines([])


def test_mismatched_topology_across_frames_is_refused():
    with pytest.raises(RasterError, match=r"frame 1 has contours of \[11\] segments but frame 0 has \[7, 7, 11\]"):
        frames_from_outlines([canvas_glyph("B"), canvas_glyph("K")])
    frames, topology = glyph_frames()
    with pytest.raises(RasterError, match="25 segments but the topology has 11"):
        coverage(frames, Topology.of_outline(canvas_glyph("K")), SIZE, SIZE)


@pytest.mark.parametrize("change, message", [
    (lambda f: f.half(), "float32 or float64"),
    (lambda f: f[..., :3, :], r"expected \[F, S, 4, 2\]"),
    (lambda f: f.numpy(), "torch tensor"),
])
def test_malformed_frames_are_refused(change, message):
    frames, topology = glyph_frames()
    with pytest.raises(RasterError, match=message):
        coverage(change(frames), topology, SIZE, SIZE)


def test_bad_options_are_refused():
    frames, topology = glyph_frames()
    with pytest.raises(RasterError, match="unknown fill rule"):
        coverage(frames, topology, SIZE, SIZE, fill_rule="winding")
    with pytest.raises(RasterError, match="positive integer pixels"):
        coverage(frames, topology, 0, SIZE)
    with pytest.raises(RasterError, match="pieces_per_segment"):
        coverage(frames, topology, SIZE, SIZE, pieces_per_segment=0)
