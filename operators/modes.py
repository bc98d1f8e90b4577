"""Compute Modes on a text object (a title's in steps, a glyph at a time, that the extension's timer
runs, its glyphs solved side by side in warm solver processes it owns); reset the sliders."""
import time
import traceback

import bpy

from ..modal_core.errors import ModalCoreError
from ..modal_core.geometry.subdivide import resolution_after
from ..modal_core.title import ModeCache
from ..modal_core.title.solver_pool import SolverLost, SolverPool
from ..modal_core.title.solving import solve_glyph
from . import animation, live_text, tasks
from .curve_operator import ModalCurveOperator
from .letter import (LetterError, is_modal_curve, made_from, make_modal_letter, remove_made, remove_made_from,
                     remove_modal_object, text_glyphs, uneditable)
from .title import making_title, remove_title, rename_title


def source_text(obj):
    """The text object Compute Modes reads: the active text, or the one a modal curve or title came from."""
    if obj.modal_title.is_title:
        return obj.modal_title.source
    return obj.modal_letter.source if is_modal_curve(obj) else obj


def resolution_settings(text) -> dict:
    """The text's curve resolutions that are set (0: the preview's)."""
    return {setting: getattr(text.data, setting) for setting in ("resolution_u", "render_resolution_u")
            if getattr(text.data, setting)}


def _solved(source, text_settings: dict, solved=None):
    """The glyph's curve with its stroke rates measured, whether it was solved now (or came from
    the shape cache), the curve settings it takes, and the warnings on the way. `solved`: the
    `SolvedGlyph` a solver process gave; else the shape cache's, or it is solved here."""
    if solved is None:
        known = live_text.MODE_CACHE.find(source.outline, source.letter)
        if known is not None:
            return known, False, _resolutions(source, known, text_settings), []
        solved = solve_glyph(source)
    live_text.MODE_CACHE.put(source.outline, source.letter, solved.curve)
    return solved.curve, True, _resolutions(source, solved.curve, text_settings), solved.warnings


def _resolutions(source, curve, text_settings: dict) -> dict:
    # Fewer samples per (shorter, subdivided) segment keep the drawing as fine as the text's and a
    # frame change cheap.
    return {setting: resolution_after(source.outline, curve.outline, value) for setting, value in text_settings.items()}


def solvers() -> SolverPool:
    """The warm solver processes (started by the first title's Compute Modes)."""
    global _SOLVERS
    if _SOLVERS is None:
        _SOLVERS = SolverPool()
    return _SOLVERS


_SOLVERS: SolverPool | None = None


def unregister():
    """The solver processes end with the extension (a glyph they hold is answered first)."""
    global _SOLVERS
    if _SOLVERS is not None:
        _SOLVERS.close()
        _SOLVERS = None


def _show(context, text, active, made) -> None:
    """The letters now move as curves; the text stays as it was, out of sight, to recompute from."""
    text.hide_set(True)
    text.hide_render = True
    for selected in list(context.view_layer.objects.selected):  # the view layer's: a timer's context too
        selected.select_set(False)
    for obj in (active, *made):
        obj.select_set(True)
    context.view_layer.objects.active = active


class TitleCompute:
    """Compute Modes on a title in steps, one glyph each: solve every glyph (or take it from the
    shape cache), make each, and where the earlier title played a drive, play it on each again.
    The solver processes (`solvers`) take every glyph at once and solve them side by side while the
    interface goes on; a step takes the next glyph's answer in reading order, and a tick only the
    answers already there. Where no solver process can start, the glyphs are solved here, a step
    each. The scene changes only once every glyph is solved; the new title is made beside the
    earlier one, under a name of its own, and takes the earlier one's place and name in its last
    step. A cancel or a failure removes what was made and leaves the earlier title as it was. The
    extension's timer runs a few steps per tick (`tasks.tick`); background mode, which has no
    timers, runs them all at once (`run`)."""
    label = "Compute Modes"

    def __init__(self, text, glyphs):
        self.uid, self.name = text.session_uid, text.name
        self.glyphs = glyphs
        self.text_settings = resolution_settings(text)
        # a solve and a make per glyph, where the earlier title played a drive its replay, and last
        # putting the title in place
        self.steps_done, self.steps = 0, (3 if live_text.plays(text) else 2) * len(glyphs) + 1
        self.solved, self.warnings = 0, []
        self.status, self.message = tasks.RUNNING, ""
        self.undo_pending = False  # done in the timer: its undo step, pushed in a tick of its own
        self.started = time.perf_counter()
        self._answers = self._ask()
        self._steps = self._run()

    def _ask(self) -> list:
        """Per glyph, the Future of a solver process's answer; None where the shape cache has it or
        an earlier glyph of this title has the same shape (the L of HELLO, the second time)."""
        pool, asked, answers = solvers(), ModeCache(), []
        for position, (_, source) in enumerate(self.glyphs):
            if any(cache.get(source.outline, source.letter) is not None for cache in (live_text.MODE_CACHE, asked)):
                answers.append(None)
            else:
                asked.put(source.outline, source.letter, position)
                answers.append(pool.submit(source))
        return answers

    def _answer(self, position: int):
        """The glyph's `SolvedGlyph` from its solver process (waiting for it), None to look in the shape
        cache or solve here; solved here too, with a warning, when no solver process could start."""
        answer = self._answers[position]
        if answer is None:
            return None
        try:
            return answer.result()
        except SolverLost:
            problem = solvers().unavailable
            if problem is None:
                raise
            warning = f"{problem}: solved in Blender instead"
            if warning not in self.warnings:
                self.warnings.append(warning)
            return None

    def _ready(self) -> bool:
        """Whether the next step can run without waiting for a solver process."""
        if self.steps_done >= len(self.glyphs):
            return True
        answer = self._answers[self.steps_done]
        return answer is None or answer.done()

    def _forget(self) -> None:
        """The glyphs still waiting for a solver process are not wanted any more."""
        for answer in self._answers:
            if answer is not None:
                answer.cancel()

    @property
    def live(self) -> bool:
        return self.status in tasks.LIVE

    @property
    def fraction(self) -> float:
        return self.steps_done / self.steps

    @property
    def progress_text(self) -> str:
        if not self.live:
            return self.message
        if self.steps_done >= self.steps - 1:
            return "Putting the title in place"
        n = len(self.glyphs)
        phase, i = divmod(self.steps_done, n)
        doing = ("Solving glyph", "Making glyph", "Playing the drive on glyph")[min(phase, 2)]
        return f"{doing} {i + 1} of {n} ('{self.glyphs[i][0].letter}')"

    def _text(self):
        text = tasks.find_object(self.uid)
        if text is None:
            raise LetterError(f"'{self.name}' is gone (deleted, or its file closed): nothing was made")
        return text

    def _run(self):
        curves, resolutions = [], []
        for position, (_, source) in enumerate(self.glyphs):
            curve, solved, curve_settings, caught = _solved(source, self.text_settings, self._answer(position))
            curves.append(curve)
            resolutions.append(curve_settings)
            self.warnings += caught
            self.solved += solved
            yield from self._counted()
        context, text = bpy.context, self._text()
        earlier = made_from(text)  # stays until the new title is whole
        carried = live_text.carry_from(text)
        making = making_title(context, text, self.glyphs, curves, resolutions, f"{text.name} Modes (computing)")
        made, notes = [], []
        try:
            for obj in making:
                made.append(obj)
                yield from self._counted()
        finally:
            making.close()  # a cancel or a failure at a yield: what it made goes
        active = made[0].modal_letter.title
        try:
            for _ in live_text.carry_onto(carried, active, made, notes) if carried is not None else ():
                yield from self._counted()
        except BaseException:  # a cancel or a failure while the drive plays again: the new title goes
            remove_title(active.modal_title.collection)
            raise
        rename_title(active, made, remove_made(earlier) or f"{text.name} Modes")
        _show(context, text, active, made)
        active[live_text.NOTES] = notes
        self.warnings += [f"Not carried over: {note}" for note in notes]
        self.steps_done += 1
        self.status = tasks.DONE
        self.message = (f"'{active.name}': {len(made)} glyphs, {sum(c.basis.n_modes for c in curves)} modes "
                        f"({''.join(cluster.letter for cluster, _ in self.glyphs)}), {self.solved} solved, "
                        f"{len(made) - self.solved} as before in {time.perf_counter() - self.started:.2f} s")

    def _counted(self):
        """A step done: the run pauses here."""
        self.steps_done += 1
        yield

    def step(self) -> None:
        """One glyph solved, made or played on again, or (the last step) the title put in place;
        raises what the step raised, after the rollback."""
        try:
            next(self._steps)
        except StopIteration:
            pass
        except (LetterError, ModalCoreError) as exc:
            self._forget()
            self.status, self.message = tasks.FAILED, f"{exc}; nothing was made"
            raise
        except BaseException as exc:
            self._forget()
            self.status, self.message = tasks.FAILED, f"Internal error ({type(exc).__name__}: {exc}); nothing was made"
            raise

    def update(self, budget_s: float = 0.05) -> bool:
        """Steps while they fit in `budget_s` (the next is taken to last as long as the one before), as
        a tick of the timer runs them, each only once its glyph's answer is there (a tick never waits
        for a solver process); a failure ends the run with its message (and prints it) rather than
        the timer. True: something changed."""
        start, stepped, last = time.perf_counter(), False, 0.0
        while self.live and self._ready():
            if stepped and (time.perf_counter() - start + last > budget_s or self.steps_done == self.steps - 1):
                break  # the next step, as long as the last one, would run past the budget; the swap goes alone
            began, stepped = time.perf_counter(), True
            try:
                self.step()
            except (LetterError, ModalCoreError):
                print(f"Compute Modes, '{self.name}': {self.message}")
            except Exception:
                traceback.print_exc()
            last = time.perf_counter() - began
        if self.status == tasks.DONE:
            self.undo_pending = True
            if self.warnings:  # no operator is left to report them: the panel shows them under the button
                self.message += ". " + "; ".join(self.warnings)
                print(f"Compute Modes, '{self.name}': {self.message}")
        return stepped

    def push_undo(self) -> None:
        """The finished title's undo step (Undo Push evaluates every new glyph: a tick of its own)."""
        self.undo_pending = False
        tasks.push_undo("Compute Modes")

    def run(self) -> None:
        """Every step at once, raising what a step raises."""
        while self.live:
            self.step()

    def cancel(self) -> None:
        done = self.steps_done
        self._forget()
        self._steps.close()  # the glyphs made so far go (`making_title`)
        self.status = tasks.CANCELLED
        self.message = f"Cancelled after {done} of {self.steps} steps; the scene is as it was"


def title_compute(text, glyphs) -> TitleCompute:
    """A title's Compute Modes, ready to step (its running one, if any, cancelled: it read an older text)."""
    running = tasks.COMPUTES.get(text.session_uid)
    if running is not None and running.live:
        running.cancel()
    return TitleCompute(text, glyphs)


class MKT_OT_compute_modes(bpy.types.Operator):
    """Compute the vibration modes of the letter, or of every glyph of a word or lines (a title, in
    steps with a progress bar, Cancel to stop): a curve object per glyph with one shape key per mode"""
    bl_idname = "mkt.compute_modes"
    bl_label = "Compute Modes"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None:
            cls.poll_message_set("No active object: select a text object holding a letter or a title")
            return False
        text = source_text(obj)
        if text is None:
            cls.poll_message_set(f"'{obj.name}' has lost the text object it was computed from")
            return False
        if text.type != 'FONT':
            cls.poll_message_set(f"'{obj.name}' is a {obj.type.lower()} object; Compute Modes works on a text "
                                 "object holding a letter or a title (Add > Text)")
            return False
        reason = uneditable(text)
        if reason:
            cls.poll_message_set(reason)
            return False
        return True

    def execute(self, context):
        start = time.perf_counter()
        text = source_text(context.active_object)
        try:
            glyphs = text_glyphs(text, context.evaluated_depsgraph_get())
            if len(glyphs) == 1:
                cluster, source = glyphs[0]
                curve, _, curve_settings, caught = _solved(source, resolution_settings(text))
        except (LetterError, ModalCoreError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        for warning in caught if len(glyphs) == 1 else ():
            self.report({'WARNING'}, warning)
        if len(glyphs) > 1:
            return self._title(title_compute(text, glyphs))

        name = remove_made_from(text) or f"{text.name} Modes"
        objects, data = set(bpy.data.objects), set(bpy.data.curves)
        try:
            active = make_modal_letter(context, text, cluster.letter, curve, curve_settings, name,
                                       text.users_collection)
        except BaseException:  # nothing half-made stays in the scene
            for obj in set(bpy.data.objects) - objects:
                remove_modal_object(obj)
            for made in set(bpy.data.curves) - data:
                bpy.data.curves.remove(made)
            raise
        _show(context, text, active, [active])
        basis = curve.basis
        self.report({'INFO'}, f"{cluster.letter}: {basis.n_modes} modes over {basis.partition.n_parts} parts "
                              f"({', '.join(basis.partition.names)}) on '{active.name}' in "
                              f"{time.perf_counter() - start:.2f} s")
        return {'FINISHED'}

    def _title(self, job: TitleCompute):
        if not bpy.app.background:  # the timer runs it; the panel and the status bar show how far
            tasks.submit_compute(job)
            self.report({'INFO'}, f"'{job.name}': computing {len(job.glyphs)} glyphs (Cancel in the panel)")
            return {'FINISHED'}
        tasks.COMPUTES[job.uid] = job  # no timer: run here, and kept to say how it went
        try:
            job.run()
        except (LetterError, ModalCoreError):
            self.report({'ERROR'}, job.message)
            return {'CANCELLED'}
        for warning in job.warnings:
            self.report({'WARNING'}, warning)
        self.report({'INFO'}, job.message)
        return {'FINISHED'}


class MKT_OT_cancel_compute(bpy.types.Operator):
    """Stop the title's Compute Modes: what it made so far goes, the earlier title stays as it was"""
    bl_idname = "mkt.cancel_compute"
    bl_label = "Cancel"
    bl_options = {'REGISTER'}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        text = source_text(obj) if obj is not None else None
        job = tasks.COMPUTES.get(text.session_uid) if text is not None else None
        if job is None or not job.live:
            cls.poll_message_set("No Compute Modes of a title is going on here")
            return False
        return True

    def execute(self, context):
        job = tasks.COMPUTES[source_text(context.active_object).session_uid]
        job.cancel()
        self.report({'INFO'}, f"'{job.name}': {job.message}")
        return {'FINISHED'}


class MKT_OT_reset_modes(ModalCurveOperator, bpy.types.Operator):
    """Set every mode's slider back to 0 (the letter at rest)"""
    bl_idname = "mkt.reset_modes"
    bl_label = "Reset"
    checks = ((lambda obj: not (animation.is_driven(obj) or animation.is_baked(obj)),
               "The drive moves the sliders: Remove Drive first"),)

    def apply(self, context, obj):
        animation.clear(obj)
        return {'FINISHED'}


classes = (
    MKT_OT_compute_modes,
    MKT_OT_cancel_compute,
    MKT_OT_reset_modes,
)
