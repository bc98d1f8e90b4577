"""Linear (P1) plane-stress elasticity on a triangle mesh: stiffness K and lumped mass M.

Degrees of freedom are interleaved, [x0, y0, x1, y1, ...], so a mode reshapes to (N, 2).
Young's modulus only scales the eigenvalues, so E = 1; ν = 0.3 as in the paper.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

YOUNG_MODULUS = 1.0
POISSON_RATIO = 0.3


def plane_stress_elasticity(E: float = YOUNG_MODULUS, nu: float = POISSON_RATIO) -> np.ndarray:
    """The 3 × 3 matrix D with stress = D · (ε_xx, ε_yy, γ_xy)."""
    return E / (1.0 - nu ** 2) * np.array([[1.0, nu, 0.0], [nu, 1.0, 0.0], [0.0, 0.0, (1.0 - nu) / 2.0]])


def shape_function_gradients(vertices: np.ndarray, triangles: np.ndarray):
    """Per triangle the gradients of its three hat functions, (T, 3, 2), and the areas, (T,)."""
    p = vertices[triangles]  # (T, 3, 2)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    area = 0.5 * np.abs(det)
    # grad λ_i = perpendicular of the opposite edge / (2 · signed area)
    opposite = np.stack([p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0]], axis=1)
    grads = np.stack([-opposite[..., 1], opposite[..., 0]], axis=-1) / det[:, None, None]
    return grads, area


def strain_displacement(grads: np.ndarray) -> np.ndarray:
    """B (T, 3, 6): element strain (ε_xx, ε_yy, γ_xy) from the six nodal displacements."""
    T = len(grads)
    B = np.zeros((T, 3, 6))
    B[:, 0, 0::2] = grads[..., 0]
    B[:, 1, 1::2] = grads[..., 1]
    B[:, 2, 0::2] = grads[..., 1]
    B[:, 2, 1::2] = grads[..., 0]
    return B


def _element_dofs(triangles: np.ndarray) -> np.ndarray:
    return np.stack([2 * triangles, 2 * triangles + 1], axis=-1).reshape(len(triangles), 6)


def stiffness_matrix(vertices: np.ndarray, triangles: np.ndarray, E: float = YOUNG_MODULUS,
                     nu: float = POISSON_RATIO) -> sp.csr_matrix:
    """K = Σ_e area_e · B_eᵀ D B_e (unit thickness), assembled sparse."""
    grads, area = shape_function_gradients(vertices, triangles)
    B = strain_displacement(grads)
    Ke = area[:, None, None] * np.einsum("tki,kl,tlj->tij", B, plane_stress_elasticity(E, nu), B)
    dofs = _element_dofs(triangles)
    rows = np.repeat(dofs, 6, axis=1).ravel()
    cols = np.tile(dofs, (1, 6)).ravel()
    n = 2 * len(vertices)
    return sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(n, n))


def scalar_laplacian(vertices: np.ndarray, triangles: np.ndarray) -> sp.csr_matrix:
    """L = Σ_e area_e · ∇λ_iᵀ∇λ_j: the P1 stiffness of a scalar field (heat diffusion, smoothing)."""
    grads, area = shape_function_gradients(vertices, triangles)
    Le = area[:, None, None] * np.einsum("tid,tjd->tij", grads, grads)
    rows = np.repeat(triangles, 3, axis=1).ravel()
    cols = np.tile(triangles, (1, 3)).ravel()
    return sp.csr_matrix((Le.ravel(), (rows, cols)), shape=(len(vertices),) * 2)


def lumped_vertex_area(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Each vertex's third of every adjacent triangle's area (px²)."""
    _, area = shape_function_gradients(vertices, triangles)
    return np.bincount(triangles.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(vertices))


def lumped_vertex_mass(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The lumped vertex areas scaled to unit total mass.

    Unit total mass makes ‖φ‖_M the mass-weighted RMS displacement, so an M-orthonormal mode
    is also a unit-RMS mode.
    """
    mass = lumped_vertex_area(vertices, triangles)
    return mass / mass.sum()


def lumped_mass_matrix(vertices: np.ndarray, triangles: np.ndarray) -> sp.dia_matrix:
    return sp.diags(np.repeat(lumped_vertex_mass(vertices, triangles), 2))


def rigid_fields(vertices: np.ndarray, centre=None) -> np.ndarray:
    """(2N, 3): translation x, translation y, linearized rotation about `centre`."""
    centre = vertices.mean(axis=0) if centre is None else np.asarray(centre)
    d = vertices - centre
    tx = np.tile([1.0, 0.0], len(vertices))
    ty = np.tile([0.0, 1.0], len(vertices))
    rot = np.column_stack([-d[:, 1], d[:, 0]]).ravel()
    return np.column_stack([tx, ty, rot])
