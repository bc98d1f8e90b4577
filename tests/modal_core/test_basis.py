import string

import numpy as np
import pytest

from modal_core.drive.periodic import phase_groups
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import default_font, typeface_bank
from modal_core.modes.basis import BasisOptions, compute_basis
from modal_core.modes.interpolate import interpolation_matrix


def test_mode_count_is_one_plus_five_per_part_for_every_letter_and_face(bank_bases):
    assert len(bank_bases) == 26 * len(typeface_bank())
    seen = set()
    for (slug, letter), basis in bank_bases.items():
        parts = basis.partition.n_parts
        assert basis.n_modes == 1 + 5 * parts, (slug, letter)
        seen.add(basis.n_modes)
        layers = [m.layer for m in basis.modes]
        assert layers == ["rigid"] * 3 * parts + ["whole"] + ["local"] * 2 * parts
    assert seen == {11, 16, 21}


def test_every_part_is_non_empty_on_every_letter_and_face(bank_bases):
    for key, basis in bank_bases.items():
        p = basis.partition
        counts = np.bincount(p.vertex_labels, minlength=p.n_parts)
        assert counts.min() >= 6, key
        outline_labels = p.label_points(np.vstack(basis.outline.flatten(8)))
        assert set(outline_labels) == set(range(p.n_parts)), key


def test_bases_are_m_orthonormal_with_small_residuals_and_three_rigid_zeros(bank_bases):
    for key, basis in bank_bases.items():
        assert np.abs(basis.gram() - np.eye(basis.n_modes)).max() < 1e-8, key
        assert basis.eigen_residual < 1e-6, key
        assert len(basis.rigid_eigenvalues) == 3, key
        first_bend = basis.modes[3 * basis.partition.n_parts].eigenvalue
        assert np.abs(basis.rigid_eigenvalues).max() < 1e-9 * first_bend, key
        assert np.all(np.isfinite(basis.fields)), key


def test_localized_modes_keep_most_energy_inside_their_part(bank_bases):
    shares = []
    for basis in bank_bases.values():
        p = basis.partition
        dof_mass = np.repeat(basis.vertex_mass, 2)
        for j, mode in enumerate(basis.modes):
            if mode.layer != "local":
                continue
            inside = np.repeat(p.weights[p.names.index(mode.part)] > 0.5, 2)
            energy = dof_mass * basis.fields[:, j] ** 2
            shares.append(energy[inside].sum() / energy.sum())
    assert np.median(shares) > 0.9
    assert np.min(shares) > 0.5


def test_redundancy_without_orthogonalization_is_over_80_percent(bank_bases):
    # the paper's figure: without projection, an eigenmode mostly repeats earlier modes
    assert np.mean([b.redundancy for b in bank_bases.values()]) > 0.8


def test_unit_rms_on_mesh_and_near_unit_on_outline(k_basis):
    dof_mass = np.repeat(k_basis.vertex_mass, 2)
    rms = np.sqrt(np.einsum("im,i,im->m", k_basis.fields, dof_mass, k_basis.fields))
    np.testing.assert_allclose(rms, 1.0, rtol=1e-12)
    outline = k_basis.at_points(np.vstack(k_basis.outline.flatten(16)))
    outline_rms = np.sqrt((outline ** 2).sum(axis=1).mean(axis=0))
    assert np.all((outline_rms > 0.3) & (outline_rms < 3.0))


def test_identical_output_on_repeated_runs():
    a = compute_basis(load_glyph(default_font(), "R"), "R")
    b = compute_basis(load_glyph(default_font(), "R"), "R")
    np.testing.assert_array_equal(a.fields, b.fields)
    np.testing.assert_array_equal(a.partition.vertex_labels, b.partition.vertex_labels)


def test_rigid_mode_of_a_part_moves_that_part_rigidly(k_basis):
    p = k_basis.partition
    j = k_basis.mode_names.index("upper_arm.move_x")
    field = k_basis.fields[:, j].reshape(-1, 2)
    core = p.blend[p.names.index("upper_arm")] > 1 - 1e-4
    assert core.sum() > 10
    np.testing.assert_allclose(field[core], np.broadcast_to(field[core][0], field[core].shape), rtol=1e-3)
    assert np.abs(field[core, 1]).max() == 0.0
    far = p.blend[p.names.index("upper_arm")] < 1e-6
    assert np.abs(field[far]).max() < 1e-5 * np.abs(field).max()


def test_part_weights_are_a_smooth_partition_of_unity(bank_bases):
    blend_jumps, ramp_jumps = [], []
    for key, basis in bank_bases.items():
        w, mesh = basis.partition.blend, basis.mesh
        np.testing.assert_allclose(w.sum(axis=0), 1.0, atol=1e-9, err_msg=str(key))
        edges = np.vstack([mesh.triangles[:, [0, 1]], mesh.triangles[:, [1, 2]], mesh.triangles[:, [2, 0]]])
        def jump(weights):
            return np.abs(weights[:, edges[:, 0]] - weights[:, edges[:, 1]]).max()
        blend_jumps.append(jump(w))
        ramp_jumps.append(jump(basis.partition.weights))
    # the paper's ramp jumps 0.19 → 0.81 across one element where two parts meet; the blend, far less
    assert np.median(blend_jumps) < 0.5 * np.median(ramp_jumps)
    assert max(blend_jumps) < 0.7


def test_a_parts_rotation_alone_is_a_hinge_about_its_joint(k_basis):
    """The rotation about the joint band's centre barely moves the band: the part swings there."""
    p = k_basis.partition
    r = p.names.index("upper_arm")
    field = k_basis.fields[:, k_basis.mode_names.index("upper_arm.rotate")].reshape(-1, 2)
    w = p.blend[r]
    band = (w > 0.3) & (w < 0.7)
    tip = w > 1 - 1e-3
    assert np.linalg.norm(field[band], axis=1).mean() < 0.3 * np.linalg.norm(field[tip], axis=1).mean()


def test_interpolation_reproduces_linear_fields_inside_and_outside(k_basis):
    mesh = k_basis.mesh
    field = 0.3 * mesh.vertices[:, 0] - 0.7 * mesh.vertices[:, 1] + 5.0
    handles = np.vstack([c.reshape(-1, 2) for c in k_basis.outline.contours])  # control points and handles
    W = interpolation_matrix(mesh.vertices, mesh.triangles, handles)
    np.testing.assert_allclose(W @ field, 0.3 * handles[:, 0] - 0.7 * handles[:, 1] + 5.0, atol=1e-9)
    np.testing.assert_allclose(W.sum(axis=1), 1.0)
    V = interpolation_matrix(mesh.vertices, mesh.triangles, mesh.vertices)
    np.testing.assert_allclose(V @ field, field, atol=1e-9)


def test_source_unit_fields_map_back_through_the_transform(k_basis):
    src = k_basis.transform.from_canvas(np.vstack(k_basis.outline.flatten(4)))
    alpha = np.linspace(-1, 1, k_basis.n_modes)
    moved_canvas = k_basis.transform.to_canvas(src) + k_basis.at_points(k_basis.transform.to_canvas(src)) @ alpha
    moved_source = src + k_basis.at_source_points(src) @ alpha
    np.testing.assert_allclose(k_basis.transform.to_canvas(moved_source), moved_canvas, atol=1e-9)


def test_solved_modes_are_unit_size_but_not_orthogonal_and_the_map_relates_the_two(k_basis):
    m = np.repeat(k_basis.vertex_mass, 2)
    gram = k_basis.fields.T @ (m[:, None] * k_basis.fields)
    np.testing.assert_allclose(np.diag(gram), 1.0)
    assert np.abs(gram - np.eye(k_basis.n_modes)).max() > 0.5
    R = k_basis.amplitude_map()
    np.testing.assert_array_equal(R, np.triu(R))
    group, _ = phase_groups(k_basis.modes)
    assert np.all(R[group[:, None] != group[None, :]] == 0)  # no map across phase groups
    for g in np.unique(group):  # within one: the group's modes = M-orthonormal modes @ R
        members = np.flatnonzero(group == g)
        q = k_basis.fields[:, members] @ np.linalg.inv(R[np.ix_(members, members)])
        m = np.repeat(k_basis.vertex_mass, 2)
        np.testing.assert_allclose(q.T @ (m[:, None] * q), np.eye(len(members)), atol=1e-9)
    assert np.linalg.cond(R) < 100


def test_global_only_ablation_keeps_the_count_with_whole_letter_modes():
    basis = compute_basis(load_glyph(default_font(), "K"), "K", BasisOptions(global_only=True))
    assert basis.n_modes == 16
    assert {m.layer for m in basis.modes} == {"whole"}
    eigenvalues = [m.eigenvalue for m in basis.modes]
    assert eigenvalues == sorted(eigenvalues) and eigenvalues[0] > 0
    assert np.abs(basis.gram() - np.eye(16)).max() < 1e-8


def test_four_eigenmodes_per_part_ablation():
    basis = compute_basis(load_glyph(default_font(), "X"), "X", BasisOptions(eigenmodes_per_part=4))
    assert basis.n_modes == 1 + 7 * 4
    assert sum(m.layer == "local" for m in basis.modes) == 16
    assert np.abs(basis.gram() - np.eye(basis.n_modes)).max() < 1e-8


@pytest.mark.parametrize("char", ["&", "\u00df", "%", "@", "?", "\u00e9"])
def test_characters_outside_the_table_get_two_to_four_automatic_parts(char):
    with pytest.warns(UserWarning, match="no entry in the part table"):
        basis = compute_basis(load_glyph(default_font(), char), char)
    assert basis.partition.automatic
    assert 2 <= basis.partition.n_parts <= 4
    assert basis.n_modes == 1 + 5 * basis.partition.n_parts
    assert np.abs(basis.gram() - np.eye(basis.n_modes)).max() < 1e-8


def test_multi_component_glyph_keeps_rigid_zeros_per_component():
    basis = compute_basis(load_glyph(default_font(), "i"), "i")  # stem and dot
    assert len(basis.rigid_eigenvalues) == 6
    assert np.abs(basis.gram() - np.eye(basis.n_modes)).max() < 1e-8


def test_summary_is_complete(k_basis):
    s = k_basis.summary()
    assert s["parts"] == ["stem", "upper_arm", "lower_leg"]
    assert s["n_modes"] == 16 and len(s["modes"]) == 16
    assert 200 <= s["mesh"]["vertices"] <= 500
    assert set(s["timings_ms"]) >= {"mesh", "fem", "parts", "whole_eigen", "part_eigen"}
    assert 0.8 < s["redundancy"] < 1.0
    assert 0.0 <= s["whole_letter_in_rigid_span"][0] <= 1.0


def test_letters_in_table_cover_alphabet():
    from modal_core.geometry.parts import part_table
    table = part_table()
    assert set(string.ascii_uppercase) <= set(table)
    assert sum(len(table[c]) for c in string.ascii_uppercase) == 75
    for parts in table.values():
        assert 2 <= len(parts) <= 4
        assert len({p.name for p in parts}) == len(parts)
        for p in parts:
            assert all(0 <= x <= 1 for x in p.seed) and 0 <= p.joint_band < 0.5
