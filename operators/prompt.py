r"""Animate from Prompt on a modal curve: start (or resume) a backend job, cancel it, apply its
result again later.

In background mode (`blender -b`, no timers) the operators block until the job ends, so a batch
script reads, for example:

    blender -b letter.blend --python-exit-code 1 --python-expr "import bpy; \
        bpy.context.view_layer.objects.active = bpy.data.objects['Text Modes']; \
        bpy.ops.mkt.animate_from_prompt(caption='a bird beating its wings'); bpy.ops.wm.save_mainfile()"
"""
import bpy
from bpy.props import BoolProperty, IntProperty, StringProperty

from ..sds_backend import protocol
from . import prompt_io, tasks
from .backend import BackendError
from .modes import ModalCurveOperator, modal_object
from .preferences import MKT_Preferences, user_dir


def backend_python(prefs):
    python = prefs.python()
    if python is None:
        raise BackendError("No backend Python yet: press Set Up Backend in this extension's Preferences, or "
                           "choose a Python with requirements-backend.txt installed there")
    if not python.is_file():
        raise BackendError(f"The backend Python {python} does not exist: choose another in this extension's "
                           "Preferences, or press Set Up Backend")
    return python


def _live(obj) -> bool:
    job = tasks.job_of(obj)
    return job is not None and job.live


def _resumable(obj) -> bool:
    job = tasks.job_of(obj)
    return job is not None and job.resumable


IDLE = (lambda obj: not _live(obj), "'{name}' has a job running: Cancel it first")
LIVE = (_live, "No job is running for '{name}'")
RESUMABLE = (_resumable, "Nothing to resume: '{name}' has no cancelled or stopped job with a checkpoint")
HAS_RESULT = (lambda obj: bool(obj.modal_letter.prompt.job_dir), "'{name}' has no Animate from Prompt result")


class _JobOperator(ModalCurveOperator):
    """Shared by start and resume: the wait that background mode needs."""
    checks = (IDLE,)

    wait: BoolProperty(name="Wait", options={'SKIP_SAVE', 'HIDDEN'},
                       description="Block until the job ends (the default in background mode, where timers "
                                   "do not run)")

    def submit(self, context, obj, job_for_object):
        try:
            job = job_for_object(obj, backend_python(MKT_Preferences.get_instance(context)))
            tasks.submit(job)
        except (BackendError, prompt_io.PromptError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        if not (self.wait or (bpy.app.background and not self.properties.is_property_set("wait"))):
            self.report({'INFO'}, f"'{obj.name}': {job.message} (job folder {job.job_dir})")
            return {'FINISHED'}
        tasks.wait(job)
        self.report({'INFO'} if job.status == tasks.DONE else {'ERROR'}, job.message)
        return {'FINISHED'} if job.status == tasks.DONE else {'CANCELLED'}


class MKT_OT_animate_from_prompt(_JobOperator, bpy.types.Operator):
    """Learn the drive (and a sculpted base shape) from a caption with the video model, in a separate
    process: Blender stays usable, previews arrive in the panel"""
    bl_idname = "mkt.animate_from_prompt"
    bl_label = "Animate from Prompt"
    bl_options = {'REGISTER'}  # starting writes nothing to the scene; the result comes with its own undo step

    caption: StringProperty(name="Caption", options={'SKIP_SAVE'},
                            description="What the letter should do, e.g. 'a bird beating its wings'")
    frozen_shape: BoolProperty(name="Frozen Shape", options={'SKIP_SAVE'},
                               description="Keep the letter's shape: the motion alone carries the caption")
    steps: IntProperty(name="Steps", default=protocol.DEFAULT_SETTINGS["steps"], min=1, soft_max=2000,
                       options={'SKIP_SAVE'}, description="Optimization steps (default: Preferences)")
    seed: IntProperty(name="Seed", min=0, options={'SKIP_SAVE'}, description="Random seed (default: Preferences)")
    frames: IntProperty(name="Frames per Loop", default=protocol.DEFAULT_SETTINGS["frames"], min=2, soft_max=32,
                        options={'SKIP_SAVE'},
                        description="Frames the video model sees over one loop (it was trained on 16; fewer need "
                                    "less GPU memory). The timeline's loop length stays the Drive's Loop")

    def invoke(self, context, event):
        record = modal_object(context).modal_letter.prompt
        prefs = MKT_Preferences.get_instance(context)
        self.caption, self.frozen_shape = record.caption, record.frozen_shape
        self.steps, self.seed = (record.steps, record.seed) if record.job_dir else (prefs.steps, prefs.seed)
        self.frames = record.frames or protocol.DEFAULT_SETTINGS["frames"]
        return context.window_manager.invoke_props_dialog(self, width=420)

    def apply(self, context, obj):
        prefs = MKT_Preferences.get_instance(context)
        for name in ("steps", "seed"):
            if not self.properties.is_property_set(name):
                setattr(self, name, getattr(prefs, name))

        def new_job(obj, python):
            settings = prompt_io.job_settings(
                obj.modal_letter, steps=self.steps, seed=self.seed, frames=self.frames,
                frozen_shape=self.frozen_shape, model=bpy.path.abspath(prefs.model), device=prefs.device,
                allow_download=bpy.app.online_access)
            job = prompt_io.job_for(obj, self.caption, settings)
            folder = prompt_io.new_job_dir(user_dir() / "jobs", obj.name)
            protocol.write_job(folder, job)
            return tasks.PromptJob(obj, folder, python, self.steps, ray_address=prefs.ray_address.strip())

        return self.submit(context, obj, new_job)


class MKT_OT_resume_prompt(_JobOperator, bpy.types.Operator):
    """Continue the cancelled or stopped job from its last checkpoint"""
    bl_idname = "mkt.resume_prompt"
    bl_label = "Resume"
    bl_options = {'REGISTER'}
    checks = (IDLE, RESUMABLE)

    def apply(self, context, obj):
        stopped = tasks.job_of(obj)
        ray_address = MKT_Preferences.get_instance(context).ray_address.strip()
        return self.submit(context, obj, lambda obj, python: tasks.PromptJob(
            obj, stopped.job_dir, python, stopped.steps, resume=True, ray_address=ray_address))


class MKT_OT_cancel_prompt(ModalCurveOperator, bpy.types.Operator):
    """Stop the job at its next step; its folder keeps a checkpoint to resume from, the scene stays as it was"""
    bl_idname = "mkt.cancel_prompt"
    bl_label = "Cancel"
    bl_options = {'REGISTER'}
    checks = (LIVE,)

    def execute(self, context):  # writes nothing to the curve: no check, so a damaged one can still stop
        job = tasks.job_of(modal_object(context))
        job.cancel()
        self.report({'INFO'}, f"'{job.name}': {job.message}")
        return {'FINISHED'}


class MKT_OT_apply_prompt_result(ModalCurveOperator, bpy.types.Operator):
    """Apply the object's Animate from Prompt result again from its job folder: sculpted base, drive and
    drivers (after reopening the file, or after editing the drive)"""
    bl_idname = "mkt.apply_prompt_result"
    bl_label = "Apply Result"
    checks = (HAS_RESULT, IDLE)

    def apply(self, context, obj):
        folder = bpy.path.abspath(obj.modal_letter.prompt.job_dir)
        try:
            prompt_io.apply_result(obj, folder, *prompt_io.read_finished(folder))
        except prompt_io.PromptError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, f"Applied '{obj.modal_letter.prompt.caption}' from {folder}")
        return {'FINISHED'}


classes = (
    MKT_OT_animate_from_prompt,
    MKT_OT_resume_prompt,
    MKT_OT_cancel_prompt,
    MKT_OT_apply_prompt_result,
)
