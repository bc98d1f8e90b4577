"""Export the selected modal letters as Lottie or SVG (all of them in one file: a title is its
letters), and render one loop as video: MP4 (H.264) or PNG frames with alpha for compositing.

Blender plays the frames, `modal_core.export` writes them. Every selected modal letter's curve is
read as Blender evaluates it (drivers or baked keys applied) at each frame of one loop (a Once:
of its action, first frame to last, played once and held), in the
active letter's plane, so letters side by side stay side by side. A letter without a drive is
exported as it stands, and the report says so.
"""
import os
from pathlib import Path

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ..modal_core.export import ExportError, GlyphFrames, frame_loop, write_lottie, write_svg
from ..modal_core.export.frames import DEFAULT_SIZE, DEFAULT_TOLERANCE, srgb_from_linear, writable_target
from ..modal_core.geometry.outline import Outline
from . import animation
from .letter import BLENDER_FILL_RULE, _spline_arrays, is_modal_curve
from .title import glyphs_of

NOTHING_SELECTED = "Select one or more modal letters (curves made by Compute Modes) to export"
NO_MATERIAL_INK = (0.0, 0.0, 0.0)


def selected_letters(context) -> list:
    """The selected modal curves and the glyphs of selected titles, the active one (or the active
    title's first glyph) first: its plane is the picture's."""
    letters = [obj for obj in context.selected_objects if is_modal_curve(obj)]
    for title in (obj for obj in context.selected_objects if obj.modal_title.is_title):
        letters += [glyph for glyph in glyphs_of(title) if glyph not in letters]
    active = context.active_object
    first = glyphs_of(active)[:1] if active is not None and active.modal_title.is_title else [active]
    return sorted(letters, key=lambda obj: obj not in first)


def fill_colour(obj) -> tuple:
    """The curve's first material's colour (its Principled BSDF's base colour, or its viewport
    colour), as sRGB; black without a material."""
    material = next((m for m in obj.data.materials if m is not None), None)
    if material is None:
        return NO_MATERIAL_INK
    colour = material.diffuse_color
    # Blender 5.0 always renders a material's nodes (and deprecates use_nodes)
    if material.node_tree is not None and (bpy.app.version >= (5, 0, 0) or material.use_nodes):
        bsdf = next((n for n in material.node_tree.nodes if n.type == 'BSDF_PRINCIPLED'), None)
        if bsdf is not None:
            colour = bsdf.inputs["Base Color"].default_value
    return tuple(srgb_from_linear(c) for c in colour[:3])


def _outline_now(obj, depsgraph, to_plane) -> Outline:
    """The curve as Blender evaluates it now, in the picture's plane (x, y)."""
    evaluated = obj.evaluated_get(depsgraph)
    curve = evaluated.to_curve(depsgraph, apply_modifiers=True)  # shape keys and their drivers applied
    matrix = np.array(to_plane @ obj.matrix_world)
    splines = [[(points @ matrix[:3, :3].T + matrix[:3, 3])[:, :2] for points in arrays]
               for arrays in _spline_arrays(curve)]
    evaluated.to_curve_clear()
    return Outline.from_bezier_points(splines, fill_rule=BLENDER_FILL_RULE)


def letters_loop(context, letters, size: int = DEFAULT_SIZE):
    """The letters over one loop (or a Once's action, first frame to last) as
    `modal_core.export.Loop` (the scene's frame rate); the letters' notes (stills) ride along on
    `loop.notes`."""
    if not letters:
        raise ExportError(NOTHING_SELECTED)
    scene = context.scene
    moving = [obj for obj in letters if animation.is_driven(obj) or animation.is_baked(obj)]
    notes = [f"'{obj.name}' has no drive: exported as a still (press a preset's ▶ or Apply Drive to move it)"
             for obj in letters if obj not in moving]
    try:
        frames, loops = animation.played_frames(moving) or (range(scene.frame_current, scene.frame_current + 1), True)
    except ValueError as exc:
        raise ExportError(str(exc)) from None
    start = frames[0]
    to_plane = letters[0].matrix_world.inverted()
    per_frame = {obj.name: [] for obj in letters}
    current = scene.frame_current
    try:
        for frame in frames:
            scene.frame_set(frame)
            depsgraph = context.evaluated_depsgraph_get()
            for obj in letters:
                if obj in moving or frame == start:
                    per_frame[obj.name].append(_outline_now(obj, depsgraph, to_plane).contours)
    finally:
        scene.frame_set(current)
    glyphs = [GlyphFrames(obj.name, [np.stack(c) for c in zip(*per_frame[obj.name])], fill_colour(obj),
                          BLENDER_FILL_RULE) for obj in letters]
    fps = scene.render.fps / scene.render.fps_base
    return frame_loop(glyphs, fps, size=size, y_up=True, notes=notes, loops=loops), start


class _ExportLetters(ExportHelper):
    """Shared by the file exporters: the selected letters, checked, framed and written."""
    bl_options = {'REGISTER'}
    size: IntProperty(name="Size", default=DEFAULT_SIZE, min=16, max=16384, subtype='PIXEL',
                      description="Pixels on the picture's longer side (it frames the whole motion)")
    tolerance: FloatProperty(name="Tolerance", default=DEFAULT_TOLERANCE, min=0.0, max=4.0, subtype='PIXEL',
                             description="Pixels the file may leave the exact frames by, merging short segments "
                                         "and dropping keys (0: every segment and every frame)")

    @classmethod
    def poll(cls, context):
        if not selected_letters(context):
            cls.poll_message_set(NOTHING_SELECTED)
            return False
        return True

    def execute(self, context):
        try:
            writable_target(bpy.path.abspath(self.filepath), self.filename_ext)  # before the frames are played
            loop, start = letters_loop(context, selected_letters(context), self.size)
            written = self.write(context, loop, start)
        except ExportError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        for note in loop.notes:
            self.report({'WARNING'}, note)
        self.report({'INFO'}, f"wrote {written}: {len(loop.glyphs)} letter(s), {loop.n_frames} frame(s), "
                              f"{loop.width} × {loop.height} px")
        return {'FINISHED'}


class MKT_OT_export_lottie(_ExportLetters, bpy.types.Operator):
    """Export the selected modal letters' loop as a Lottie (Bodymovin JSON) file: one shape layer per
    letter, for the web, apps and After Effects"""
    bl_idname = "mkt.export_lottie"
    bl_label = "Export Lottie"
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    def write(self, context, loop, start):
        return write_lottie(loop, bpy.path.abspath(self.filepath), Path(self.filepath).stem, self.tolerance)


class MKT_OT_export_svg(_ExportLetters, bpy.types.Operator):
    """Export the selected modal letters as SVG: the loop animated (SMIL), or still frames"""
    bl_idname = "mkt.export_svg"
    bl_label = "Export SVG"
    filename_ext = ".svg"
    filter_glob: StringProperty(default="*.svg", options={'HIDDEN'})
    frames: EnumProperty(name="Frames", items=[
        ('ANIMATED', "Animated loop", "One SVG whose paths play the loop, repeating"),
        ('CURRENT', "Current frame", "A still SVG of the scene's current frame"),
        ('EACH', "Each frame", "A still SVG of every frame of the loop: name_0001.svg, … (by scene frame)")])

    def write(self, context, loop, start):
        path = Path(bpy.path.abspath(self.filepath))
        if self.frames == 'ANIMATED':
            return write_svg(loop, path, None, self.tolerance)
        if self.frames == 'CURRENT':
            frame = context.scene.frame_current - start
            frame = frame % loop.n_frames if loop.loops else min(max(frame, 0), loop.n_frames - 1)  # a Once holds
            return write_svg(loop, path, frame, self.tolerance)
        for f in range(loop.n_frames):
            write_svg(loop, path.with_name(f"{path.stem}_{start + f:04d}.svg"), f, self.tolerance)
        return path.with_name(f"{path.stem}_####.svg")


def _video_settings(render, transparent: bool):
    """Set the render output to an MP4 (H.264) or PNG frames with alpha; the settings it replaced."""
    image = render.image_settings
    names = [(render, "film_transparent"), (image, "file_format"), (image, "color_mode"),
             (render.ffmpeg, "format"), (render.ffmpeg, "codec")]
    if hasattr(image, "media_type"):  # Blender 5.0 chooses image or video first
        names.insert(1, (image, "media_type"))
    saved = [(owner, name, getattr(owner, name)) for owner, name in names]
    render.film_transparent = transparent
    if hasattr(image, "media_type"):
        image.media_type = 'IMAGE' if transparent else 'VIDEO'
    if transparent:
        image.file_format, image.color_mode = 'PNG', 'RGBA'
    else:
        image.file_format = 'FFMPEG'
        render.ffmpeg.format, render.ffmpeg.codec = 'MPEG4', 'H264'
        image.color_mode = 'RGB'
    return saved


class MKT_OT_export_video(bpy.types.Operator, ExportHelper):
    """Render one loop of the scene camera's view: an MP4 (H.264, Blender's own FFmpeg), or PNG frames
    with alpha for compositing (Set Up Render first frames the letter)"""
    bl_idname = "mkt.export_video"
    bl_label = "Export Video"
    bl_options = {'REGISTER'}
    filename_ext = ".mp4"
    filter_glob: StringProperty(default="*.mp4", options={'HIDDEN'})
    kind: EnumProperty(name="Video", items=[
        ('MP4', "MP4 (H.264)", "One movie file, opaque"),
        ('PNG', "PNG frames with alpha", "One transparent PNG per frame (name_0001.png, …) for compositing")])

    @classmethod
    def poll(cls, context):
        if not selected_letters(context):
            cls.poll_message_set(NOTHING_SELECTED)
            return False
        if context.scene.camera is None:
            cls.poll_message_set("The scene has no camera: press Set Up Render first")
            return False
        return True

    def execute(self, context):
        scene, render = context.scene, context.scene.render
        letter = selected_letters(context)[0]
        target = Path(bpy.path.abspath(self.filepath))
        try:
            writable_target(target if self.kind == 'MP4' else target.with_suffix(".mp4"), ".mp4")
        except ExportError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        if not (animation.is_driven(letter) or animation.is_baked(letter)):
            self.report({'WARNING'}, f"'{letter.name}' has no drive: the video shows it still")
        frames = animation.played_frames([letter]) if animation.is_driven(letter) or animation.is_baked(letter) else None
        frames = frames[0] if frames else range(scene.frame_current, scene.frame_current + 1)
        saved = [(scene, "frame_start", scene.frame_start), (scene, "frame_end", scene.frame_end),
                 (render, "filepath", render.filepath), (render, "use_file_extension", render.use_file_extension),
                 *_video_settings(render, self.kind == 'PNG')]
        scene.frame_start, scene.frame_end = frames[0], frames[-1]
        # Blender writes the movie under its own name; it is renamed onto the target once whole
        partial = target.with_name(f".{target.stem}.partial.mp4")
        render.filepath = str(partial) if self.kind == 'MP4' else str(target.with_suffix("")) + "_"
        render.use_file_extension = self.kind == 'PNG'
        try:
            bpy.ops.render.render(animation=True)
            if self.kind == 'MP4':
                if not partial.is_file():
                    raise RuntimeError("Blender's FFmpeg output wrote no movie")
                os.replace(partial, target)
        except (RuntimeError, OSError) as exc:
            partial.unlink(missing_ok=True)
            self.report({'ERROR'}, f"the video could not be rendered ({exc}); nothing was written")
            return {'CANCELLED'}
        finally:  # in the order saved: the file format before the colour modes it allows
            for owner, name, value in saved:
                setattr(owner, name, value)
        self.report({'INFO'}, f"wrote {target if self.kind == 'MP4' else str(target.with_suffix('')) + '_####.png'}")
        return {'FINISHED'}


def menu_export(self, context):
    self.layout.operator(MKT_OT_export_lottie.bl_idname, text="Modal Letters as Lottie (.json)")
    self.layout.operator(MKT_OT_export_svg.bl_idname, text="Modal Letters as SVG (.svg)")
    self.layout.operator(MKT_OT_export_video.bl_idname, text="Modal Letters as Video (.mp4, .png)")


classes = (
    MKT_OT_export_lottie,
    MKT_OT_export_svg,
    MKT_OT_export_video,
)


def register():
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
