"""The part table's lowercase and digits, on four faces of the bank (a sans, a serif, a script and
a mono), and glyphs in several pieces of ink (the dot of an i, an accent, punctuation)."""
import string
import warnings

import numpy as np
import pytest
import shapely

from modal_core.geometry.glyph import load_glyph, load_glyphs
from modal_core.geometry.mesh import mesh_region
from modal_core.geometry.parts import part_table, partition
from modal_core.geometry.typefaces import default_font, typeface
from modal_core.modes.basis import compute_basis

CHARACTERS = string.ascii_lowercase + string.digits
FACES = ["dejavu_sans", "liberation_serif", "lobster_two", "jetbrains_mono"]


@pytest.fixture(scope="module")
def bases():
    """{(slug, character): ModalBasis} for a–z and 0–9 of the four faces (about 30 s on 2 cores)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a table character must never fall back to automatic parts
        return {(slug, c): compute_basis(outline, c) for slug in FACES
                for c, outline in zip(CHARACTERS, load_glyphs(typeface(slug).path, CHARACTERS))}


def _centre_v(basis, part: str) -> float:
    """Height of a part's centre, up from the baseline side (canvas y points down)."""
    p = basis.partition
    return -basis.mesh.vertices[p.vertex_labels == p.names.index(part), 1].mean()


def _centre_u(basis, part: str) -> float:
    p = basis.partition
    return basis.mesh.vertices[p.vertex_labels == p.names.index(part), 0].mean()


def test_table_covers_uppercase_lowercase_and_digits_with_distinct_named_parts():
    table = part_table()
    assert set(table) == set(string.ascii_uppercase + CHARACTERS)
    for char, parts in table.items():
        assert 2 <= len(parts) <= 4, char
        names = [p.name for p in parts]
        assert len(set(names)) == len(names), char
        assert not any(n.startswith(("part", "piece")) for n in names), char  # reserved for automatic parts
        for p in parts:
            assert all(0 <= x <= 1 for x in p.seed) and 0 < p.joint_band < 0.5, (char, p.name)
    assert [p.name for parts in table.values() for p in parts if p.optional] == ["inner_dot"]  # of a dotted zero


def test_every_lowercase_letter_and_digit_gets_its_named_parts_and_one_plus_five_p_modes(bases):
    assert len(bases) == len(CHARACTERS) * len(FACES)
    for (slug, c), basis in bases.items():
        p = basis.partition
        assert not p.automatic, (slug, c)
        specs = part_table()[c]
        # the table's parts in its order; an optional one only where this face draws it apart
        assert [s.name for s in specs if not s.optional or s.name in p.names] == p.names, (slug, c)
        assert basis.n_modes == 1 + 5 * p.n_parts, (slug, c)
        assert [m.layer for m in basis.modes] == ["rigid"] * 3 * p.n_parts + ["whole"] + ["local"] * 2 * p.n_parts
        assert np.bincount(p.vertex_labels, minlength=p.n_parts).min() >= 6, (slug, c)
        outline_labels = p.label_points(np.vstack(basis.outline.flatten(8)))
        assert set(outline_labels) == set(range(p.n_parts)), (slug, c)
        assert np.abs(basis.gram() - np.eye(basis.n_modes)).max() < 1e-8, (slug, c)


# where a part lies against another, in every face: (character, part, "above"/"left of", other)
PLACES = [
    ("i", "dot", "above", "stem"), ("j", "dot", "above", "stem"), ("j", "stem", "above", "descender"),
    ("g", "bowl", "above", "descender"), ("y", "left_arm", "above", "descender"),
    ("y", "right_arm", "above", "descender"), ("p", "bowl", "above", "stem"), ("q", "bowl", "above", "stem"),
    ("b", "stem", "left of", "bowl"), ("d", "bowl", "left of", "stem"), ("h", "stem", "left of", "leg"),
    ("k", "arm", "above", "leg"), ("l", "ascender", "above", "stem"), ("f", "hook", "above", "stem"),
    ("t", "crossbar", "above", "foot"), ("e", "eye", "above", "tail"), ("c", "top_arm", "above", "bottom_arm"),
    ("m", "left_stem", "left of", "middle_stem"), ("m", "middle_stem", "left of", "right_stem"),
    ("n", "stem", "left of", "leg"), ("u", "left_stem", "left of", "right_stem"),
    ("o", "left_side", "left of", "right_side"), ("0", "left_side", "left of", "right_side"),
    ("x", "upper_left", "above", "lower_left"), ("z", "top_bar", "above", "bottom_bar"),
    ("1", "flag", "above", "stem"), ("2", "hook", "above", "base"), ("3", "upper_bowl", "above", "lower_bowl"),
    ("4", "crossbar", "left of", "stem"), ("5", "top_bar", "above", "bowl"), ("6", "hook", "above", "bowl"),
    ("7", "top_bar", "above", "leg"), ("8", "upper_counter", "above", "lower_counter"),
    ("9", "bowl", "above", "tail"),
]


@pytest.mark.parametrize("char, part, relation, other", PLACES)
def test_parts_lie_where_their_names_say(bases, char, part, relation, other):
    centre = _centre_v if relation == "above" else _centre_u
    sign = 1 if relation == "above" else -1  # left of: a smaller canvas x
    for slug in FACES:
        basis = bases[(slug, char)]
        assert sign * (centre(basis, part) - centre(basis, other)) > 0, slug


def _assert_no_part_spans_a_gap(basis):
    p = basis.partition
    for r, name in enumerate(p.names):
        assert len(np.unique(p.vertex_pieces[p.vertex_labels == r])) == 1, name
    assert len(np.unique(p.vertex_pieces)) <= p.n_parts
    # the outline of each piece takes a label of its own piece, even where another piece is nearer its axis
    for ring in basis.outline.flatten(8):
        piece = p.vertex_pieces[p.vertex_tree.query(ring)[1]]
        labels = p.label_points(ring)
        for k in np.unique(piece):
            assert set(labels[piece == k]) <= set(p.vertex_labels[p.vertex_pieces == k])


def test_the_dot_of_i_and_j_is_its_own_whole_part(bases):
    for slug in FACES:
        for c in "ij":
            basis = bases[(slug, c)]
            p = basis.partition
            dot = p.vertex_labels == p.names.index("dot")
            assert len(np.unique(p.vertex_pieces)) == 2, (slug, c)
            assert np.array_equal(dot, p.vertex_pieces == p.vertex_pieces[dot][0]), (slug, c)  # all of its piece
            assert len(basis.rigid_eigenvalues) == 6, (slug, c)  # each piece has its own rigid motions
            _assert_no_part_spans_a_gap(basis)


@pytest.mark.parametrize("char, pieces", [(":", 2), (";", 2), ("%", 3), ("\u00e9", 2), ("\u00e4", 3), ("!", 2),
                                          ("\u2026", 3), ("\u00cf", 3)])
def test_a_glyph_in_pieces_outside_the_table_moves_each_piece_as_a_part(char, pieces):
    with pytest.warns(UserWarning, match="no entry in the part table"):
        basis = compute_basis(load_glyph(default_font(), char), char)
    p = basis.partition
    assert p.automatic
    assert len(np.unique(p.vertex_pieces)) == pieces
    assert len(basis.rigid_eigenvalues) == 3 * pieces
    assert basis.n_modes == 1 + 5 * p.n_parts
    assert np.abs(basis.gram() - np.eye(basis.n_modes)).max() < 1e-8
    _assert_no_part_spans_a_gap(basis)


def test_a_table_letter_drawn_with_a_piece_more_gets_a_part_for_it_with_a_warning():
    """An l with a full stop beside it: the table's two parts on the stem, the stop a part of its own."""
    region = shapely.union(shapely.box(140, 60, 180, 300), shapely.Point(260, 280).buffer(14))
    mesh = mesh_region(region)
    with pytest.warns(UserWarning, match="piece of ink with no seed in the part table"):
        p = partition(region, mesh, "l")
    assert p.names == ["ascender", "stem", "piece3"] and not p.automatic
    stop = mesh.vertices[:, 0] > 230
    assert np.all(p.vertex_labels[stop] == 2) and np.all(p.vertex_labels[~stop] != 2)
