"""Show Parts: the letter's mesh drawn over the viewport in its part colours, moving with the modes.

Colours blend across the joint bands by the part weights, so one sees where a part ends and how
far its motion reaches. Drawn from the stored basis alone (no solver), for every visible modal
curve whose Show Parts is on.
"""
import bpy
import gpu
import numpy as np
from gpu_extras.batch import batch_for_shader

from ..modal_core.blender_side.stored import StoredBasis
from ..operators.letter import letter_matches_basis
from .sidebar import missing_keys

OPACITY = 0.55
_handle = None


def parts_geometry(obj):
    """World positions (N, 3), RGBA colours (N, 4) and triangles (T, 3) of the parts overlay, with
    the modes at their current slider values; None when the object shows no parts."""
    letter = obj.modal_letter
    if obj.type != 'CURVE' or not (letter.show_parts and letter.is_modal) or missing_keys(obj) \
            or not StoredBasis.is_current(letter.get("basis")):
        return None
    static = _static_geometry(obj)
    if static is None:
        return None
    stored, colours, triangles = static
    blocks = obj.data.shape_keys.key_blocks
    xy = stored.mesh_displaced(stored.sliders_to_alpha([blocks[mode.key].value for mode in letter.modes]))
    local = np.column_stack([xy, np.zeros(len(xy)), np.ones(len(xy))])
    world = (local @ np.array(obj.matrix_world).T)[:, :3]
    return world.astype(np.float32), colours, triangles


_STATIC = {}  # object session_uid -> (stored basis, RGBA colours, triangles)
_STATIC_LIMIT = 64


def _static_geometry(obj):
    """What does not move with the sliders, parsed once per object rather than on every redraw
    (None while its record does not match the curve). Compute Modes writes the basis once, on a
    new object, so the object's session_uid is the key."""
    entry = _STATIC.get(obj.session_uid)
    if entry is None:
        if letter_matches_basis(obj) is not None:  # a damaged record: the operators say what to do
            return None
        if len(_STATIC) >= _STATIC_LIMIT:
            _STATIC.clear()
        stored = StoredBasis.from_record(obj.modal_letter["basis"])
        colours = np.column_stack([stored.vertex_colours(), np.full(len(stored.vertices), OPACITY)])
        entry = _STATIC[obj.session_uid] = (stored, colours.astype(np.float32), stored.triangles.astype(np.int32))
    return entry


def _draw():
    # GPU drawing needs a window: headless Blender never calls this, the tests check parts_geometry.
    shader = gpu.shader.from_builtin('SMOOTH_COLOR')
    gpu.state.blend_set('ALPHA')
    gpu.state.depth_test_set('NONE')
    for obj in bpy.context.visible_objects:
        geometry = parts_geometry(obj)
        if geometry is not None:
            positions, colours, triangles = geometry
            batch_for_shader(shader, 'TRIS', {"pos": positions, "color": colours}, indices=triangles).draw(shader)
    gpu.state.blend_set('NONE')


def register():
    global _handle
    _handle = bpy.types.SpaceView3D.draw_handler_add(_draw, (), 'WINDOW', 'POST_VIEW')


def unregister():
    global _handle
    bpy.types.SpaceView3D.draw_handler_remove(_handle, 'WINDOW')
    _handle = None
    _STATIC.clear()
