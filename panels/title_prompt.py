"""The Title panel's Animate from Prompt: one caption for every glyph, one progress bar for the run."""
import bpy

from ..operators import tasks
from ..operators.title import glyphs_of, title_of
from .sidebar import wrapped_label


class MKT_PT_title_prompt(bpy.types.Panel):
    bl_label = "Animate from Prompt"
    bl_parent_id = "MKT_PT_title"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Modal"

    @classmethod
    def poll(cls, context):
        return title_of(context.active_object) is not None

    def draw(self, context):
        layout = self.layout
        title = title_of(context.active_object)
        job = tasks.title_job_of(title)
        if job is not None and job.live:
            layout.progress(factor=job.fraction, type='BAR', text=job.progress_text)
            layout.operator("mkt.cancel_title_prompt", icon='CANCEL')
        else:
            layout.operator("mkt.animate_title_from_prompt", text="Animate Title from Prompt…", icon='SHADERFX')
            if job is not None:
                wrapped_label(layout, job.message, icon='ERROR' if job.status == tasks.FAILED else 'INFO')
                if job.resumable:
                    layout.operator("mkt.resume_title_prompt", icon='PLAY')
        preview = job.preview if job is not None else None
        if preview is not None:
            layout.template_icon(icon_value=preview.icon_id, scale=8.0)
        records = [obj.modal_letter.prompt for obj in glyphs_of(title)]
        if records and all(record.job_dir for record in records):
            record = records[0]
            box = layout.box()
            wrapped_label(box, f"“{record.caption}”", icon='TEXT')
            box.label(text=f"{record.steps} steps, seeds {record.seed}–{records[-1].seed}, {record.frames} frames"
                           f"{', frozen shape' if record.frozen_shape else ''}")
            box.label(text=record.model, icon='OUTLINER_DATA_LIGHTPROBE')


classes = (MKT_PT_title_prompt,)
