import json
from pathlib import Path

import numpy as np
import pytest
from fontTools.ttLib import TTFont

from modal_core import FontError, Outline, OutlineError, filled_region, load_glyph
from modal_core.geometry import outline as outline_module
from modal_core.geometry.mesh import mesh_region
from modal_core.geometry.outline import polygons_of, shoelace_area
from modal_core.geometry.typefaces import default_font, typeface, typeface_bank


def test_bank_has_twelve_families_of_both_outline_kinds_with_licences():
    bank = typeface_bank()
    assert len({f.family for f in bank}) >= 12
    assert {f.outlines for f in bank} == {"quadratic", "cubic"}
    for face in bank:
        assert face.path.is_file()
        assert (face.path.parent / "LICENSE.txt").stat().st_size > 200
        tables = TTFont(str(face.path), lazy=True)
        assert ("CFF " in tables) == (face.outlines == "cubic")


@pytest.mark.parametrize("slug", ["dejavu_sans", "roboto_slab"])  # TrueType quadratic and CFF cubic
def test_glyph_area_matches_font_pen(slug):
    from fontTools.pens.areaPen import AreaPen
    face = typeface(slug)
    outline = load_glyph(face.path, "B")
    font = TTFont(str(face.path))
    glyphs = font.getGlyphSet()
    pen = AreaPen(glyphs)
    glyphs[font.getBestCmap()[ord("B")]].draw(pen)
    ours = outline.signed_areas(64).sum()
    assert ours == pytest.approx(pen.value, rel=1e-4)
    assert len(outline.contours) == 3  # outer contour and two counters
    assert filled_region(outline).area == pytest.approx(abs(pen.value), rel=1e-3)


def test_canvas_placement_is_192px_tall_centred_and_invertible():
    outline = load_glyph(default_font(), "K")
    t = outline.canvas_transform()
    canvas = outline.transformed(t)
    x0, y0, x1, y1 = canvas.bounds()
    assert y1 - y0 == pytest.approx(192.0, rel=1e-6)
    assert ((x0 + x1) / 2, (y0 + y1) / 2) == pytest.approx((160.0, 160.0))
    assert np.allclose(t.from_canvas(canvas.control_points), outline.control_points)
    assert y0 < t.to_canvas(np.array([[0.0, 0.0]]))[0, 1] < y1 + 1  # the baseline is near the bottom


def test_bezier_points_round_trip():
    outline = load_glyph(default_font(), "O")
    again = Outline.from_bezier_points(outline.to_bezier_points())
    for a, b in zip(outline.contours, again.contours):
        np.testing.assert_array_equal(a, b)


def test_overlapping_contours_resolve_to_the_filled_union():
    # Inter (a variable font) draws A with overlapping contours: the ink is the union, not the sum
    outline = load_glyph(typeface("inter").path, "A")
    region = filled_region(outline)
    signed = outline.signed_areas(64)
    assert region.area < 0.99 * abs(signed.sum())


def square(x0, y0, size, clockwise=False):
    pts = np.array([[x0, y0], [x0 + size, y0], [x0 + size, y0 + size], [x0, y0 + size]], float)
    if clockwise:
        pts = pts[::-1]
    from modal_core.geometry.outline import line_to_cubic
    return np.stack([line_to_cubic(pts[i], pts[(i + 1) % 4]) for i in range(4)])


@pytest.mark.parametrize("rule,expected", [("nonzero", 100.0), ("evenodd", 100.0 - 16.0)])
def test_fill_rules_on_nested_same_direction_squares(rule, expected):
    outline = Outline([square(0, 0, 10), square(3, 3, 4)], fill_rule=rule)
    assert filled_region(outline).area == pytest.approx(expected, rel=1e-9)


def test_counter_of_opposite_direction_is_a_hole_under_both_rules():
    for rule in ("nonzero", "evenodd"):
        outline = Outline([square(0, 0, 10), square(3, 3, 4, clockwise=True)], fill_rule=rule)
        assert filled_region(outline).area == pytest.approx(84.0)


def test_shoelace_sign_follows_orientation():
    assert shoelace_area(square(0, 0, 2)[:, 0]) == pytest.approx(4.0)
    assert shoelace_area(square(0, 0, 2, clockwise=True)[:, 0]) == pytest.approx(-4.0)


def test_missing_font_file(tmp_path):
    with pytest.raises(FontError, match="does not exist"):
        load_glyph(tmp_path / "nope.ttf", "K")


def test_file_that_is_not_a_font(tmp_path):
    bad = tmp_path / "bad.ttf"
    bad.write_text("not a font at all")
    with pytest.raises(FontError, match="not a readable"):
        load_glyph(bad, "K")


@pytest.mark.parametrize("damage,match", [
    ("truncated", "is damaged .TTLibError: unexpected end of 'post' table.*intact copy"),
    ("no_outlines", "has no outline tables .a bitmap or colour-emoji font..; pass a font with vector outlines"),
    ("bad_glyph", "the glyph for 'K' in 'DejaVu Sans' is damaged .IndexError"),
])
def test_a_damaged_font_is_named_as_such(damaged_fonts, damage, match):
    with pytest.raises(FontError, match=match):
        load_glyph(damaged_fonts[damage], "K")
    assert load_glyph(damaged_fonts["bad_glyph"], "A").contours  # the rest of that font still reads


def test_character_the_font_lacks():
    with pytest.raises(FontError, match="no glyph"):
        load_glyph(typeface("bebas_neue").path, "\u4e2d")  # a CJK ideograph


def test_space_has_no_outline():
    with pytest.raises(FontError, match="no outline"):
        load_glyph(default_font(), " ")


def test_more_than_one_character():
    with pytest.raises(FontError, match="one letter per object"):
        load_glyph(default_font(), "KO")


def test_open_contour():
    c = square(0, 0, 10)
    c[-1, 3] += 1.0
    with pytest.raises(OutlineError, match="open"):
        Outline([c])


def test_non_finite_coordinates():
    c = square(0, 0, 10)
    c[1, 1, 0] = np.nan
    with pytest.raises(OutlineError, match="non-finite"):
        Outline([c])


def test_degenerate_outline_on_a_line():
    from modal_core.geometry.outline import line_to_cubic
    flat = np.stack([line_to_cubic([0, 0], [5, 0]), line_to_cubic([5, 0], [0, 0])])
    with pytest.raises(OutlineError, match="no area"):
        Outline([flat]).canvas_transform()


@pytest.mark.parametrize("size", [1e-9, 1e12])
def test_absurd_scale(size):
    with pytest.raises(OutlineError, match="units across"):
        Outline([square(0, 0, size)]).canvas_transform()


def polygon(points):
    from modal_core.geometry.outline import line_to_cubic
    pts = np.asarray(points, float)
    return np.stack([line_to_cubic(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))])


@pytest.mark.parametrize("contours", [
    [square(0, 0, 10), square(10, 10, 10)],  # two squares sharing a corner
    [square(0, 0, 10), polygon([[5, 0], [3, 4], [7, 4]])],  # a counter touching the outer edge
])
def test_self_touching_outline(contours):
    with pytest.raises(OutlineError, match="touches itself"):
        filled_region(Outline(contours))


def _builtin_q():
    data = json.loads((Path(__file__).parent / "builtin_font_Q.json").read_text())
    outline = Outline([np.array(c) for c in data["contours"]], "evenodd")
    return outline.transformed(outline.canvas_transform())


def test_slivers_where_two_contours_cross_a_hair_apart_are_no_holes():
    # Blender's built-in Q: its tail crosses the bowl twice within 1e-13, leaving two sliver faces
    region = filled_region(_builtin_q())
    assert [len(p.interiors) for p in polygons_of(region)] == [1]  # the counter only


def test_a_mesh_that_would_refine_forever_stops_with_the_place(monkeypatch):
    monkeypatch.setattr(outline_module, "SLIVER_AREA", 0.0)  # keep the slivers: Triangle never ended on them
    with pytest.raises(OutlineError, match=r"nearly touches itself near \("):
        mesh_region(filled_region(_builtin_q()))


def test_ink_inside_a_counter_leaves_the_counter_a_hole():
    # JetBrains Mono's dotted zero: the counter's own representative point fell on the dot, so the
    # whole counter was meshed as ink (18 261 px² of mesh for 10 603 of ink) and the dot lost
    outline = load_glyph(typeface("jetbrains_mono").path, "0")
    region = filled_region(outline.transformed(outline.canvas_transform()))
    mesh = mesh_region(region)
    a, b, c = (mesh.vertices[mesh.triangles[:, k]] for k in range(3))
    area = 0.5 * np.abs(np.cross(b - a, c - a)).sum()
    assert abs(area - region.area) < 0.1 * region.area  # the coarse boundary cuts corners
