"""Make a job folder from a font's letter (what Blender does from a curve object), via modal_core."""
from __future__ import annotations

import numpy as np

from modal_core.drive.hold import held_core
from modal_core.drive.turns import turn_rates
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import default_font
from modal_core.modes.basis import BasisOptions, compute_basis

from .protocol import merge_settings, new_job, write_job


def job_from_basis(basis, caption: str, settings: dict | None = None) -> dict:
    """A job for `basis`'s outline: its control points, the modes at them, their parts (and what
    the settings' held parts and turns need)."""
    # per segment: its on-curve start, outgoing handle, the next point's incoming handle
    contours = [c[:, :3].reshape(-1, 2) for c in basis.outline.contours]
    points = np.vstack(contours)
    displacements = np.moveaxis(basis.at_points(points), 2, 0)  # [M, Q, 2]
    merged = merge_settings(settings)
    weights = basis.blend_at(points)
    known = [name for name in merged["hold"] if name in basis.partition.names]  # the protocol names the others
    hold = held_core(weights, basis.partition.names, known).tolist() if merged["hold"] else None
    rates = turn_rates(basis.mesh.vertices, basis.partition.blend, basis.fields, basis.modes,
                       basis.partition.names).tolist() if merged["turns"] else None
    return new_job(
        caption=caption, letter=basis.letter or "?",
        contours=[c.tolist() for c in contours],
        transform=basis.transform.to_dict(),
        modes=[{"name": m.name, "part": m.part, "layer": m.layer} for m in basis.modes],
        displacements=displacements.tolist(),
        point_parts=basis.partition.label_points(points).tolist(),
        part_names=list(basis.partition.names),
        settings=settings,
        amplitude_map=basis.amplitude_map().tolist(),
        hold_core=hold, turn_rates=rates,
    )


def make_job(job_dir, caption: str, letter: str, font=None, settings: dict | None = None) -> dict:
    """The basis follows `settings["basis_options"]` (the paper's basis ablations)."""
    options = BasisOptions(**merge_settings(settings)["basis_options"])
    basis = compute_basis(load_glyph(font or default_font(), letter), letter, options)
    job = job_from_basis(basis, caption, {**(settings or {}), "basis_options": options.to_dict()})
    write_job(job_dir, job)
    return job
