"""The drive on a modal curve's shape keys: sine drivers, baked keyframes, and which is in force.

A shape key's value is α / its mode's key unit (`modal_core.drive.timeline`, units kept in the stored basis). Drivers are simple expressions of
`frame`, so playback needs no Python and no "Auto Run". Baking samples the same drive at every
frame of one loop plus its closing frame and adds a Cycles modifier, so the Graph Editor shows
the real curves and the loop repeats for ever.
"""
import bpy
import numpy as np
from bpy.app.handlers import persistent

from ..modal_core.drive.periodic import Drive, phase_groups
from ..modal_core.drive.timeline import loop_frames_closed, slider_expressions, slider_values
from .letter import letter_matches_basis


def drive_of(letter) -> Drive:
    """The object's drive settings (`Object.modal_letter`) as a `modal_core` Drive."""
    group, groups = phase_groups(letter.modes)
    part_phase = {part.name: part.phase for part in letter.parts}
    phases = [letter.whole_phase if g == "whole" else part_phase[g] for g in groups]
    amplitudes = np.array([mode.amplitudes[:] for mode in letter.modes], float)
    return Drive(amplitudes, phases, group, a_max=letter.a_max, speed=letter.speed)


def set_drive(letter, amplitudes, phases: dict) -> None:
    """Fill the drive settings (the inverse of `drive_of`): every mode's amplitudes (n_modes, H) and
    every phase group's phase by name, "whole" for the whole-letter mode. Remove the drivers first,
    or every field written rewrites them."""
    for mode, row in zip(letter.modes, amplitudes):
        mode.amplitudes = row
    for part in letter.parts:
        part.phase = phases[part.name]
    letter.whole_phase = phases.get("whole", 0.0)


def drive_start(letter) -> float:
    """The frame the letter's drive counts its loop from: its Start, late by its offset (a title's
    stagger) as a fraction of the loop."""
    return letter.start_frame + letter.offset * letter.loop_frames


def key_units(letter) -> np.ndarray:
    """Px of α per slider unit of every mode, as Compute Modes stored them."""
    return np.asarray(letter["basis"]["key_units"], float)


def _key_blocks(obj):
    """The shape key datablock and the modes' keys that are there: all of them, one per mode, unless
    some were deleted or renamed by hand (what writes checks `letter_matches_basis` first; what only
    asks, like `is_driven` in a panel or a poll, must not raise)."""
    key = obj.data.shape_keys
    if key is None:
        return None, []
    return key, [kb for kb in (key.key_blocks.get(mode.key) for mode in obj.modal_letter.modes) if kb is not None]


def _value_paths(obj):
    key, blocks = _key_blocks(obj)
    return key, [kb.path_from_id("value") for kb in blocks]


def action_fcurves(anim_data):
    """The F-curves of the assigned action, across Blender's action API versions."""
    action = anim_data.action if anim_data else None
    if action is None:
        return None
    if hasattr(anim_data, "action_slot"):  # Blender 4.4+: layered actions with slots
        from bpy_extras.anim_utils import action_get_channelbag_for_slot
        channelbag = action_get_channelbag_for_slot(action, anim_data.action_slot)
        return channelbag.fcurves if channelbag else None
    return action.fcurves


def _ensure_fcurve(key, data_path):
    anim = key.animation_data
    if hasattr(anim.action, "fcurve_ensure_for_datablock"):  # Blender 4.4+
        return anim.action.fcurve_ensure_for_datablock(key, data_path)
    return anim.action.fcurves.find(data_path) or anim.action.fcurves.new(data_path)


def is_driven(obj) -> bool:
    key, paths = _value_paths(obj)
    return key is not None and key.animation_data is not None and \
        any(key.animation_data.drivers.find(path) for path in paths)


def is_baked(obj) -> bool:
    key, paths = _value_paths(obj)
    fcurves = action_fcurves(key.animation_data) if key is not None else None
    return fcurves is not None and any(fcurves.find(path) for path in paths)


def write_drivers(obj) -> None:
    """One driver per mode's shape key: its slider value as a simple expression of `frame`."""
    letter = obj.modal_letter
    _, blocks = _key_blocks(obj)
    expressions = slider_expressions(drive_of(letter), drive_start(letter), letter.loop_frames, key_units(letter))
    for kb, expression in zip(blocks, expressions):
        driver = kb.driver_add("value").driver
        driver.type = 'SCRIPTED'
        driver.expression = expression


def refresh_drivers(obj) -> None:
    """After a drive setting changes: rewrite the drivers if they are what plays (and the curve still
    matches its basis: an older version's sliders meant other sizes, a key deleted by hand leaves
    nothing to drive; the operators say so)."""
    if obj.modal_letter.is_modal and is_driven(obj) and letter_matches_basis(obj) is None:
        write_drivers(obj)


_key_block_counts: dict[int, int] = {}  # Key.session_uid -> shape keys it held at the last update


@persistent
def rebuild_driver_relations(*_args) -> None:
    """Keep a shape key deleted by a script from crashing Blender.

    `Object.shape_key_remove` (the Python API; the Shape Keys panel's button is fine) removes the
    key's driver but does not ask for the dependency graph to be rebuilt, so the next update or frame
    change evaluates the freed driver and Blender segfaults (bpy 4.5, with or without this extension).
    Setting a remaining driver's expression asks for the rebuild; on `depsgraph_update_pre` and
    `frame_change_pre` it happens before the evaluation. On `load_post` it only counts: a file's
    graph is built on loading, before any update could count its keys."""
    global _key_block_counts
    counts = {}
    for key in bpy.data.shape_keys:
        counts[key.session_uid] = len(key.key_blocks)
        anim = key.animation_data
        if counts[key.session_uid] < _key_block_counts.get(key.session_uid, 0) and anim and anim.drivers:
            driver = anim.drivers[0].driver
            driver.expression = driver.expression
    _key_block_counts = counts


HANDLERS = (bpy.app.handlers.depsgraph_update_pre, bpy.app.handlers.frame_change_pre, bpy.app.handlers.load_post)


def register():
    for handlers in HANDLERS:
        handlers.append(rebuild_driver_relations)


def unregister():
    for handlers in HANDLERS:
        handlers.remove(rebuild_driver_relations)


def remove_drivers(obj) -> None:
    for kb in _key_blocks(obj)[1]:
        kb.driver_remove("value")


def bake(obj) -> None:
    """Replace the drivers by keyframes on every frame of one loop, repeated by a Cycles modifier."""
    letter = obj.modal_letter
    frames = loop_frames_closed(letter.start_frame, letter.loop_frames)
    values = slider_values(drive_of(letter), frames, drive_start(letter), letter.loop_frames, key_units(letter))
    stop(obj)
    key, paths = _value_paths(obj)
    anim = key.animation_data or key.animation_data_create()
    if anim.action is None:
        anim.action = bpy.data.actions.new(f"{obj.name} Drive")
    for path, column in zip(paths, values.T):
        fcurve = _ensure_fcurve(key, path)
        fcurve.keyframe_points.add(len(frames))
        fcurve.keyframe_points.foreach_set("co", np.column_stack([frames, column]).astype(np.float32).ravel())
        for point in fcurve.keyframe_points:
            # Unclamped auto handles: the sampled sines stay smooth through their extremes.
            point.interpolation = 'BEZIER'
            point.handle_left_type = point.handle_right_type = 'AUTO'
        fcurve.modifiers.new('CYCLES')
        fcurve.update()


def unbake(obj) -> None:
    """Remove the baked keyframes (and the action, once nothing else is in it)."""
    key, paths = _value_paths(obj)
    fcurves = action_fcurves(key.animation_data)
    if fcurves is None:
        return
    for path in paths:
        fcurve = fcurves.find(path)
        if fcurve:
            fcurves.remove(fcurve)
    if len(fcurves) == 0:
        action = key.animation_data.action
        key.animation_data.action = None
        if action.users == 0:
            bpy.data.actions.remove(action)


def stop(obj) -> None:
    """No drivers and no baked keyframes: the sliders hold still where they are."""
    remove_drivers(obj)
    unbake(obj)


def play(obj) -> None:
    """The live sine drivers, in place of any baked keyframes."""
    unbake(obj)
    write_drivers(obj)


def clear(obj) -> None:
    """Back to plain sliders at rest."""
    stop(obj)
    for kb in _key_blocks(obj)[1]:
        kb.value = 0.0
