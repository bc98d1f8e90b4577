"""The extension's background work — Animate from Prompt jobs, a title's Compute Modes and Set Up
Backend — and the one timer that drains it.

Running handles cannot live in a .blend, so they sit in module-level singletons: `RUNS`, the
backend processes not yet ended (each a `BackendRun` of one job, or of a title's glyphs), `JOBS`, the
latest job of each object (keyed by its `session_uid`, which survives renames and undo), `TITLES`,
the latest run of each title (one job per glyph, in `JOBS` too), `COMPUTES`, the latest Compute Modes
of each title's text (`modes.TitleCompute`: steps on this thread, a few per tick within
`STEP_BUDGET`), and `SETUP`. One backend process runs at a time (one video model fills a GPU);
the jobs waiting start after it, first come first served.

A timer tick only moves events from the reader threads into these objects, shows a new preview
and, at the end, writes the result onto the object. Files are read and checked on the reader
thread, so a tick stays short and Blender stays responsive. Timers do not run in background mode
(`blender -b`), so `wait` runs the same ticks in a loop until the job ends.
"""
from __future__ import annotations

import math
import re
import signal
import time
import traceback
from pathlib import Path

import bpy
import bpy.utils.previews
import numpy as np

from ..sds_backend import protocol
from . import prompt_io
from .backend import EXIT, LINE, BackendError, ChildProcess, backend_command, log_tail
from .title import TITLE_DRIVE, drive_fingerprint, glyphs_of, title_problem

TICK = 0.1  # s between drains: progress looks live, and an idle tick costs well under a millisecond
STEP_BUDGET = 0.05  # s of a tick's Compute Modes steps: the interface answers between them
COMPUTE_TICK = 0.02  # s between ticks while a title's Compute Modes runs: events are handled in between
LOG_FILE = "backend.log"  # the backend's stderr, in its job folder
QUEUED, STARTING, RUNNING, CANCELLING, DONE, FAILED, CANCELLED = (
    "queued", "starting", "running", "cancelling", "done", "failed", "cancelled")
LIVE = (QUEUED, STARTING, RUNNING, CANCELLING)
UI_AREAS = ('VIEW_3D', 'STATUSBAR', 'PREFERENCES')

RUNS: list["BackendRun"] = []
JOBS: dict[int, "PromptJob"] = {}
TITLES: dict[int, "TitleJob"] = {}
COMPUTES: dict[int, "modes.TitleCompute"] = {}
SETUP: "SetupTask | None" = None
_previews = None  # the latest preview strip of each job, as an icon the panel can show


def duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds} s" if seconds < 60 else f"{seconds // 60} min {seconds % 60:02d} s"


def find_object(uid: int):
    return next((obj for obj in bpy.data.objects if obj.session_uid == uid), None)


def job_of(obj) -> "PromptJob | None":
    return JOBS.get(obj.session_uid)


def title_job_of(title) -> "TitleJob | None":
    return TITLES.get(title.session_uid)


def strip_to_grid(strip: np.ndarray) -> np.ndarray:
    """The backend's preview strip (h, F·h, 4: square frames side by side) as a near-square grid,
    first frame top left; rows are stored bottom-up, as Blender stores images."""
    h = strip.shape[0]
    n = strip.shape[1] // h
    columns = math.ceil(math.sqrt(n))
    rows = math.ceil(n / columns)
    tiles = np.ones((rows * columns, h, h, strip.shape[2]), np.float32)
    tiles[:n] = strip[:, :n * h].reshape(h, n, h, -1).transpose(1, 0, 2, 3)
    grid = tiles.reshape(rows, columns, h, h, -1)[::-1]  # the top row last in memory
    return grid.transpose(0, 2, 1, 3, 4).reshape(rows * h, columns * h, -1)


def crash_message(python, code: int, tail: list[str], step: int, checkpoint: int | None, log: Path) -> str:
    """What to tell the designer when the backend ends without a result or an error of its own."""
    missing = next((m for m in map(re.compile(r"No module named '([^']+)'").search, reversed(tail)) if m), None)
    if missing:
        return (f"The backend Python {python} cannot import {missing.group(1).split('.')[0]} (it needs torch, "
                "diffusers and the rest of requirements-backend.txt): press Set Up Backend in this extension's "
                "Preferences, or install requirements-backend.txt into that Python")
    how = f"was killed ({signal.Signals(-code).name})" if code < 0 else f"stopped (exit code {code})"
    last = f": {tail[-1].strip()}" if tail else ""
    again = f"; Resume continues from its checkpoint at step {checkpoint}" if checkpoint else "; nothing to resume"
    return f"The backend {how} at step {step}{last}{again}. Its log: {log}"


def push_undo(message: str) -> None:
    """A timer is no operator: give its change an undo step of its own. Undo Push wants a window's
    context, which a timer lacks; background mode has no window and no undo to speak of."""
    windows = bpy.context.window_manager.windows
    if windows:
        with bpy.context.temp_override(window=windows[0]):
            bpy.ops.ed.undo_push(message=message)


class PromptJob:
    """One Animate from Prompt run of one object: its progress and outcome, read from the events of
    the backend process that runs it (a `BackendRun`: its own, or its title's)."""
    label = "Animate from Prompt"

    def __init__(self, obj, job_dir: Path, python: Path, steps: int, resume: bool = False, ray_address: str = "",
                 title_uid: int | None = None):
        self.uid, self.name = obj.session_uid, obj.name
        self.job_dir, self.python, self.resume = Path(job_dir), python, resume
        self.ray_address = ray_address  # a Ray cluster to run on (sds_backend.batch.remote); empty: here
        self.title_uid = title_uid  # a title's glyph: its result waits for the others (`TitleJob`)
        self.result = None  # such a glyph's (job, result), once done
        self.status, self.message = QUEUED, "Waiting for the running job to finish"
        self.step, self.steps, self.eta_s = 0, steps, None
        self.started_at = self.load_s = None  # when its process began it; how long until its first event
        self.checkpoint_step = self.cancelled_step = self.error = None
        self.preview = None  # an ImagePreview: the latest frames as a grid
        self.run: BackendRun | None = None  # the process it is one of the jobs of, once that has started
        self.process: ChildProcess | None = None  # that process, once it runs this job

    @property
    def live(self) -> bool:
        return self.status in LIVE

    @property
    def resumable(self) -> bool:
        return self.status in (FAILED, CANCELLED) and (self.job_dir / protocol.CHECKPOINT_FILE).is_file()

    @property
    def in_title_process(self) -> bool:
        """A title's glyph run here: in one backend process with the title's other glyphs (`run-title`,
        the model loaded once). On a Ray cluster each glyph is a task, a process, of its own."""
        return self.title_uid is not None and not self.ray_address

    @property
    def log(self) -> Path:
        """The backend's stderr: its process's (a title's glyphs share one, in the title's folder)."""
        return self.run.log if self.run is not None else self.job_dir / LOG_FILE

    @property
    def fraction(self) -> float:
        return self.step / self.steps if self.steps else 0.0

    @property
    def progress_text(self) -> str:
        if self.status != RUNNING:
            return self.message
        eta = f", {duration(self.eta_s)} left" if self.eta_s is not None else ""
        return f"Step {self.step}/{self.steps}{eta}"

    def begin(self, process: ChildProcess, message: str) -> None:
        """Its process works on it from now on (`BackendRun`)."""
        self.process, self.status, self.message = process, STARTING, message
        self.started_at = time.monotonic()

    def cancel(self) -> None:
        if self.run is None:
            self.status, self.message = CANCELLED, "Cancelled before it started"
        else:  # the job its process runs now stops at its next step, and the process's later jobs never start
            self.run.cancel()

    def _on_event(self, event: dict) -> str | None:
        kind = event["event"]
        if kind == "started":
            self.step, self.steps = event["step"], event["steps"]
            self.load_s = time.monotonic() - self.started_at
            if event["resumed"]:  # it continues from the checkpoint at that step
                self.checkpoint_step = event["step"]
            if self.status == STARTING:
                self.status, self.message = RUNNING, f"Running on {event['device']}"
        elif kind == "step":
            self.step, self.steps, self.eta_s = event["step"], event["steps"], event["eta_s"]
        elif kind == "checkpoint":
            self.checkpoint_step = event["step"]
        elif kind == "cancelled":
            self.cancelled_step = event["step"]
        elif kind == "error":
            self.error = event["message"]
        elif kind == "preview":
            return event["path"]
        return None

    def _end(self, code: int, concluded) -> None:
        """At its `done` event (`concluded`: its checked result, or why it is not usable) or at its
        process's exit (the exit code; `concluded`: the log's tail)."""
        if isinstance(concluded, tuple):
            self._apply(*concluded)
        elif self.cancelled_step is not None or self.status == CANCELLING:
            at = f" at step {self.cancelled_step}; Resume continues from there" if self.cancelled_step is not None \
                else " before its first step"
            self.status, self.message = CANCELLED, f"Cancelled{at}"
        elif self.error is not None:
            self.status, self.message = FAILED, self.error
        elif isinstance(concluded, str):
            self.status, self.message = FAILED, concluded
        else:
            self.status = FAILED
            self.message = crash_message(self.python, code, concluded, self.step, self.checkpoint_step, self.log)
        if self.status == FAILED:
            print(f"Animate from Prompt, '{self.name}': {self.message}")

    def _apply(self, job: dict, result: dict) -> None:
        if self.title_uid is not None:  # written with the title's other glyphs, by its TitleJob
            self.result = (job, result)
            self.status, self.message = DONE, f"Done: {result['steps_done']} steps, waiting for the other glyphs"
            return
        obj = find_object(self.uid)
        if obj is None:
            self.status = FAILED
            self.message = f"'{self.name}' is gone (deleted, or its file closed); the result stays in {self.job_dir}"
            return
        try:
            prompt_io.apply_result(obj, self.job_dir, job, result)
        except prompt_io.PromptError as exc:
            self.status, self.message = FAILED, str(exc)
            return
        self.status, self.message = DONE, f"Done: '{job['caption']}', {result['steps_done']} steps"
        push_undo("Animate from Prompt")

    def _show_preview(self, path: str) -> None:
        try:
            image = bpy.data.images.load(path, check_existing=False)
        except RuntimeError:  # replaced or removed meanwhile: keep showing the previous one
            return
        width, height = image.size
        pixels = np.empty(width * height * 4, np.float32)
        image.pixels.foreach_get(pixels)
        bpy.data.images.remove(image)
        if pixels.size == 0:  # not a readable image
            return
        grid = strip_to_grid(pixels.reshape(height, width, 4))
        key = str(self.uid)
        preview = _previews.get(key) or _previews.new(key)
        preview.image_size = grid.shape[1], grid.shape[0]
        preview.image_pixels_float.foreach_set(grid.ravel())
        self.preview = preview


class BackendRun:
    """One backend process and the jobs it runs, one after another, each event routed to its job: a
    job alone (`run`, `resume`, or `remote` on a Ray cluster: its events untagged), or a title's glyphs
    here (`run-title`: the model loaded once, each event tagged with its glyph's folder). A job ends at
    its `done` event (the next one then begins) or, cancelled or failed, at the process's exit, which
    leaves the jobs after it unstarted."""

    def __init__(self, jobs: list[PromptJob]):
        """Start the process; raises BackendError when the interpreter cannot be started."""
        first = jobs[0]
        if first.in_title_process:
            self.log = first.job_dir.parent / LOG_FILE  # the title's folder, above its glyphs'
            command = backend_command(first.python, "run-title", *(job.job_dir for job in jobs))
        else:
            self.log = first.job_dir / LOG_FILE
            run = ("resume" if first.resume else "run", first.job_dir)
            # `remote` prints the runner's events and exits as it does: this class reads both alike
            command = backend_command(first.python, "remote", "--ray", first.ray_address, *run) \
                if first.ray_address else backend_command(first.python, *run)
        self.jobs, self.live, self.cancelling = jobs, True, False
        self.folders = {str(job.job_dir): job for job in jobs}  # the tags of a title's events
        self.process = ChildProcess(command, self.log, conclude=lambda code: log_tail(self.log) if code else [],
                                    read_line=self._read_line)
        for job in jobs:
            job.run = self
        first.begin(self.process, "Starting the backend and loading the model")

    def _job_of(self, event: dict) -> PromptJob | None:
        tag = event.get("job")
        return self.folders.get(tag) if tag is not None else self.jobs[0] if len(self.jobs) == 1 else None

    def _read_line(self, line: str) -> tuple:
        """On the reader thread: the line's event (None for a library's stray output) and, for a
        `done`, its job's checked result or why it is not usable."""
        event = protocol.parse_event(line)
        job = self._job_of(event) if event is not None else None
        if job is None or event["event"] != "done":
            return event, None
        try:
            return event, prompt_io.read_finished(job.job_dir)
        except prompt_io.PromptError as exc:
            return event, str(exc)
        except Exception as exc:  # the later lines and the exit must still arrive, or the jobs would look alive
            return event, f"reading the job folder failed: {type(exc).__name__}: {exc}"

    def current(self) -> PromptJob | None:
        """The job the process works on now; None before the first begins or after the last is done."""
        return next((job for job in self.jobs if job.status in (STARTING, RUNNING, CANCELLING)), None)

    def cancel(self) -> None:
        """Stop at the current job's next step (a checkpoint to resume from); the later jobs never start."""
        self.cancelling = True
        job = self.current()
        if job is None or job.status == CANCELLING:
            return
        if job.status == RUNNING:
            _cancel_file(job)
        else:
            self.process.stop()  # still loading the model: there is nothing to checkpoint yet
        job.status, job.message = CANCELLING, "Cancelling at the next step"

    def update(self) -> bool:
        """Take in what the reader thread has queued; True when anything changed."""
        items = self.process.drain()
        previews = {}
        for item in items:
            if item[0] == LINE:
                event, concluded = item[1]
                job = self._job_of(event) if event is not None else None
                if job is not None and job.live:
                    previews[job] = job._on_event(event) or previews.get(job)
                    self._follow(job, event["event"], concluded)
            elif item[0] == EXIT:
                self._exit(*item[1:])
        for job, preview in previews.items():
            if preview and job.live:
                job._show_preview(preview)
        return bool(items)

    def _follow(self, job: PromptJob, kind: str, concluded) -> None:
        if kind == "started" and self.cancelling:
            _cancel_file(job)  # it began after the cancel: the job before it had finished first
        elif kind == "done":
            job._end(0, concluded)
            following = next((j for j in self.jobs if j.status == QUEUED), None)
            if following is not None:  # what the process runs next: the model is already there
                following.begin(self.process, "Starting (the model is loaded)")
                if self.cancelling:
                    following.status, following.message = CANCELLING, "Cancelling at the next step"

    def _exit(self, code: int, tail: list[str]) -> None:
        self.live = False
        job = self.current()
        if job is not None:
            job._end(code, tail)
        for job in self.jobs:
            if job.status == QUEUED:  # the process ended before their turn (a cancel, or a job that failed)
                job.status, job.message = CANCELLED, "Cancelled before it started"

    def fail(self, message: str) -> None:
        """An error of ours while reading it: the process stops, its live jobs fail with `message`."""
        self.process.stop()
        self.live = False
        for job in self.jobs:
            if job.live:
                job.status, job.message = FAILED, message


def _cancel_file(job: PromptJob) -> None:
    # The protocol's cancel file works on every platform: a checkpoint, then exit, at the next step.
    protocol.open_fresh(job.job_dir / protocol.CANCEL_FILE).close()


class TitleJob:
    """Animate from Prompt on a title: one PromptJob per glyph (each on a full canvas, as the video
    model expects one letter), in reading order, seen as one progress bar. Here the glyphs run one
    after another in one backend process (`BackendRun`, `run-title`: the model loaded once); on a Ray
    cluster each is a task of its own, queued one after another. A glyph's result
    waits in its job and its folder; when the last glyph is done, every result is checked and then
    all are written, in one undo step. Until then the scene stays as it was, so a cancel or a
    failure leaves it so, and Resume reruns only the glyphs that have no result yet."""
    label = "Animate from Prompt"

    def __init__(self, title, jobs: list[PromptJob], letters: list[str]):
        self.uid, self.name = title.session_uid, title.name
        self.jobs, self.letters = jobs, letters  # in reading order
        self.status, self.message = RUNNING, ""
        self.step_s = None  # the latest seconds per step, for the estimate

    @property
    def live(self) -> bool:
        return self.status in LIVE

    @property
    def resumable(self) -> bool:
        return self.status in (FAILED, CANCELLED)

    def glyph(self, i: int) -> str:
        return f"Glyph {i + 1} of {len(self.jobs)} ('{self.letters[i]}')"

    @property
    def fraction(self) -> float:
        total = sum(job.steps for job in self.jobs)
        done = sum(job.steps if job.status == DONE else job.step for job in self.jobs)
        return done / total if total else 0.0

    def current(self) -> int | None:
        """The glyph whose job runs (or, none running, waits next); None when none is live."""
        live = [i for i, job in enumerate(self.jobs) if job.live]
        return next((i for i in live if self.jobs[i].status != QUEUED), live[0] if live else None)

    def eta_s(self, i: int) -> float | None:
        """The running glyph's estimate, plus each later glyph's steps at its pace and, where it starts
        a process of its own (on Ray), its model load."""
        job = self.jobs[i]
        if job.eta_s is None:
            return None
        if job.step < job.steps:
            self.step_s = job.eta_s / (job.steps - job.step)
        later = [j for j in self.jobs[i + 1:] if j.status != DONE]
        load_s = 0.0 if job.in_title_process else job.load_s or 0.0  # one process here: its model stays loaded
        return job.eta_s + sum((j.steps - j.step) * (self.step_s or 0.0) + load_s for j in later)

    @property
    def progress_text(self) -> str:
        i = self.current() if self.live else None
        if i is None:
            return self.message
        job = self.jobs[i]
        if self.status == CANCELLING or job.status != RUNNING:
            message = self.message if self.status == CANCELLING else job.message
            return f"{self.glyph(i)}: {message[0].lower()}{message[1:]}"
        eta = self.eta_s(i)
        return f"{self.glyph(i)}: step {job.step}/{job.steps}{f', {duration(eta)} left' if eta is not None else ''}"

    @property
    def preview(self):
        """The preview of the glyph running now, or of the latest that showed one."""
        i = self.current()
        shown = [job.preview for job in (self.jobs[:i + 1] if i is not None else self.jobs) if job.preview]
        return shown[-1] if shown else None

    def cancel(self) -> None:
        for job in reversed(self.jobs):  # the queued ones first: none of them may start meanwhile
            if job.status in (QUEUED, STARTING, RUNNING):
                job.cancel()
        self.status, self.message = CANCELLING, "Cancelling at the next step"

    def update(self) -> bool:
        """After the glyphs' updates: the title's end once none of its glyphs is live; True when it ended."""
        ended = [i for i, job in enumerate(self.jobs) if job.status in (FAILED, CANCELLED)]
        if ended:  # the title cannot finish this time: its other glyphs stop, or never start
            for job in self.jobs:
                if job.live and job.status != CANCELLING:
                    job.cancel()
        if not self.live or any(job.live for job in self.jobs):
            return False
        done = sum(job.status == DONE for job in self.jobs)
        failed = [i for i in ended if self.jobs[i].status == FAILED]
        if failed:
            i = failed[0]
            self.status = FAILED
            self.message = f"{self.glyph(i)} failed: {self.jobs[i].message}. Nothing was applied; Resume reruns " \
                           f"the {len(self.jobs) - done} glyphs without a result"
            print(f"Animate from Prompt, '{self.name}': {self.message}")
        elif ended:
            i = next((i for i in ended if self.jobs[i].cancelled_step is not None), ended[0])
            step = self.jobs[i].cancelled_step
            self.status = CANCELLED
            self.message = f"Cancelled at {self.glyph(i)[0].lower()}{self.glyph(i)[1:]}" \
                           f"{f', step {step}' if step is not None else ''}; nothing was applied. Resume keeps " \
                           f"the {done} done and continues from there"
        else:
            self._apply()
        return True

    def _apply(self) -> None:
        title = find_object(self.uid)
        glyphs = [find_object(job.uid) for job in self.jobs]
        kept = "; nothing was applied, the results stay in their job folders"
        if title is None or None in glyphs or glyphs_of(title) != glyphs:
            self.status = FAILED
            self.message = f"'{self.name}' lost or changed its glyphs meanwhile (deleted, recomputed, or its file " \
                           f"closed){kept}: run Animate from Prompt on the title again"
            return
        problem = title_problem(title)
        if problem:
            self.status, self.message = FAILED, problem + kept
            return
        writes = []
        for i, (obj, job) in enumerate(zip(glyphs, self.jobs)):
            try:
                writes.append(prompt_io.checked_result(obj, job.job_dir, *job.result))
            except prompt_io.PromptError as exc:
                self.status, self.message = FAILED, f"{self.glyph(i)}: {exc}{kept}"
                return
        for obj, write in zip(glyphs, writes):
            write()
            obj.modal_letter[TITLE_DRIVE] = drive_fingerprint(obj.modal_letter)  # the title's drive now
        job, result = self.jobs[0].result
        self.status = DONE
        self.message = f"Done: '{job['caption']}' on {len(glyphs)} glyphs, {result['steps_done']} steps each"
        push_undo("Animate Title from Prompt")

    def resumed(self, python: Path, ray_address: str) -> "TitleJob":
        """The title again: the glyphs with a result keep it; the others resume from their checkpoint,
        or start over where they have none (they never started, or failed before one)."""
        jobs = []
        for job in self.jobs:
            if job.status != DONE:
                resume = (job.job_dir / protocol.CHECKPOINT_FILE).is_file()
                again = PromptJob(find_object(job.uid), job.job_dir, python, job.steps, resume=resume,
                                  ray_address=ray_address, title_uid=self.uid)
                if resume:  # the progress bar continues where it stopped rather than dipping to the start
                    again.step = job.cancelled_step if job.cancelled_step is not None else job.checkpoint_step or 0
                job = again
            jobs.append(job)
        return TitleJob(find_object(self.uid), jobs, self.letters)


class SetupTask:
    """Commands run one after another (make the environment, then pip install into it)."""

    def __init__(self, commands: list[list[str]], log: Path, on_done):
        self.commands, self.log, self.on_done = list(commands), log, on_done
        self.live, self.message = True, ""
        self._next()

    def _next(self) -> None:
        argv = self.commands.pop(0)
        self.process = ChildProcess(argv, self.log)
        self.message = f"Running {Path(argv[0]).name} {' '.join(argv[2:4])}"

    def update(self) -> bool:
        items = self.process.drain()
        for item in items:
            if item[0] == LINE and item[1].strip():
                self.message = item[1].strip()[:120]
            elif item[0] == EXIT:
                code = item[1]
                if code != 0:
                    tail = log_tail(self.log)
                    self.live = False
                    self.message = f"Set Up Backend failed (exit code {code}){': ' + tail[-1] if tail else ''}; " \
                                   f"log: {self.log}"
                elif self.commands:
                    self._next()
                else:
                    self.live, self.message = False, "The backend is set up"
                    self.on_done()
        return bool(items)


# -- the queue and its timer -------------------------------------------------------------------
def _running() -> bool:
    return any(run.live for run in RUNS)


def _busy() -> bool:
    return any(work.live for work in (*RUNS, *JOBS.values(), *TITLES.values(), *COMPUTES.values())) or \
        (SETUP is not None and SETUP.live)


def _start(job: PromptJob, queued) -> None:
    """Start the backend process of `job`, with its title's glyphs waiting among `queued` (in reading
    order) where they share one; raises BackendError when it cannot start."""
    jobs = [j for j in queued if j.status == QUEUED and j.title_uid == job.title_uid] if job.in_title_process \
        else [job]
    RUNS.append(BackendRun(jobs))


def _start_next() -> None:
    job = next((job for job in JOBS.values() if job.status == QUEUED), None)
    if job is not None:
        try:
            _start(job, JOBS.values())
        except BackendError as exc:
            job.status, job.message = FAILED, str(exc)


def progress_bars() -> list:
    """What the status bar shows: one bar per live title's Compute Modes, per live title, per live job
    of a single letter."""
    return [*(work for work in COMPUTES.values() if work.live), *(title for title in TITLES.values() if title.live),
            *(job for job in JOBS.values() if job.live and job.title_uid is None)]


def redraw(area_types=UI_AREAS) -> None:
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type in area_types:
                area.tag_redraw()


def tick() -> float | None:
    """One drain of every backend process, title and the setup (the timer's callback)."""
    changed = False
    for run in list(RUNS):
        try:
            changed |= run.update()
        except Exception as exc:  # a timer that raises is unregistered, and every other job would stall
            traceback.print_exc()
            run.fail(f"Internal error ({type(exc).__name__}: {exc}); see the console")
            changed = True
    RUNS[:] = [run for run in RUNS if run.live]
    for title in list(TITLES.values()):  # after its glyphs' updates, before the queue moves on
        try:
            changed |= title.update()
        except Exception as exc:
            traceback.print_exc()
            title.cancel()  # its glyphs stop too: their results would wait for nothing
            title.status, title.message = FAILED, f"Internal error ({type(exc).__name__}: {exc}); see the console"
            changed = True
    if not _running() and any(job.status == QUEUED for job in JOBS.values()):
        _start_next()
        changed = True
    if SETUP is not None and SETUP.live:
        changed |= SETUP.update()
    for work in list(COMPUTES.values()):  # last: what is left of the tick's time after the drains
        if work.undo_pending:  # finished in the tick before
            work.push_undo()
        elif work.live:
            changed |= work.update(STEP_BUDGET)
    if changed:
        redraw()
    if any(work.live or work.undo_pending for work in COMPUTES.values()):
        return COMPUTE_TICK
    return TICK if _busy() else None


def _ensure_timer() -> None:
    # persistent: a job outlives loading another file (its result then waits in its job folder)
    if not bpy.app.timers.is_registered(tick):
        bpy.app.timers.register(tick, first_interval=TICK, persistent=True)


def submit(job: PromptJob) -> None:
    """Start now, or queue behind the running job; raises BackendError when it cannot start."""
    _submit([job])


def submit_title(title: TitleJob) -> None:
    """Queue every glyph without a result, in reading order (here in one process for them all);
    raises BackendError when they cannot start (then nothing is queued)."""
    _submit([job for job in title.jobs if job.status != DONE])
    TITLES[title.uid] = title
    _ensure_timer()  # glyphs all done already (an apply that failed): the next tick applies them


def _submit(jobs: list[PromptJob]) -> None:
    if jobs and not _running():
        _start(jobs[0], jobs)
    for job in jobs:
        JOBS.pop(job.uid, None)  # replaces the object's finished job, at the end of the queue
        JOBS[job.uid] = job
    _ensure_timer()


def submit_compute(work) -> None:
    """Run a title's Compute Modes (`modes.TitleCompute`) in the timer's ticks."""
    COMPUTES[work.uid] = work
    _ensure_timer()


def wait(job, report=print) -> None:
    """Block until the job ends, ticking as the timer would (background mode has no timers)."""
    shown = None
    while job.live or getattr(job, "undo_pending", False):
        tick()
        if job.progress_text != shown:
            shown = job.progress_text
            report(f"{job.label}, '{job.name}': {shown}")
        time.sleep(TICK)


def start_setup(commands: list[list[str]], log: Path, on_done) -> None:
    global SETUP
    SETUP = SetupTask(commands, log, on_done)
    _ensure_timer()


def register():
    global _previews
    _previews = bpy.utils.previews.new()


def stop_all() -> None:
    """Stop every process and forget every job, title, Compute Modes (cancelled) and the setup; the
    timer stops. A running job
    checkpoints on SIGTERM, so `python -m sds_backend resume FOLDER` can continue it."""
    global SETUP
    if bpy.app.timers.is_registered(tick):
        bpy.app.timers.unregister(tick)
    for run in RUNS:
        run.process.stop()
    for work in COMPUTES.values():
        if work.live:
            work.cancel()
    RUNS.clear()
    JOBS.clear()
    TITLES.clear()
    COMPUTES.clear()
    if SETUP is not None:
        SETUP.process.stop()
        SETUP = None


def unregister():
    """A disabled extension (or a quitting Blender) leaves no backend behind."""
    global _previews
    stop_all()
    bpy.utils.previews.remove(_previews)
    _previews = None
