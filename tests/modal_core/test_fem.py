import numpy as np
import pytest
import triangle

from modal_core.modes.fem import lumped_vertex_mass, plane_stress_elasticity, rigid_fields, stiffness_matrix


@pytest.fixture(scope="module")
def disc_mesh():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.column_stack([50 * np.cos(t), 30 * np.sin(t)])
    seg = np.column_stack([np.arange(40), (np.arange(40) + 1) % 40])
    out = triangle.triangulate({"vertices": ring, "segments": seg}, "pq30a20Q")
    return out["vertices"], out["triangles"]


def test_stiffness_is_symmetric_positive_semidefinite(disc_mesh):
    K = stiffness_matrix(*disc_mesh).toarray()
    assert np.abs(K - K.T).max() < 1e-12 * np.abs(K).max()
    eigenvalues = np.linalg.eigvalsh(K)
    assert eigenvalues.min() > -1e-10 * eigenvalues.max()
    assert (eigenvalues < 1e-10 * eigenvalues.max()).sum() == 3  # exactly the three rigid motions


def test_stiffness_annihilates_rigid_fields(disc_mesh):
    V, T = disc_mesh
    K = stiffness_matrix(V, T)
    R = rigid_fields(V, centre=[7.0, -3.0])
    assert np.abs(K @ R).max() < 1e-10 * abs(K).max() * np.abs(R).max()


def test_constant_strain_energy_is_closed_form(disc_mesh):
    # a linear displacement u = G x has constant strain; ½ uᵀKu = ½ · area · εᵀ D ε
    V, T = disc_mesh
    G = np.array([[0.01, 0.004], [-0.002, 0.03]])
    u = (V @ G.T).ravel()
    strain = np.array([G[0, 0], G[1, 1], G[0, 1] + G[1, 0]])
    p = V[T]
    area = 0.5 * np.abs(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])).sum()
    expected = 0.5 * area * strain @ plane_stress_elasticity() @ strain
    assert 0.5 * u @ (stiffness_matrix(V, T) @ u) == pytest.approx(expected, rel=1e-10)


def test_lumped_mass_has_unit_total_and_follows_area(disc_mesh):
    V, T = disc_mesh
    m = lumped_vertex_mass(V, T)
    assert m.sum() == pytest.approx(1.0)
    assert np.all(m > 0)
    # the mass-weighted centroid of a centred ellipse is its centre
    assert np.abs(m @ V).max() < 1e-9 * np.abs(V).max()
