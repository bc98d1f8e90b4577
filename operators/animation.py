"""The drive on a modal curve's shape keys: drivers, baked keyframes, and which is in force.

The one writer: whatever the drive (a loop, a once-action, a strike), its held parts and its
turns, `motion_of` puts it on the timeline and `modal_core.drive.keys.Keys` says what every key
plays (a mode key's value is α / its key unit, units kept in the stored basis; a turned rotate
mode adds a turn key). Drivers are simple expressions of `frame`, so playback needs no Python and
no "Auto Run". A motion's shared variables (a once-drive's frames since its start) are each one
driven custom property on the object (`mkt_<name>`), read by every key's driver as a variable of
that name. Baking samples the same values at every frame the motion spans; a loop's keys get
a Cycles modifier (the loop repeats for ever), a once-action's and a strike's hold their first and
last pose.
"""
import math

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ..modal_core.blender_side.stored import StoredBasis
from ..modal_core.drive.hold import Hold, held_core, hold_of
from ..modal_core.drive.keys import Keys, Motion, motion_inputs, shared_variables, span_frames
from ..modal_core.drive.once import Once
from ..modal_core.drive.periodic import Drive, phase_groups
from ..modal_core.drive.strike import Strike, strike, strike_frames
from ..modal_core.drive.turns import TURN_KEY, Turns, turn_offsets
from ..modal_core.drive.weighted import RANGE_INPUT, Weighted
from ..modal_core.title.selector import Wiggly, wiggle, wiggle_expression
from .letter import BEZIER_ATTRIBUTES, key_points, letter_matches_basis, mode_key_offsets, stroke_check


def held_parts(letter) -> list[str]:
    return [part.name for part in letter.parts if part.hold]


def stored_basis(obj) -> StoredBasis:
    return StoredBasis.from_record(obj.modal_letter["basis"])


def held_point_core(obj, stored: StoredBasis, rest=None) -> np.ndarray:
    """Which of the curve's Bézier points lie in a held part's core (its handles go with it), from
    the Basis key's points (`rest`, (3, n, 2), read here unless given)."""
    rest = key_points(obj.data.shape_keys.reference_key)[:, :, :2] if rest is None else rest
    return held_core(stored.weights_at(rest[0]), stored.part_names, held_parts(obj.modal_letter))


def hold_of_letter(obj, stored: StoredBasis | None = None) -> Hold | None:
    """The letter's held parts as a projection (`modal_core.drive.hold`) on what its keys play; None
    when nothing is held."""
    held = held_parts(obj.modal_letter)
    if not held:
        return None
    stored = stored or stored_basis(obj)
    rest, offsets = mode_key_offsets(obj, stored)
    core = held_point_core(obj, stored, rest)
    return hold_of(offsets.reshape(-1, 2, offsets.shape[-1]), np.tile(core, 3), held)


def drive_of(letter, hold: Hold | None = None) -> Drive:
    """The object's drive settings (`Object.modal_letter`) as a `modal_core` Drive, with `hold`'s
    parts kept still."""
    group, groups = phase_groups(letter.modes)
    part_phase = {part.name: part.phase for part in letter.parts}
    phases = [letter.whole_phase if g == "whole" else part_phase[g] for g in groups]
    amplitudes = np.array([mode.amplitudes[:] for mode in letter.modes], float)
    if hold is not None:
        amplitudes = hold.project(amplitudes, group)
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


TEMPO_LOOP = "tempo_loop"  # on a glyph whose title keeps a tempo: its loop's length in frames, a float


def loop_length(letter) -> float:
    """Frames per loop: the title's tempo's (a float) where it keeps one, else the letter's Loop."""
    return float(letter.get(TEMPO_LOOP, letter.loop_frames))


def drive_start(letter) -> float:
    """The frame the letter's drive counts its loop from: its Start, late by its offset (a title's
    stagger) as a fraction of the loop. ValueError for an Offset that is not a number."""
    if not np.isfinite(letter.offset):
        raise ValueError("its Offset is not a number: type one (0 plays the loop from its Start)")
    return letter.start_frame + letter.offset * loop_length(letter)


def key_units(letter) -> np.ndarray:
    """Px of α per slider unit of every mode, as Compute Modes stored them."""
    return np.asarray(letter["basis"]["key_units"], float)


def frames_per_second() -> float:
    render = bpy.context.scene.render
    return render.fps / render.fps_base


def strike_of(obj, settings=None, delay: float | None = None, stored: StoredBasis | None = None) -> Strike:
    """The letter struck as `settings` say (a Strike settings group: its own unless given), every
    strike late by `delay` frames (its own: a title's stagger, its Offset × its Loop, to the nearest
    frame, so that every strike lands on a frame), its held parts kept still and its strokes as drawn
    within the width bar. The pitch is read at the scene's frame rate as it is now: drivers are
    expressions of frames."""
    letter = obj.modal_letter
    settings = settings or letter.strike
    delay = round(letter.offset * loop_length(letter)) if delay is None else delay
    stored = stored or stored_basis(obj)
    return strike(stored.modes, [f + delay for f in strike_frames(settings.frames)], settings.pitch,
                  settings.damping, frames_per_second(), settings.strength, hold=hold_of_letter(obj, stored),
                  check=stroke_check(obj, stored))


def once_start(letter) -> int:
    """The frame a Once begins on: its Start, late by its offset (a title's stagger) as a fraction of
    its length, on a whole frame (so a bake keys its first and last pose exactly)."""
    return letter.start_frame + round(letter.offset * letter.once.length)


def once_of(letter, hold: Hold | None = None) -> Once:
    """The letter's Once: its action between rest and its pose (slider values × key units), the drive's
    harmonics as its motion, `hold`'s parts kept still in both (the pose is one time function for
    every mode: one group)."""
    pose = np.array([mode.pose for mode in letter.modes]) * key_units(letter)
    if hold is not None:
        pose = hold.project(pose, np.zeros(len(pose), int))
    once = letter.once
    return Once.of_action(once.action, drive_of(letter, hold), pose, once_start(letter), once.length,
                          loop_length(letter), once.easing)


def _not_numbers(group, prefix: str = "") -> list[str]:
    """The float fields of a PropertyGroup that hold NaN or an infinity, by the names the panel shows."""
    out = []
    for prop in group.bl_rna.properties:
        if prop.type == 'FLOAT':
            value = getattr(group, prop.identifier)
            if not all(math.isfinite(v) for v in (value[:] if prop.is_array else [value])):
                out.append(prefix + prop.name)
    return out


def not_numbers(letter) -> list[str]:
    """The letter's number fields that hold NaN or an infinity: a FloatProperty keeps a NaN typed or
    set by a script whatever its min and max. Any of them refuses every drive (`motion_of`), so
    none reaches a driver, a bake or an export."""
    names = _not_numbers(letter) + _not_numbers(letter.strike, "Strike ")
    for mode in letter.modes:
        names += _not_numbers(mode, f"{mode.name} ")
    for part in letter.parts:
        names += _not_numbers(part, f"{part.name} ")
    return names


def check_numbers(names: list[str]) -> None:
    """ValueError naming the fields (`not_numbers`) that hold no number, if any."""
    if names:
        one = len(names) == 1
        raise ValueError(f"{', '.join(names)} {'is' if one else 'are'} not a number (NaN or infinite): "
                         f"type a number into {'it' if one else 'each'}")


def motion_of(obj, stored: StoredBasis | None = None) -> Motion:
    """The letter's drive (its Drive kind) on its timeline, held parts kept still, weighed by its
    title's selectors: what its keys play. `stored`: its basis, if the caller has read it already.
    ValueError for a field that holds no number."""
    letter = obj.modal_letter
    check_numbers(not_numbers(letter))
    if letter.drive_kind == 'STRIKE':
        motion = strike_of(obj, stored=stored)
    elif letter.drive_kind == 'ONCE':
        motion = once_of(letter, hold_of_letter(obj, stored))
    else:
        motion = drive_of(letter, hold_of_letter(obj, stored)).on_timeline(drive_start(letter), loop_length(letter))
    return weighed(obj, motion)


SELECTED = "selector"  # on a title's glyph whose drive its title's selectors weigh: its wiggle, if any
RANGE_WEIGHT = "selector_weight"  # the glyph's range weight: a value, or keyed where the range is animated


def range_samples(obj) -> tuple[np.ndarray, np.ndarray]:
    """The glyph's range weight: its keys' frames and values, or one value when it is not keyed."""
    fcurves = action_fcurves(obj.animation_data)
    fcurve = fcurves.find(f'["{RANGE_WEIGHT}"]') if fcurves is not None else None
    if fcurve is None or not len(fcurve.keyframe_points):
        return np.zeros(1), np.array([float(obj.get(RANGE_WEIGHT, 1.0))])
    co = np.zeros(2 * len(fcurve.keyframe_points))
    fcurve.keyframe_points.foreach_get("co", co)
    return co[0::2], co[1::2]


def weighed(obj, motion: Motion) -> Motion:
    """`motion` scaled by the glyph's selector weight (`modal_core.drive.weighted`); itself when
    no selector weighs the glyph."""
    record = obj.modal_letter.get(SELECTED)
    if record is None:
        return motion
    frames, weights = range_samples(obj)
    shaking = record.get("wiggle")
    if shaking is None:
        return Weighted(motion, frames, weights, inputs={RANGE_INPUT: RANGE_WEIGHT})
    wiggly = Wiggly(**{name: value for name, value in shaking.items() if name not in ("phase", "start", "loop")})
    phase, start, loop = shaking["phase"], shaking["start"], shaking["loop"]
    return Weighted(motion, frames, weights, lambda f: wiggle(wiggly, phase, f, start, loop),
                    wiggle_expression(wiggly, phase, start, loop), {RANGE_INPUT: RANGE_WEIGHT})


def write_range_weight(obj, frames, weights) -> None:
    """Key the glyph's range weight at `frames` (linear between them), or set it where one is given;
    `None` removes it (no selector weighs the glyph)."""
    if obj.animation_data is not None:
        fcurves = action_fcurves(obj.animation_data)
        fcurve = fcurves.find(f'["{RANGE_WEIGHT}"]') if fcurves is not None else None
        if fcurve is not None:
            fcurves.remove(fcurve)
    if frames is None:
        obj.pop(RANGE_WEIGHT, None)
        return
    obj[RANGE_WEIGHT] = float(weights[0])
    if len(frames) == 1:
        return
    anim = obj.animation_data or obj.animation_data_create()
    if anim.action is None:
        anim.action = bpy.data.actions.new(f"{obj.name} Selector")
    fcurve = _ensure_fcurve(obj, f'["{RANGE_WEIGHT}"]')
    fcurve.keyframe_points.add(len(frames))
    fcurve.keyframe_points.foreach_set("co", np.column_stack([frames, weights]).astype(np.float32).ravel())
    for point in fcurve.keyframe_points:
        point.interpolation = 'LINEAR'
    fcurve.update()


def played_frames(letters) -> tuple[range, bool] | None:
    """The scene frames `letters` play together and whether they loop: one loop (every
    letter's the same), or every Once or strike from the earliest first frame to the latest last (a
    title's stagger included); None when nothing moves."""
    motions = [motion_of(obj) for obj in letters]
    if not motions:
        return None
    if len({motion.loops for motion in motions}) > 1:
        raise ValueError("some selected letters loop and some play once: give them the same Drive kind, or export "
                          "them one by one")
    if not motions[0].loops:
        spans = [span_frames(motion) for motion in motions]
        return range(min(s[0] for s in spans), max(s[-1] for s in spans) + 1), False
    loops = {(obj.modal_letter.start_frame, loop_length(obj.modal_letter)) for obj in letters}
    if len(loops) > 1:
        raise ValueError("the selected letters loop differently (Start and Loop): give them the same Start and "
                          "Loop in the Drive panel, or export them one by one")
    start, length = loops.pop()
    return range(start, start + whole_loops(length, start)), True


class NoWholeLoops(ValueError):
    """A loop of `length` frames from `start` fills no whole number of frames within MAX_LOOPS loops
    (a tempo's at 29.97 fps): a video cannot repeat at its period; a Lottie, timed in seconds, can."""

    def __init__(self, start: int, length: float):
        super().__init__(f"a loop of {length:.6g} frames (the title's tempo at this frame rate) fills no whole "
                         f"number of frames within {MAX_LOOPS} loops, which a video needs: pick a tempo or frame "
                         "rate whose loop does, export a Lottie (it keeps the exact period), or Bake and render")
        self.start, self.length = start, length


def whole_loops(length: float, start: int = 0) -> int:
    """The fewest whole frames that hold a whole number of loops of `length` frames (a tempo's loop
    at 25 fps, 46.875 frames: 8 loops in 375), so an export repeats at the loop's exact period.
    NoWholeLoops when more than MAX_LOOPS loops would be needed."""
    for loops in range(1, MAX_LOOPS + 1):
        frames = loops * length
        if abs(frames - round(frames)) < 1e-6:
            return int(round(frames))
    raise NoWholeLoops(start, length)


MAX_LOOPS = 16


def turns_of(obj, stored: StoredBasis | None = None) -> Turns | None:
    """The letter's real turns (every rotate mode, with each separate piece's spin), or None when
    its turns are linear. Raises ValueError for a spin on a part that is joined to another."""
    letter = obj.modal_letter
    spins = {part.name: part.spin for part in letter.parts if part.spin}
    if not letter.real_turns:
        if spins:
            raise ValueError("a spin needs Real Turns: switch it on in the Drive panel")
        return None
    stored = stored or stored_basis(obj)
    joined = sorted(set(spins) - set(stored.separate_parts()))
    if joined:
        raise ValueError(f"{', '.join(map(repr, joined))} {'is' if len(joined) == 1 else 'are'} joined to another "
                         "part and would tear if spun: only a separate piece (the dot of i, an accent) spins")
    rates = stored.turn_rates()
    modes = tuple(m for m, mode in enumerate(letter.modes) if mode.kind == "rotate" and mode.layer == "rigid")
    return Turns(modes, tuple(float(rates[m]) for m in modes), tuple(spins.get(letter.modes[m].part, 0) for m in modes))


def turn_key_name(mode) -> str:
    return f"{mode.key}.{TURN_KEY}"


def _ensure_turn_keys(obj, keys: Keys) -> None:
    """Every turned mode's turn key (made from its rotate key the first time), and every turned
    rotate key's slider range wide enough for the sine it plays."""
    shape_keys = obj.data.shape_keys
    rest = key_points(shape_keys.reference_key)
    reaches = keys.slider_reach()
    for i, m in enumerate(keys.turned):
        mode = obj.modal_letter.modes[m]
        rotate = shape_keys.key_blocks[mode.key]
        reach = reaches[m]
        rotate.slider_min, rotate.slider_max = min(rotate.slider_min, -reach), max(rotate.slider_max, reach)
        if shape_keys.key_blocks.get(turn_key_name(mode)) is None:
            offsets = key_points(rotate) - rest
            turned = rest.copy()
            turned[..., :2] += turn_offsets(offsets[..., :2], keys.turns.rates[i], keys.units[m], y_up=True)
            block = obj.shape_key_add(name=turn_key_name(mode), from_mix=False)
            block.slider_min, block.slider_max, block.value = 0.0, 1.0, 0.0
            for a, attr in enumerate(BEZIER_ATTRIBUTES):
                block.data.foreach_set(attr, turned[a].ravel())


def keys_of(obj, stored: StoredBasis | None = None) -> Keys:
    return Keys(key_units(obj.modal_letter), turns_of(obj, stored))


def keys_and_motion(obj) -> tuple[Keys, Motion]:
    """The letter's keys and what they play, from one reading of its stored basis."""
    stored = stored_basis(obj)
    return keys_of(obj, stored), motion_of(obj, stored)


def _key_blocks(obj):
    """The shape key datablock and the drive's keys that are there: one per mode, unless some were
    deleted or renamed by hand (what writes checks `letter_matches_basis` first; what only asks,
    like `is_driven` in a panel or a poll, must not raise), then the turn keys made so far."""
    key = obj.data.shape_keys
    if key is None:
        return None, []
    modes = obj.modal_letter.modes
    names = [mode.key for mode in modes] + [turn_key_name(mode) for mode in modes if mode.kind == "rotate"]
    return key, [kb for kb in (key.key_blocks.get(name) for name in names) if kb is not None]


def _played_blocks(obj, keys: Keys) -> list:
    """The blocks `keys` plays, in its order: every mode's key, then each turned mode's turn key."""
    blocks = obj.data.shape_keys.key_blocks
    modes = obj.modal_letter.modes
    return [blocks[mode.key] for mode in modes] + [blocks[turn_key_name(modes[m])] for m in keys.turned]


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


# Both are asked at every drive setting written (`refresh_drivers`) and of every glyph a title
# holds: the common answer (nothing driven, nothing keyed) comes before the keys are looked up.
def is_driven(obj) -> bool:
    key = obj.data.shape_keys
    if key is None or key.animation_data is None or not len(key.animation_data.drivers):
        return False
    return any(key.animation_data.drivers.find(path) for path in _value_paths(obj)[1])


def is_baked(obj) -> bool:
    key = obj.data.shape_keys
    fcurves = action_fcurves(key.animation_data) if key is not None else None
    return fcurves is not None and any(fcurves.find(path) for path in _value_paths(obj)[1])


REFUSED: dict[int, str] = {}  # Object.session_uid -> why its edited settings could not be played
SHARED_PREFIX = "mkt_"  # the object's custom property that plays a motion's shared variable: mkt_<name>


def _shared_path(name: str) -> str:
    return f'["{SHARED_PREFIX}{name}"]'


def _scripted(driver, expression: str) -> None:
    driver.type = 'SCRIPTED'
    driver.expression = expression


def write_drivers(obj, motion: Motion | None = None) -> None:
    """One driver per key the drive plays (`motion`, or the letter's own): its slider value as a
    simple expression of `frame`, the motion's shared variables and its inputs. A turn key that no longer turns
    is left at rest, undriven. ValueError, before anything is written, for settings that cannot play."""
    if motion is None:
        keys, motion = keys_and_motion(obj)
    else:
        keys = keys_of(obj)
    expressions = keys.expressions(motion)
    variables = shared_variables(motion)
    reads = {name: _shared_path(name) for name in variables} | \
        {name: f'["{prop}"]' for name, prop in motion_inputs(motion).items()}
    REFUSED.pop(obj.session_uid, None)
    _ensure_turn_keys(obj, keys)
    remove_drivers(obj)
    for kb in _key_blocks(obj)[1]:
        kb.value = 0.0
    for name, expression in variables.items():
        obj[SHARED_PREFIX + name] = 0.0
        _scripted(obj.driver_add(_shared_path(name)).driver, expression)
    for kb, expression in zip(_played_blocks(obj, keys), expressions):
        driver = kb.driver_add("value").driver
        for name, path in reads.items():
            variable = driver.variables.new()
            variable.name, variable.type = name, 'SINGLE_PROP'
            target = variable.targets[0]
            target.id_type, target.id, target.data_path = 'OBJECT', obj, path
        _scripted(driver, expression)


def drive_problem(obj) -> str | None:
    """Why the letter's drive settings cannot play (a spin on a joined part, an expression past
    Blender's length), with what to do; None when they can."""
    try:
        keys, motion = keys_and_motion(obj)
        keys.expressions(motion)
    except ValueError as exc:
        return f"'{obj.name}': {exc}"
    return None


def refresh_drivers(obj) -> None:
    """After a drive setting changes: rewrite the drivers if they are what plays (and the curve still
    matches its basis: an older version's sliders meant other sizes, a key deleted by hand leaves
    nothing to drive; the operators say so). Settings that cannot play (half-typed strike frames, a
    spin on a joined part) leave the last drivers playing, and the panel says why."""
    if obj.modal_letter.is_modal and is_driven(obj) and letter_matches_basis(obj) is None:
        try:
            write_drivers(obj)
        except ValueError as problem:  # half-typed strike frames, say: the last drivers play on
            REFUSED[obj.session_uid] = str(problem)


def refused(obj) -> str | None:
    """Why the drivers still play the settings as they were before the last edit (shown in the panel)."""
    return REFUSED.get(obj.session_uid) if is_driven(obj) else None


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
    """The keys' drivers, and the shared variables' driven properties they read."""
    for kb in _key_blocks(obj)[1]:
        kb.driver_remove("value")
    for name in [name for name in obj.keys() if name.startswith(SHARED_PREFIX)]:
        obj.driver_remove(f'["{name}"]')
        del obj[name]


def bake(obj) -> np.ndarray:
    """Replace the drivers by keyframes on every frame the motion spans (the frames keyed): a loop's
    repeated by a Cycles modifier, a once-action's and a strike's holding their first pose before
    and their last after."""
    keys, motion = keys_and_motion(obj)
    frames = span_frames(motion)
    values = keys.values(motion, frames)
    _ensure_turn_keys(obj, keys)
    stop(obj)
    key = obj.data.shape_keys
    paths = [kb.path_from_id("value") for kb in _played_blocks(obj, keys)]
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
        if motion.loops:
            fcurve.modifiers.new('CYCLES')
        fcurve.update()
    return frames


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
    """The live drivers, in place of any baked keyframes (kept if the drivers cannot be written)."""
    write_drivers(obj)
    unbake(obj)


def clear(obj) -> None:
    """Back to plain sliders at rest."""
    stop(obj)
    for kb in _key_blocks(obj)[1]:
        kb.value = 0.0
