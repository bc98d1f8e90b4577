r"""Animate from Prompt on a modal curve or a title: start (or resume) a backend job, cancel it, apply
its result again later. A title runs one job per glyph (`tasks.TitleJob`), all in one backend
process (on a Ray cluster, a task each): one caption, each glyph on a canvas of its own, the
results applied together when the last glyph is done.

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
from .curve_operator import ModalCurveOperator, modal_object
from .preferences import MKT_Preferences, user_dir
from .title import glyphs_of, title_of
from .title_drive import TitleOperator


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
ON_ITS_OWN = (lambda obj: tasks.job_of(obj) is None or tasks.job_of(obj).title_uid is None,
              "'{name}''s job is one glyph of its title's: Resume the title (in the Title panel)")


class _Waits:
    """The wait that background mode needs, shared by every operator that starts jobs."""
    wait: BoolProperty(name="Wait", options={'SKIP_SAVE', 'HIDDEN'},
                       description="Block until the job ends (the default in background mode, where timers "
                                   "do not run)")

    def waited(self, job, started: str):
        """Report the submitted job (a PromptJob or a TitleJob), or block until it ends and report that."""
        if not (self.wait or (bpy.app.background and not self.properties.is_property_set("wait"))):
            self.report({'INFO'}, started)
            return {'FINISHED'}
        tasks.wait(job)
        self.report({'INFO'} if job.status == tasks.DONE else {'ERROR'}, job.message)
        return {'FINISHED'} if job.status == tasks.DONE else {'CANCELLED'}


class _JobOperator(_Waits, ModalCurveOperator):
    """Shared by start and resume."""
    checks = (IDLE,)

    def submit(self, context, obj, job_for_object):
        try:
            job = job_for_object(obj, backend_python(MKT_Preferences.get_instance(context)))
            tasks.submit(job)
        except (BackendError, prompt_io.PromptError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        return self.waited(job, f"'{obj.name}': {job.message} (job folder {job.job_dir})")


class _PromptFields:
    """The dialog's fields, shared by a letter's and a title's Animate from Prompt."""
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

    def dialog(self, context, record):
        """The fields from the letter's last run (`record`), or the preferences' steps and seed."""
        prefs = MKT_Preferences.get_instance(context)
        self.caption, self.frozen_shape = record.caption, record.frozen_shape
        self.steps, self.seed = (record.steps, record.seed) if record.job_dir else (prefs.steps, prefs.seed)
        self.frames = record.frames or protocol.DEFAULT_SETTINGS["frames"]
        return context.window_manager.invoke_props_dialog(self, width=420)

    def new_job(self, prefs, obj, seed_offset: int = 0) -> dict:
        """The job for `obj` from the fields (steps and seed not given: the preferences'), its seed
        `seed_offset` past the field's."""
        for name in ("steps", "seed"):
            if not self.properties.is_property_set(name):
                setattr(self, name, getattr(prefs, name))
        settings = prompt_io.job_settings(
            obj.modal_letter, steps=self.steps, seed=self.seed + seed_offset, frames=self.frames,
            frozen_shape=self.frozen_shape, model=bpy.path.abspath(prefs.prior_model()), device=prefs.device,
            allow_download=bpy.app.online_access, prior=prefs.prior)
        return prompt_io.job_for(obj, self.caption, settings)


class MKT_OT_animate_from_prompt(_PromptFields, _JobOperator, bpy.types.Operator):
    """Learn the drive (and a sculpted base shape) from a caption with the video model, in a separate
    process: Blender stays usable, previews arrive in the panel"""
    bl_idname = "mkt.animate_from_prompt"
    bl_label = "Animate from Prompt"
    bl_options = {'REGISTER'}  # starting writes nothing to the scene; the result comes with its own undo step

    def invoke(self, context, event):
        return self.dialog(context, modal_object(context).modal_letter.prompt)

    def apply(self, context, obj):
        prefs = MKT_Preferences.get_instance(context)

        def new_job(obj, python):
            job = self.new_job(prefs, obj)
            folder = prompt_io.new_job_dir(user_dir() / "jobs", obj.name)
            protocol.write_job(folder, job)
            return tasks.PromptJob(obj, folder, python, self.steps, ray_address=prefs.ray_address.strip())

        return self.submit(context, obj, new_job)


class MKT_OT_resume_prompt(_JobOperator, bpy.types.Operator):
    """Continue the cancelled or stopped job from its last checkpoint"""
    bl_idname = "mkt.resume_prompt"
    bl_label = "Resume"
    bl_options = {'REGISTER'}
    checks = (IDLE, ON_ITS_OWN, RESUMABLE)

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


def _title_job(context):
    return tasks.title_job_of(title_of(context.active_object))


class _TitleJobOperator(_Waits, TitleOperator):
    """Shared by a title's start and resume: the title checked (`title_problem`), and none of its
    glyphs running a job of its own, before anything is submitted."""
    bl_options = {'REGISTER'}  # starting writes nothing to the scene; the results come with one undo step

    @classmethod
    def poll(cls, context):
        if not super().poll(context):
            return False
        job = _title_job(context)
        if job is not None and job.live:
            cls.poll_message_set(f"'{job.name}' has a job running: Cancel it first")
            return False
        return True

    def apply(self, context, title, glyphs):
        busy = next((obj for obj in glyphs if _live(obj)), None)
        if busy is not None:
            self.report({'ERROR'}, f"'{busy.name}' has a job running: Cancel it first")
            return {'CANCELLED'}
        prefs = MKT_Preferences.get_instance(context)
        try:
            job = self.title_job(prefs, title, glyphs, backend_python(prefs), prefs.ray_address.strip())
            tasks.submit_title(job)
        except (BackendError, prompt_io.PromptError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        where = "in one backend process" if job.jobs[0].in_title_process else "a Ray task each"
        return self.waited(job, f"'{title.name}': {len(glyphs)} glyph jobs, one after another, {where}; "
                                f"{job.progress_text}")


class MKT_OT_animate_title_from_prompt(_PromptFields, _TitleJobOperator, bpy.types.Operator):
    """Learn every glyph's drive (and sculpted shape) from one caption: one job per glyph, each on a
    canvas of its own, in one backend process that loads the model once; the results are applied
    together, in one undo step, when the last glyph is done"""
    bl_idname = "mkt.animate_title_from_prompt"
    bl_label = "Animate Title from Prompt"

    def invoke(self, context, event):
        glyphs = glyphs_of(title_of(context.active_object))
        if not glyphs:
            return self.execute(context)  # which says what is wrong
        return self.dialog(context, glyphs[0].modal_letter.prompt)

    def title_job(self, prefs, title, glyphs, python, ray_address):
        # Glyph i's seed is the field's + i: the same noise on every glyph would move two equal
        # glyphs (a repeated letter shares its modes) in lockstep, and others in near-identical ways.
        jobs = [self.new_job(prefs, obj, seed_offset=i) for i, obj in enumerate(glyphs)]  # every check first
        folder = prompt_io.new_job_dir(user_dir() / "jobs", title.name)
        glyph_jobs = []
        for obj, job in zip(glyphs, jobs):
            glyph_dir = prompt_io.new_job_dir(folder, obj.name)
            protocol.write_job(glyph_dir, job)
            glyph_jobs.append(tasks.PromptJob(obj, glyph_dir, python, self.steps, ray_address=ray_address,
                                              title_uid=title.session_uid))
        return tasks.TitleJob(title, glyph_jobs, [obj.modal_letter.letter for obj in glyphs])


class MKT_OT_resume_title_prompt(_TitleJobOperator, bpy.types.Operator):
    """Continue the title's cancelled or failed run: the glyphs done keep their results, the stopped one
    resumes from its checkpoint, the rest start"""
    bl_idname = "mkt.resume_title_prompt"
    bl_label = "Resume Title"

    @classmethod
    def poll(cls, context):
        if not super().poll(context):
            return False
        job = _title_job(context)
        if job is None or not job.resumable:
            cls.poll_message_set("Nothing to resume: the title has no cancelled or failed Animate from Prompt run")
            return False
        return True

    def title_job(self, prefs, title, glyphs, python, ray_address):
        stopped = tasks.title_job_of(title)
        if [obj.session_uid for obj in glyphs] != [job.uid for job in stopped.jobs]:
            raise prompt_io.PromptError(f"'{title.name}''s glyphs changed since its run (recomputed?): run Animate "
                                        "Title from Prompt again")
        return stopped.resumed(python, ray_address)


class MKT_OT_cancel_title_prompt(bpy.types.Operator):
    """Stop the title's run at the running glyph's next step: the scene stays as it was, no glyph
    changed; Resume Title continues"""
    bl_idname = "mkt.cancel_title_prompt"
    bl_label = "Cancel"
    bl_options = {'REGISTER'}

    @classmethod
    def poll(cls, context):
        title = title_of(context.active_object)
        job = tasks.title_job_of(title) if title is not None else None
        if job is None or not job.live:
            cls.poll_message_set("No Animate from Prompt run of a title is going on here")
            return False
        return True

    def execute(self, context):  # writes nothing to the scene: no check, so a damaged title can still stop
        job = _title_job(context)
        job.cancel()
        self.report({'INFO'}, f"'{job.name}': {job.message}")
        return {'FINISHED'}


classes = (
    MKT_OT_animate_from_prompt,
    MKT_OT_resume_prompt,
    MKT_OT_cancel_prompt,
    MKT_OT_apply_prompt_result,
    MKT_OT_animate_title_from_prompt,
    MKT_OT_resume_title_prompt,
    MKT_OT_cancel_title_prompt,
)
