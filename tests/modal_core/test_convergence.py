"""The mesh-convergence figure the README gives (`python -m modal_core.tools.convergence`), checked
against an independent solve: scikit-fem's P2 (quadratic) elements on the tool's finest mesh, whose
softest eigenvalue has converged to a fraction of a percent."""
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh
from skfem import Basis, BilinearForm, ElementTriP2, ElementVector, MeshTri, asm
from skfem.helpers import dot
from skfem.models.elasticity import lame_parameters, linear_elasticity

from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.mesh import TRIANGLES_PER_MESH, mesh_region
from modal_core.geometry.outline import filled_region
from modal_core.geometry.typefaces import default_font
from modal_core.modes.fem import POISSON_RATIO, YOUNG_MODULUS
from modal_core.tools.convergence import REFINEMENTS, letter_convergence
from tests import waits

ROOT = Path(__file__).resolve().parents[2]


@BilinearForm
def mass(u, v, _):
    return dot(u, v)


def p2_softest(mesh) -> float:
    """The softest non-rigid eigenvalue of plane-stress elasticity on the mesh's domain, P2 elements,
    consistent mass of unit total (as modal_core's lumped mass is)."""
    basis = Basis(MeshTri(mesh.vertices.T.copy(), mesh.triangles.T.copy()), ElementVector(ElementTriP2()))
    lam, mu = lame_parameters(YOUNG_MODULUS, POISSON_RATIO)
    K = asm(linear_elasticity(2 * lam * mu / (lam + 2 * mu), mu), basis)  # plane stress λ*
    M = asm(mass, basis)
    M = M / (M.sum() / 2)  # ∫ 1 over the domain, once per component: unit total mass
    values = np.sort(eigsh(K.tocsc(), k=6, M=sp.csc_matrix(M), sigma=-1e-6, which="LM")[0])
    return float(values[values > 1e-7 * K.diagonal().mean()][0])


@pytest.mark.parametrize("letter", ["A", "K", "O"])
def test_the_extrapolated_eigenvalue_is_the_converged_one_and_the_shipped_mesh_is_far_from_it(letter):
    outline = load_glyph(default_font(), letter)
    row = letter_convergence(outline)
    finest = mesh_region(filled_region(outline.transformed(outline.canvas_transform())),
                         triangles_per_mesh=TRIANGLES_PER_MESH * REFINEMENTS[-1])
    reference = p2_softest(finest)
    assert row["converged"] == pytest.approx(reference, rel=0.01)
    # the shipped mesh is 15-19 % stiff here, not the 6 % its first refinement suggests
    assert 12 < 100 * (row["eigenvalues"][0] / reference - 1) < 22
    assert row["self_convergence"] < row["error"] / 1.5
    assert row["eigenvalues"] == sorted(row["eigenvalues"], reverse=True)  # P1 is too stiff, less so finer


def test_the_tool_prints_the_figure_per_letter():
    out = waits.run([sys.executable, "-m", "modal_core.tools.convergence", "--letters", "KS"], cwd=ROOT, text=True)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[1].startswith("K ") and lines[2].startswith("S ")
    assert "dejavu_sans: the shipped softest eigenvalue is" in lines[-1] and "MAC ≥" in lines[-1]


def test_the_readme_figures_are_what_their_commands_measure():
    """The README's mesh and orthogonalization figures (each with its command) hold: it said 6 %
    (a self-convergence figure) and that 89 % of A's whole-letter mode survives (37 % does)."""
    import re

    from modal_core.modes.basis import compute_basis
    readme = " ".join((ROOT / "README.md").read_text().split())
    per_letter = dict(re.findall(r"\b([A-Z]) (\d+)\b", re.search(r"per letter: (.*?) %\)", readme).group(1)))
    assert len(per_letter) == 26
    for letter in "AKW":
        assert abs(letter_convergence(load_glyph(default_font(), letter))["error"] - int(per_letter[letter])) < 0.6
    k_share, a_share = map(int, re.search(r"for DejaVu Sans K, (\d+) % of its energy survives; for A, (\d+) %",
                                          readme).groups())
    for letter, share in (("K", k_share), ("A", a_share)):
        whole = next(m for m in compute_basis(load_glyph(default_font(), letter), letter).modes if m.layer == "whole")
        assert abs(100 * whole.retained - share) < 0.6
