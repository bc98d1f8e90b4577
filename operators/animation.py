"""The drive on a modal curve's shape keys: sine drivers, baked keyframes, and which is in force.

A shape key's value is α / its mode's key unit (`modal_core.timeline`, units kept in the stored basis). Drivers are simple expressions of
`frame`, so playback needs no Python and no "Auto Run". Baking samples the same drive at every
frame of one loop plus its closing frame and adds a Cycles modifier, so the Graph Editor shows
the real curves and the loop repeats for ever.
"""
import bpy
import numpy as np

from ..modal_core.drive import Drive, phase_groups
from ..modal_core.stored import StoredBasis
from ..modal_core.timeline import loop_frames_closed, slider_expressions, slider_values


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


def key_units(letter) -> np.ndarray:
    """Px of α per slider unit of every mode, as Compute Modes stored them."""
    return np.asarray(letter["basis"]["key_units"], float)


def _key_blocks(obj):
    key = obj.data.shape_keys
    return key, [key.key_blocks[mode.key] for mode in obj.modal_letter.modes]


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
    return key.animation_data is not None and any(key.animation_data.drivers.find(path) for path in paths)


def is_baked(obj) -> bool:
    key, paths = _value_paths(obj)
    fcurves = action_fcurves(key.animation_data)
    return fcurves is not None and any(fcurves.find(path) for path in paths)


def write_drivers(obj) -> None:
    """One driver per mode's shape key: its slider value as a simple expression of `frame`."""
    letter = obj.modal_letter
    _, blocks = _key_blocks(obj)
    expressions = slider_expressions(drive_of(letter), letter.start_frame, letter.loop_frames, key_units(letter))
    for kb, expression in zip(blocks, expressions):
        driver = kb.driver_add("value").driver
        driver.type = 'SCRIPTED'
        driver.expression = expression


def refresh_drivers(obj) -> None:
    """After a drive setting changes: rewrite the drivers if they are what plays (and the curve's
    basis is this version's: an older one's sliders meant other sizes, and the operators say so)."""
    letter = obj.modal_letter
    if letter.is_modal and obj.data.shape_keys and is_driven(obj) and StoredBasis.is_current(letter.get("basis")):
        write_drivers(obj)


def remove_drivers(obj) -> None:
    for kb in _key_blocks(obj)[1]:
        kb.driver_remove("value")


def bake(obj) -> None:
    """Replace the drivers by keyframes on every frame of one loop, repeated by a Cycles modifier."""
    letter = obj.modal_letter
    frames = loop_frames_closed(letter.start_frame, letter.loop_frames)
    values = slider_values(drive_of(letter), frames, letter.start_frame, letter.loop_frames, key_units(letter))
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
