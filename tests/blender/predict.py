"""What modal_core says Blender should show: the letter's basis from the outline Blender draws,
and the curve's control points under a drive or a slider."""
import numpy as np

from modal_core.blender_side.stored import StoredBasis
from modal_core.drive.periodic import Drive, phase_groups
from modal_core.geometry.outline import Outline
from modal_core.modes.basis import compute_basis
from modal_core.modes.curve_modes import bezier_displacements

def slider_tolerance(bpy) -> float:
    """How near a driven slider comes to modal_core's value. Blender 5.0 writes a driven value in
    (0, 1e-4] as 0 (a negative one, or a larger one, exactly): a slider that small moves no point
    by a thousandth of a pixel, and the joints' hinges leave such small terms in presets."""
    return 1e-4 if bpy.app.version >= (5, 0, 0) else 1e-6


FONTS = {"builtin": None, "liberation_serif": "modal_core/fonts/liberation_serif/LiberationSerif-Regular.ttf"}


def blender_outline(obj, depsgraph) -> Outline:
    """The outline Blender draws for a text or curve object now (shape keys and drivers applied),
    read straight from `to_curve` as a designer's file gives it."""
    evaluated = obj.evaluated_get(depsgraph)
    splines = []
    for spline in evaluated.to_curve(depsgraph, apply_modifiers=True).splines:
        splines.append([np.array([getattr(p, attr)[:2] for p in spline.bezier_points])
                        for attr in ("co", "handle_left", "handle_right")])
    evaluated.to_curve_clear()
    return Outline.from_bezier_points(splines, fill_rule="evenodd")


def reference_basis(text, depsgraph):
    return compute_basis(blender_outline(text, depsgraph), text.data.body.strip())


def control_points(curve) -> np.ndarray:
    """co, then handle_left, then handle_right of every Bézier point, (3n, 3)."""
    return np.concatenate([np.array([getattr(p, attr)[:] for s in curve.splines for p in s.bezier_points])
                           for attr in ("co", "handle_left", "handle_right")])


def evaluated_points(obj, depsgraph) -> np.ndarray:
    """The control points Blender evaluates now (shape keys and their drivers applied)."""
    evaluated = obj.evaluated_get(depsgraph)
    points = control_points(evaluated.to_curve(depsgraph, apply_modifiers=True))
    evaluated.to_curve_clear()
    return points


def displacements(basis, curve) -> np.ndarray:
    """(3n, 3, n_modes): each mode's displacement of the curve's rest points and handles per px of α,
    as modal_core gives it for a Bézier outline (in `control_points` order)."""
    splines = [[np.array([getattr(p, attr)[:2] for p in s.bezier_points]) for attr in ("co", "handle_left", "handle_right")]
               for s in curve.splines]
    per_contour = bezier_displacements(basis, Outline.from_bezier_points(splines))
    d = np.concatenate([np.concatenate([c[i] for c in per_contour]) for i in range(3)])
    return np.concatenate([d, np.zeros((len(d), 1, d.shape[2]))], axis=1)


def key_units(obj) -> np.ndarray:
    """Px of α per slider unit of every mode of a modal curve, as Compute Modes stored them."""
    return StoredBasis.from_record(obj.modal_letter["basis"]).key_units


def drive_from_settings(letter) -> Drive:
    """The drive as modal_core builds it from the numbers shown in the panel."""
    group, names = phase_groups(list(letter.modes))
    phase = {p.name: p.phase for p in letter.parts} | {"whole": letter.whole_phase}
    return Drive([m.amplitudes[:] for m in letter.modes], [phase[n] for n in names], group,
                 a_max=letter.a_max, speed=letter.speed)

