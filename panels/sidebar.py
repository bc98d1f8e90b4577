"""The sidebar tab "Modal" in the 3D viewport: compute, scrub, drive, animate from a prompt, bake,
render."""
import textwrap

import bpy

from ..operators import animation, tasks
from ..operators.curve_operator import modal_object
from ..operators.live_text import NOTES
from ..operators.modes import source_text
from ..operators.title import glyphs_of, is_overridden, title_of

# Blender's colour-tag icons nearest to modal_core.geometry.parts.PART_COLOURS, in the same order, so a
# part's label matches its colour in the Show Parts overlay. Blender 4.4 renamed them from
# SEQUENCE_COLOR_nn to STRIP_COLOR_nn (an unknown icon name makes the whole panel fail to draw).
_COLOUR_TAG = "STRIP_COLOR_{:02d}" if bpy.app.version >= (4, 4, 0) else "SEQUENCE_COLOR_{:02d}"
PART_ICONS = tuple(_COLOUR_TAG.format(tag) for tag in (1, 4, 5, 2, 6, 5, 7, 8))
WHOLE_ICON = _COLOUR_TAG.format(9)


class _Sidebar:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Modal"


class _ModalSubpanel(_Sidebar):
    bl_parent_id = "MKT_PT_letter"

    @classmethod
    def poll(cls, context):
        return modal_object(context) is not None


def missing_keys(obj) -> list[str]:
    """The shape keys of the curve's modes that are gone (deleted or renamed by hand)."""
    blocks = obj.data.shape_keys.key_blocks if obj.data.shape_keys else {}
    return [mode.key for mode in obj.modal_letter.modes if mode.key not in blocks]


class _IntactSubpanel(_ModalSubpanel):
    """Shows the mode sliders or the drive: only while every mode still has its shape key."""

    @classmethod
    def poll(cls, context):
        obj = modal_object(context)
        return obj is not None and not missing_keys(obj)


def _part_groups(letter):
    """[(label, icon, modes, part or None)] in part order, the whole-letter modes last."""
    groups = [(part.name.replace("_", " "), PART_ICONS[i % len(PART_ICONS)],
               [m for m in letter.modes if m.part == part.name], part) for i, part in enumerate(letter.parts)]
    whole = [m for m in letter.modes if m.part == "whole"]
    return groups + ([("whole letter", WHOLE_ICON, whole, None)] if whole else [])


class MKT_PT_letter(_Sidebar, bpy.types.Panel):
    bl_label = "Modal Typography"

    def draw(self, context):
        layout = self.layout
        draw_compute(layout, context)
        obj = modal_object(context)
        if obj is None:
            if title_of(context.active_object) is None:
                layout.label(text="Select a text object: a letter, a word or lines", icon='INFO')
            return
        letter = obj.modal_letter
        col = layout.column(align=True)
        col.label(text=f"{letter.letter}: {len(letter.modes)} modes, {len(letter.parts)} parts", icon='CURVE_DATA')
        if letter.title:
            col.label(text=f"glyph {letter.glyph_position + 1} of '{letter.title.name}'", icon='OUTLINER_COLLECTION')
        if letter.source:
            col.label(text=f"from '{letter.source.name}'", icon='FONT_DATA')
        missing = missing_keys(obj)
        if missing:
            wrapped_label(layout, f"{len(missing)} of its {len(letter.modes)} shape keys are gone (deleted or "
                                  "renamed): press Compute Modes again", icon='ERROR')


class _TitlePanel(_Sidebar):
    """Shown while a title or one of its glyphs is active."""

    @classmethod
    def poll(cls, context):
        return title_of(context.active_object) is not None


class MKT_PT_title(_TitlePanel, bpy.types.Panel):
    """The title the active object is (its empty) or is a glyph of: one drive for all its glyphs."""
    bl_label = "Title"

    def draw(self, context):
        layout = self.layout
        title = title_of(context.active_object)
        settings = title.modal_title
        glyphs = glyphs_of(title)
        col = layout.column(align=True)
        col.label(text=f"'{title.name}': {len(glyphs)} glyphs", icon='OUTLINER_COLLECTION')
        if settings.source:
            col.label(text=f"from '{settings.source.name}'", icon='FONT_DATA')
        layout.row().prop(settings, "drive_kind", expand=True)
        strikes = settings.drive_kind == 'STRIKE'
        if strikes:
            draw_strike(layout, settings.strike)
            layout.operator("mkt.strike_title", icon='PLAY')
        else:
            draw_preset(layout, settings, "mkt.apply_title_preset")
        row = layout.row(align=True)
        row.prop(settings, "stagger")
        row.prop(settings, "direction", text="")
        if settings.direction == 'RANDOM':
            layout.prop(settings, "stagger_seed")
        if settings.drive_kind == 'ONCE':
            draw_once(layout, settings.once)
        col = layout.column(align=True)
        if strikes:  # a strike counts its stagger in frames: the Loop is its span
            col.prop(settings, "loop_frames", text="Stagger Span")
        else:
            col.prop(settings, "loop_frames")
            col.prop(settings, "start_frame")
            col.prop(settings, "speed")
        draw_tempo(layout, settings.tempo)
        for note in title.get(NOTES, []):
            wrapped_label(layout, f"Not carried over: {note}", icon='ERROR')
        edited = [obj.modal_letter.letter for obj in glyphs if is_overridden(obj)]
        if edited:
            wrapped_label(layout, f"Edited on their own: {' '.join(edited)} (▶ overwrites them)", icon='INFO')
        row = layout.row(align=True)
        row.operator("mkt.remove_title_drive", icon='X')
        row.operator("mkt.bake_title", icon='KEYFRAME')
        row.operator("mkt.unbake_title", icon='DRIVER')
        layout.operator("mkt.setup_title_render", icon='CAMERA_DATA')


def draw_tempo(layout, tempo) -> None:
    """A title's tempo: BPM and beats per loop (the loop's length), tap, and accents on the downbeats."""
    box = layout.box()
    row = box.row(align=True)
    row.prop(tempo, "enabled")
    row.operator("mkt.tap_tempo", icon='SOUND')
    if tempo.enabled:
        row = box.row(align=True)
        row.prop(tempo, "bpm")
        row.prop(tempo, "beats")
        box.operator("mkt.strike_downbeats", icon='KEYFRAME_HLT')


class MKT_PT_title_selector(_TitlePanel, bpy.types.Panel):
    """After Effects' Range and Wiggly selectors: how much each glyph's drive plays, and when."""
    bl_label = "Range Selector"
    bl_parent_id = "MKT_PT_title"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        settings = title_of(context.active_object).modal_title
        selector, wiggly = settings.selector, settings.wiggly
        self.layout.prop(selector, "enabled")
        layout = self.layout.column()
        layout.active = selector.enabled
        col = layout.column(align=True)
        for field in ("start", "end", "offset"):
            col.prop(selector, field)
        layout.prop(selector, "units")
        layout.prop(selector, "based_on")
        layout.prop(selector, "shape")
        col = layout.column(align=True)
        col.prop(selector, "ease_high", slider=True)
        col.prop(selector, "ease_low", slider=True)
        row = layout.row(align=True)
        row.prop(selector, "randomize")
        if selector.randomize:
            row.prop(selector, "seed")
        layout.prop(selector, "delay")
        box = layout.box()
        box.prop(wiggly, "enabled")
        if wiggly.enabled:
            col = box.column(align=True)
            for field in ("min_amount", "max_amount", "wiggles", "correlation", "temporal_phase", "spatial_phase",
                          "seed"):
                col.prop(wiggly, field)
        wrapped_label(layout, "Key Start, End or Offset, then press ▶ (or Strike Title): the wave is read from "
                              "the keys then", icon='INFO')


class MKT_PT_title_prompt(_TitlePanel, bpy.types.Panel):
    """The title's Animate from Prompt: one caption for every glyph, one progress bar for the run."""
    bl_label = "Animate from Prompt"
    bl_parent_id = "MKT_PT_title"

    def draw(self, context):
        layout = self.layout
        title = title_of(context.active_object)
        draw_job(layout, tasks.title_job_of(title), "mkt.animate_title_from_prompt", "Animate Title from Prompt…",
                 "mkt.cancel_title_prompt", "mkt.resume_title_prompt")
        records = [obj.modal_letter.prompt for obj in glyphs_of(title)]
        if records and all(record.job_dir for record in records):
            record = records[0]
            box = layout.box()
            wrapped_label(box, f"“{record.caption}”", icon='TEXT')
            box.label(text=f"{record.steps} steps, seeds {record.seed}–{records[-1].seed}, {record.frames} frames"
                           f"{', frozen shape' if record.frozen_shape else ''}")
            box.label(text=record.model, icon='OUTLINER_DATA_LIGHTPROBE')


class MKT_PT_modes(_IntactSubpanel, bpy.types.Panel):
    bl_label = "Modes"

    def draw(self, context):
        obj = modal_object(context)
        letter = obj.modal_letter
        blocks = obj.data.shape_keys.key_blocks
        row = self.layout.row(align=True)
        row.prop(letter, "show_parts", toggle=True, icon='COLOR')
        row.operator("mkt.reset_modes", icon='LOOP_BACK')
        held = [part.name for part in letter.parts if part.hold]
        # read once a draw, and only while a spin can be set
        spinnable = animation.stored_basis(obj).separate_parts() if letter.real_turns else []
        for label, icon, modes, part in _part_groups(letter):
            box = self.layout.box()
            row = box.row(align=True)
            row.label(text=label, icon=icon)
            if part is not None:
                row.prop(part, "hold", text="Hold", toggle=True, icon='PINNED' if part.hold else 'UNPINNED')
                if letter.real_turns and (part.spin or part.name in spinnable):
                    row.prop(part, "spin")
            elif held:
                row.label(text="still: a part is held", icon='PINNED')
            col = box.column(align=True)
            for mode in modes:
                col.prop(blocks[mode.key], "value", text=mode.kind.replace("_", " "), slider=True)


class MKT_PT_drive(_IntactSubpanel, bpy.types.Panel):
    bl_label = "Drive"

    def draw(self, context):
        layout = self.layout
        obj = modal_object(context)
        letter = obj.modal_letter
        layout.row().prop(letter, "drive_kind", expand=True)
        if letter.drive_kind == 'STRIKE':
            draw_strike(layout, letter.strike)
            problem = animation.refused(obj)
            if problem:
                wrapped_label(layout, f"Still playing the last settings: {problem}", icon='ERROR')
        else:
            if letter.drive_kind == 'ONCE':
                draw_once(layout, letter.once)
                layout.operator("mkt.pose_from_sliders", icon='ARMATURE_DATA')
            draw_preset(layout, letter, "mkt.apply_preset")
            col = layout.column(align=True)
            col.prop(letter, "loop_frames")
            col.prop(letter, "start_frame")
            col.prop(letter, "speed")
            col.prop(letter, "a_max")
        layout.prop(letter, "real_turns")

        driven, baked = animation.is_driven(obj), animation.is_baked(obj)
        row = layout.row(align=True)
        row.operator("mkt.apply_drive", icon='DRIVER' if not driven else 'FILE_REFRESH')
        row.operator("mkt.remove_drive", icon='X')
        row = layout.row(align=True)
        row.operator("mkt.bake_drive", icon='KEYFRAME')
        row.operator("mkt.unbake_drive", icon='DRIVER')
        layout.label(text="Playing: keyframes (baked)" if baked else
                     "Playing: sine drivers" if driven else "Still: sliders are free", icon='INFO')


def draw_preset(layout, settings, operator: str) -> None:
    """The preset, its seed (the gait's), ▶ and its strength (a letter's or a title's)."""
    row = layout.row(align=True)
    row.prop(settings, "preset", text="")
    if settings.preset == 'gait':
        row.prop(settings, "seed")
    row.operator(operator, text="", icon='PLAY')
    layout.prop(settings, "strength", slider=True)


def draw_strike(layout, strike) -> None:
    """A strike's settings (a letter's or a title's)."""
    layout.prop(strike, "frames", icon='KEYFRAME')
    col = layout.column(align=True)
    col.prop(strike, "pitch")
    col.prop(strike, "damping", slider=True)
    col.prop(strike, "strength", slider=True)


class MKT_PT_drive_amplitudes(_IntactSubpanel, bpy.types.Panel):
    bl_label = "Amplitudes and Phases"
    bl_parent_id = "MKT_PT_drive"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        letter = modal_object(context).modal_letter
        phases = {part.name: part for part in letter.parts}
        for label, icon, modes, _ in _part_groups(letter):
            box = self.layout.box()
            if modes[0].part == "whole":
                box.prop(letter, "whole_phase", text=f"{label} phase", icon=icon)
            else:
                box.prop(phases[modes[0].part], "phase", text=f"{label} phase", icon=icon)
            col = box.column(align=True)
            for mode in modes:
                col.prop(mode, "amplitudes", text=mode.kind.replace("_", " "))


class MKT_PT_drive_library(_IntactSubpanel, bpy.types.Panel):
    """Copy and paste a drive between letters, glyphs and faces, or keep it in the drive library."""
    bl_label = "Copy, Paste and Library"
    bl_parent_id = "MKT_PT_drive"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        row = self.layout.row(align=True)
        row.operator("mkt.copy_drive", icon='COPYDOWN')
        row.operator("mkt.paste_drive", icon='PASTEDOWN')
        row = self.layout.row(align=True)
        row.operator("mkt.save_drive", icon='FILE_TICK')
        row.operator("mkt.apply_saved_drive", text="Apply Saved…", icon='FILE_FOLDER')


def draw_once(layout, once) -> None:
    """A Once drive's action, length and easing (a letter's or a title's)."""
    layout.row().prop(once, "action", expand=True)
    row = layout.row(align=True)
    row.prop(once, "length")
    row.prop(once, "easing", text="")


def wrapped_label(layout, text: str, icon: str = 'NONE', width: int = 42) -> None:
    """A long message over several lines (a sidebar label would cut it off)."""
    col = layout.column(align=True)
    for i, line in enumerate(textwrap.wrap(text, width)):
        col.label(text=line, icon=icon if i == 0 else 'BLANK1')


def draw_compute(layout, context) -> None:
    """Compute Modes; while a title's runs, its progress and Cancel instead; the message of a run
    that failed, was cancelled or warned."""
    obj = context.active_object
    text = source_text(obj) if obj is not None else None
    job = tasks.COMPUTES.get(text.session_uid) if text is not None else None
    if job is not None and job.live:
        layout.progress(factor=job.fraction, type='BAR', text=job.progress_text)
        layout.operator("mkt.cancel_compute", icon='CANCEL')
        return
    layout.operator("mkt.compute_modes", icon='FORCE_HARMONIC')
    if job is not None and (job.status != tasks.DONE or job.warnings):
        wrapped_label(layout, job.message, icon='ERROR' if job.status == tasks.FAILED else 'INFO')


def draw_job(layout, job, start: str, start_text: str, cancel: str, resume: str) -> None:
    """A letter's or a title's Animate from Prompt job: its progress and `cancel` while it runs,
    else `start`, the last run's message and `resume`; the latest preview."""
    if job is not None and job.live:
        layout.progress(factor=job.fraction, type='BAR', text=job.progress_text)
        layout.operator(cancel, icon='CANCEL')
    else:
        layout.operator(start, text=start_text, icon='SHADERFX')
        if job is not None:
            wrapped_label(layout, job.message, icon='ERROR' if job.status == tasks.FAILED else 'INFO')
            if job.resumable:
                layout.operator(resume, icon='PLAY')
    if job is not None and job.preview is not None:
        layout.template_icon(icon_value=job.preview.icon_id, scale=8.0)


class MKT_PT_prompt(_ModalSubpanel, bpy.types.Panel):
    bl_label = "Animate from Prompt"

    def draw(self, context):
        layout = self.layout
        obj = modal_object(context)
        draw_job(layout, tasks.job_of(obj), "mkt.animate_from_prompt", "Animate from Prompt…", "mkt.cancel_prompt",
                 "mkt.resume_prompt")
        record = obj.modal_letter.prompt
        if record.job_dir:
            box = layout.box()
            wrapped_label(box, f"“{record.caption}”", icon='TEXT')
            box.label(text=f"{record.steps} steps, seed {record.seed}, {record.frames} frames"
                           f"{', frozen shape' if record.frozen_shape else ''}")
            box.label(text=record.model, icon='OUTLINER_DATA_LIGHTPROBE')
            box.prop(record, "job_dir", text="")
            box.operator("mkt.apply_prompt_result", icon='FILE_REFRESH')


class MKT_PT_render(_ModalSubpanel, bpy.types.Panel):
    bl_label = "Render"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        self.layout.operator("mkt.setup_render", icon='CAMERA_DATA')
        self.layout.prop(context.scene.render, "engine")
        row = self.layout.row(align=True)  # the selected letters (a title: all of them) in one file
        row.operator("mkt.export_lottie", text="Lottie", icon='EXPORT')
        row.operator("mkt.export_svg", text="SVG", icon='EXPORT')
        row.operator("mkt.export_video", text="Video", icon='FILE_MOVIE')


classes = (
    MKT_PT_letter,
    MKT_PT_title,
    MKT_PT_title_selector,
    MKT_PT_title_prompt,
    MKT_PT_modes,
    MKT_PT_drive,
    MKT_PT_drive_amplitudes,
    MKT_PT_drive_library,
    MKT_PT_prompt,
    MKT_PT_render,
)
