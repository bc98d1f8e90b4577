import numpy as np
import pytest

from modal_core.blender_side.stored import StoredBasis


def test_record_round_trip(k_basis):
    points = k_basis.transform.from_canvas(np.concatenate(k_basis.outline.flatten(4)))
    units = np.linspace(2.0, 9.0, k_basis.n_modes)
    stored = StoredBasis.from_basis(k_basis, points, units)
    record = stored.to_record()
    for value in record.values():  # only what Blender's ID properties hold
        assert isinstance(value, (int, float, str, list, np.ndarray))
    back = StoredBasis.from_record(record)
    assert [(m.name, m.part, m.kind, m.layer) for m in back.modes] == \
        [(m.name, m.part, m.kind, m.layer) for m in k_basis.modes]
    np.testing.assert_array_equal([m.eigenvalue for m in back.modes], [m.eigenvalue for m in k_basis.modes])  # NaN too
    assert back.part_names == k_basis.partition.names
    np.testing.assert_array_equal(back.fields, k_basis.fields)
    np.testing.assert_array_equal(back.key_units, units)
    np.testing.assert_array_equal(back.amplitude_map, k_basis.amplitude_map())
    np.testing.assert_allclose(back.sliders_to_alpha(np.ones(k_basis.n_modes)), units)
    np.testing.assert_array_equal(back.triangles, k_basis.mesh.triangles)
    np.testing.assert_array_equal(back.point_parts, k_basis.partition.label_points(k_basis.transform.to_canvas(points)))
    assert set(back.point_parts.tolist()) == set(range(k_basis.partition.n_parts))


def test_displaced_mesh_and_colours(k_basis):
    stored = StoredBasis.from_basis(k_basis, np.zeros((0, 2)), np.ones(k_basis.n_modes))
    alpha = np.zeros(k_basis.n_modes)
    np.testing.assert_allclose(stored.transform.to_canvas(stored.mesh_displaced(alpha)), k_basis.mesh.vertices)
    alpha[0] = 5.0  # the first part's move_x: canvas x moves by 5 · field
    moved = stored.transform.to_canvas(stored.mesh_displaced(alpha)) - k_basis.mesh.vertices
    np.testing.assert_allclose(moved.ravel(), 5.0 * k_basis.fields[:, 0], atol=1e-9)
    colours = stored.vertex_colours()
    assert colours.shape == (k_basis.mesh.n_vertices, 3) and colours.min() >= 0 and colours.max() <= 1


def test_old_records_are_refused(k_basis):
    record = StoredBasis.from_basis(k_basis, np.zeros((0, 2)), np.ones(k_basis.n_modes)).to_record()
    record["version"] = 99
    with pytest.raises(ValueError, match="recompute"):
        StoredBasis.from_record(record)


@pytest.mark.parametrize("version", ["one", [2], 2.5, True, None])
def test_a_record_whose_version_is_no_number_is_not_current(k_basis, version):
    record = StoredBasis.from_basis(k_basis, np.zeros((0, 2)), np.ones(k_basis.n_modes)).to_record()
    assert StoredBasis.is_current(record)
    record["version"] = version
    assert not StoredBasis.is_current(record)  # never a ValueError inside an operator's poll
