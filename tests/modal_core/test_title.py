"""modal_core.title: a text's glyphs, one basis per glyph (a repeat solved once), and the stagger."""
import numpy as np
import pytest

from modal_core import title as title_module
from modal_core.errors import TitleError
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.outline import Outline
from modal_core.geometry.typefaces import default_font
from modal_core.modes.curve_modes import modal_curve
from modal_core.title import ModeCache, glyph_clusters, splines_by_cluster, stagger_offsets


def test_glyphs_skip_white_space_and_keep_combining_marks_with_their_letter():
    clusters = glyph_clusters("He\u0301l lo\n\tW\r")
    assert [c.letter for c in clusters] == ["H", "\u00e9", "l", "l", "o", "W"]
    assert [c.index for c in clusters] == [0, 1, 3, 5, 6, 9]
    assert clusters[1].indices == (1, 2)
    assert [c.position for c in clusters] == list(range(6))
    assert clusters[3].where() == "the 4th glyph ('l', character 6)"
    assert glyph_clusters("  ") == []


def test_a_combining_mark_after_a_space_is_a_glyph_of_its_own():
    assert [c.letter for c in glyph_clusters("a \u0301")] == ["a", "\u0301"]


def test_ordinals_in_messages():
    names = [c.where().split()[1] for c in glyph_clusters("abcdefghijklmnopqrstuvw")]
    assert names[:4] == ["1st", "2nd", "3rd", "4th"] and names[10:13] == ["11th", "12th", "13th"]
    assert names[20:23] == ["21st", "22nd", "23rd"]


def test_more_glyphs_than_the_limit_are_refused_with_the_count():
    assert len(glyph_clusters("x" * title_module.MAX_GLYPHS)) == title_module.MAX_GLYPHS
    with pytest.raises(TitleError, match=r"101 glyphs; a title holds at most 100: split it"):
        glyph_clusters("x" * 101)


def test_splines_go_to_the_glyph_of_their_character():
    clusters = glyph_clusters("i j\u0301")
    # Blender's material index per spline: i's stem and dot, j's stem and dot, the accent
    assert splines_by_cluster(clusters, [0, 0, 2, 2, 3, 1]) == [[0, 1], [2, 3, 4]]


@pytest.mark.parametrize("direction,expected", [
    ("LEFT_TO_RIGHT", [0, 0.2, 0.4, 0.6, 0.8]),
    ("RIGHT_TO_LEFT", [0.8, 0.6, 0.4, 0.2, 0]),
    ("CENTRE_OUT", [2 / 3, 1 / 3, 0, 1 / 3, 2 / 3]),
])
def test_stagger_spreads_the_places_evenly_over_one_loop(direction, expected):
    np.testing.assert_allclose(stagger_offsets(5, 1.0, direction), expected)
    np.testing.assert_allclose(stagger_offsets(5, 0.5, direction), 0.5 * np.array(expected))
    np.testing.assert_allclose(stagger_offsets(5, 0.0, direction), 0.0)


def test_centre_out_on_an_even_count_pairs_the_middle():
    np.testing.assert_allclose(stagger_offsets(4, 1.0, "CENTRE_OUT"), [0.5, 0, 0, 0.5])


def test_a_random_order_is_a_seeded_shuffle_of_the_places():
    a = stagger_offsets(8, 1.0, "RANDOM", seed=3)
    np.testing.assert_allclose(np.sort(a), np.arange(8) / 8)
    np.testing.assert_array_equal(a, stagger_offsets(8, 1.0, "RANDOM", seed=3))
    assert not np.array_equal(a, stagger_offsets(8, 1.0, "RANDOM", seed=4))
    assert not np.array_equal(a, np.arange(8) / 8)


def test_one_glyph_and_bad_settings():
    np.testing.assert_array_equal(stagger_offsets(1, 1.0, "CENTRE_OUT"), [0.0])
    with pytest.raises(ValueError, match="unknown stagger direction 'UP'"):
        stagger_offsets(3, 1.0, "UP")
    with pytest.raises(ValueError, match="finite"):
        stagger_offsets(3, float("nan"))


@pytest.fixture(scope="module")
def el():
    return load_glyph(default_font(), "L")


def moved(outline, dx, dy):
    return Outline([c + (dx, dy) for c in outline.contours], outline.fill_rule, dict(outline.source))


def test_a_repeated_glyph_takes_the_first_ones_modes_where_it_stands(el):
    far = moved(el, 1234.5, -7.25)
    cache = ModeCache()
    first = modal_curve(el, "L")
    cache.put(el, "L", first)
    second = cache.find(far, "L")
    assert second.displacements is first.displacements  # solved once
    solved_there = modal_curve(far, "L")
    for a, b in zip(second.outline.contours, solved_there.outline.contours):
        np.testing.assert_allclose(a, b, atol=1e-9)
    probe = far.contours[0][:5]
    np.testing.assert_allclose(second.basis.transform.to_canvas(probe), solved_there.basis.transform.to_canvas(probe),
                               atol=1e-9)
    # (solving it there anew meshes float-noise-different canvas points: another, equally good mesh;
    # the copy moves exactly as the first glyph does)


def test_another_letter_or_another_size_is_solved_anew(el):
    bigger = Outline([1.5 * c for c in el.contours], el.fill_rule)
    cache = ModeCache()
    cache.put(el, "L", modal_curve(el, "L"))
    assert cache.find(el, "I") is None  # same outline, another character
    assert cache.find(bigger, "L") is None
    assert cache.find(moved(el, 3, 4), "L") is not None
