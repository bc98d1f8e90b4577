"""Running a job: events on stdout (and in events.jsonl), previews, checkpoints, cancel, result.

Exit codes: 0 done, 1 failed during the run, 2 the job or its prior could not start,
3 cancelled (a checkpoint was written; `resume` continues), also when stdout's reader (Blender) is gone.
"""
from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import torch

from . import protocol
from .anchors import PERCEPTUAL_STANDIN
from .optimize import ModalOptimization
from .device import DeviceError, resolve_device
from .priors import PriorError, TargetPrior, build_diffusion_prior
from .protocol import ProtocolError
from .raster import composite

EXIT_DONE, EXIT_FAILED, EXIT_BAD_JOB, EXIT_CANCELLED = 0, 1, 2, 3
# A run also checkpoints when this long has passed since its last checkpoint, whatever
# `checkpoint_every` says: a SIGKILL (out of memory, a whole Ray cluster killed) cannot be caught,
# so this bounds what it loses. A checkpoint never changes the result, so runs stay reproducible.
CHECKPOINT_WITHIN_S = 30.0  # protocol.CHECKPOINT_S_ENV sets another


class EventLog:
    """Each event as one JSON line on stdout (flushed: the caller reads it live) and in events.jsonl."""

    def __init__(self, job_dir: Path, stream=sys.stdout, **tags):
        self.path = job_dir / protocol.EVENTS_FILE
        self.stream = stream
        self.tags = tags  # fields every event carries (a title's run: which glyph's job folder)
        self.to_file = True  # off in a folder that cannot be written: the error still reaches stdout
        self.reader_gone = False  # stdout's reader (Blender) has died: events go on in events.jsonl only

    def __call__(self, event: str, **fields) -> None:
        line = protocol.format_event(event, **fields, **self.tags)
        self._to_stream(line)
        if self.to_file and self.path.parent.is_dir():
            with protocol.open_for_append(self.path) as f:
                f.write(line + "\n")

    def last(self, event: str, **fields) -> None:
        """The run's final word, which a folder that takes no more (a full disk) must not turn into a
        traceback: it still reaches stdout."""
        with contextlib.suppress(OSError):  # the line went to stdout before events.jsonl refused it
            self(event, **fields)

    def _to_stream(self, line: str) -> None:
        if self.reader_gone:
            return
        try:
            self.stream.write(line + "\n")
            self.stream.flush()
        except OSError:  # EPIPE (EINVAL on Windows): nobody reads any more
            self.reader_gone = True
            # The unwritten line stays buffered and Python flushes stdout at exit: point the
            # descriptor at the null device so that flush succeeds instead of printing a BrokenPipeError.
            with contextlib.suppress(OSError, ValueError):
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, self.stream.fileno())
                os.close(null)


class ProgressBar:
    """A one-line bar on stderr, only when a person is watching a terminal."""

    def __init__(self, total: int):
        self.total, self.enabled = total, sys.stderr.isatty()

    def update(self, step: int, loss: float, eta: float):
        if self.enabled:
            filled = int(30 * step / self.total)
            sys.stderr.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {step}/{self.total} "
                             f"loss {loss:.4g} eta {eta:.0f}s ")
            sys.stderr.flush()

    def close(self):
        if self.enabled:
            sys.stderr.write("\n")


def target_frames(job: dict) -> torch.Tensor:
    """Frames rendered from the job's known drive on the source outline (the target prior)."""
    target = job["settings"]["prior"]["target"]
    probe = ModalOptimization(job, prior=None)
    probe.set_amplitudes(target["amplitudes"])
    with torch.no_grad():
        probe.phases.copy_(torch.tensor(target["phases"]))
        _, frames = probe.current_frames()
        return composite(probe.coverage(frames))


def build_prior(job: dict, device: torch.device, dtype: torch.dtype):
    """The job's prior: the target prior, or its diffusion family's (sds_backend.priors)."""
    if job["settings"]["prior"]["kind"] == "target":
        return TargetPrior(target_frames(job))
    return build_diffusion_prior(job["settings"], job["caption"], device, dtype)


# the settings a diffusion prior is built from: jobs equal in these (a title's glyphs) share one model
PRIOR_SETTINGS = ("prior", "guidance_scale", "timestep_range", "model_resolution")


class Session:
    """What the runs of one backend process share: the models loaded (`prior`: a title's glyphs load
    the model, and encode their caption, once; `loads` counts the loads) and the stop signals' handler."""

    def __init__(self):
        self.priors: dict[str, object] = {}
        self.loads = 0
        self.signals = None

    def prior(self, job: dict, device: torch.device, dtype: torch.dtype):
        s = job["settings"]
        if s["prior"]["kind"] == "target":  # its target is the job's own glyph
            return build_prior(job, device, dtype)
        key = json.dumps([job["caption"], str(device), str(dtype), *(s[k] for k in PRIOR_SETTINGS)])
        if key not in self.priors:
            self.priors[key] = build_prior(job, device, dtype)
            self.loads += 1
        return self.priors[key]

    def cancel_flag(self, job_dir: Path) -> "CancelFlag":
        """The job's cancel: its folder's file, or SIGTERM or SIGHUP from the first run's optimization on
        (before it, they end a process still loading the model, as nothing is there to checkpoint)."""
        if self.signals is None:
            self.signals = StopSignals()
        return CancelFlag(job_dir, self.signals)


def write_preview(opt: ModalOptimization, path: Path) -> None:
    """The current frames side by side, 80 px each, as a PNG (written atomically)."""
    from PIL import Image
    with torch.no_grad():
        _, frames = opt.current_frames()
        ink = opt.coverage(frames)
        small = torch.nn.functional.interpolate(ink[:, None], size=(80, 80), mode="area")[:, 0]
    strip = (255 * (1 - small.clamp(0, 1))).to(torch.uint8).permute(1, 0, 2).reshape(80, -1).numpy()
    protocol.own_folder(path.parent)
    protocol.write_atomic(path, Image.fromarray(np.ascontiguousarray(strip)).save, ".tmp.png")


def save_checkpoint(opt: ModalOptimization, path: Path) -> None:
    state = io.BytesIO()
    torch.save(opt.state_dict(), state)  # to bytes first: torch writing a file reports a full disk as "unexpected pos"

    def write(tmp: Path) -> None:
        with protocol.open_fresh(tmp) as f:  # a file of our own, its OSError (ENOSPC) as it is
            f.write(state.getbuffer())

    protocol.write_atomic(path, write)


def _non_finite_entry(state, path: str = "") -> str | None:
    """The first entry of a checkpoint's (nested) state holding NaN or infinity, or None."""
    if isinstance(state, torch.Tensor):
        return path if state.is_floating_point() and not bool(torch.isfinite(state).all()) else None
    if isinstance(state, float):
        return None if np.isfinite(state) else path
    if isinstance(state, dict):
        entries = state.items()
    else:
        entries = enumerate(state) if isinstance(state, (list, tuple)) else ()
    for key, value in entries:
        found = _non_finite_entry(value, f"{path}.{key}" if path else str(key))
        if found:
            return found
    return None


def _check_checkpoint_state(state, path: Path, steps: int) -> None:
    """Refuse a checkpoint whose step or numbers no run of this job could have written, before its
    state is trusted: resuming from them would run a wrong number of steps or poison every step."""
    again = "delete it and `run` the job again"
    if isinstance(state, dict) and "amplitudes" in state and "coordinates" not in state:
        raise ProtocolError(f"the checkpoint {str(path)!r} was written by an older backend (before the "
                            f"amplitude map); {again}")
    step = state.get("step") if isinstance(state, dict) else None
    if not (isinstance(step, int) and not isinstance(step, bool) and 0 <= step <= steps):
        raise ProtocolError(f"the checkpoint {str(path)!r} is at step {step!r}, outside the job's 0 to {steps} "
                            f"steps; {again}")
    entry = _non_finite_entry(state)
    if entry:
        raise ProtocolError(f"the checkpoint {str(path)!r} holds NaN or infinite values in {entry!r}; {again}")


def load_checkpoint(opt: ModalOptimization, path: Path) -> None:
    if not protocol.inside_job_folder(path).is_file():
        raise ProtocolError(f"no checkpoint in {str(path.parent)!r} to resume from; use `run` to start the job")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
        _check_checkpoint_state(state, path, opt.settings["steps"])
        opt.load_state_dict(state)
    except ProtocolError:
        raise
    except Exception as exc:  # any unreadable or mismatched file: the same advice
        raise ProtocolError(f"the checkpoint {str(path)!r} is corrupt or from another job ({type(exc).__name__}); "
                            "delete it and `run` the job again") from exc


def disk_full_message(job_dir: Path, exc: OSError) -> str:
    return (f"no space left on the disk of the job folder ({str(job_dir)!r}: {exc.strerror}); free some space "
            "and press Resume / run again")


def claim_job_folder(job_dir: Path):
    """Lock the job folder (one backend per folder: see protocol.lock_job_folder; the open lock file
    is returned, to close when the run ends), then refuse a folder the run could not write its
    events, checkpoints or result into, before the model loads (minutes) instead of at the first
    event after it. Both before anything in the folder is touched."""
    try:
        lock = protocol.lock_job_folder(job_dir)
    except OSError as exc:
        raise _unwritable(job_dir, exc) from exc
    try:
        probe = protocol.temporary_beside(job_dir / protocol.CHECKPOINT_FILE)
        protocol.open_fresh(probe).close()
        probe.unlink()
        protocol.open_for_append(job_dir / protocol.EVENTS_FILE).close()
    except OSError as exc:
        lock.close()
        raise _unwritable(job_dir, exc) from exc
    return lock


def _unwritable(job_dir: Path, exc: OSError) -> ProtocolError:
    if exc.errno == errno.ENOSPC:
        return ProtocolError(disk_full_message(job_dir, exc))
    return ProtocolError(f"the job folder {str(job_dir)!r} is not writable ({exc.strerror}); make it writable "
                         "or copy the job to a folder that is, then run it again")


def out_of_memory(exc: BaseException) -> str | None:
    """'GPU' or 'RAM' when `exc` is torch (or Python) running out of that memory, else None."""
    if isinstance(exc, torch.cuda.OutOfMemoryError):
        return "GPU"
    if isinstance(exc, MemoryError):
        return "RAM"
    # torch's CPU allocator raises a plain RuntimeError: "DefaultCPUAllocator: can't allocate memory:
    # you tried to allocate N bytes" on Linux and macOS, "... not enough memory: ..." on Windows
    if isinstance(exc, RuntimeError) and "DefaultCPUAllocator" in str(exc) and \
            ("can't allocate memory" in str(exc) or "not enough memory" in str(exc)):
        return "RAM"
    return None


class StopSignals:
    """SIGTERM or SIGHUP (a closed terminal or SSH session; Ray ending a worker) received, from the
    moment these handlers are installed."""

    SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))

    def __init__(self):
        self.received = False
        for s in self.SIGNALS:
            signal.signal(s, self._on_signal)

    def _on_signal(self, signum, frame):
        self.received = True


class CancelFlag:
    """Set by SIGTERM or SIGHUP (`StopSignals`) or by a `cancel` file in the job folder; checked
    between steps, so the run checkpoints and exits."""

    def __init__(self, job_dir: Path, signals: StopSignals):
        self.file = job_dir / protocol.CANCEL_FILE
        self.signals = signals

    def __bool__(self) -> bool:
        return self.signals.received or self.file.exists()


class Hold:
    """A test's hold: with `protocol.HOLD_ENV` set to a step N, the run waits after step N's events
    (its step, preview and checkpoint) until the job folder has `protocol.RELEASE_FILE`, a cancel
    arrives (the file or SIGTERM) or its parent process is gone. A test can then cancel or kill the
    run at step N for certain, where steps of a fraction of a second would race its reading of the
    events. Unset, as in every real run, it never waits."""

    POLL_S = 0.05

    def __init__(self, job_dir: Path, steps: int):
        value = os.environ.get(protocol.HOLD_ENV)
        if value is not None and not (value.isdecimal() and 1 <= int(value) <= steps):
            raise ProtocolError(f"{protocol.HOLD_ENV}={value!r} is not a step of this job: a whole number from 1 "
                                f"to {steps}, or leave it unset (it is for tests)")
        self.step = int(value) if value is not None else None
        self.release = job_dir / protocol.RELEASE_FILE

    def __call__(self, step: int, cancel: CancelFlag) -> None:
        if step != self.step:
            return
        # in the log, not an event: the protocol's events are what every real run can print
        print(f"holding at step {step} until {self.release} exists or the run is cancelled ({protocol.HOLD_ENV})",
              file=sys.stderr, flush=True)
        parent = os.getppid()
        while not (self.release.exists() or cancel or os.getppid() != parent):
            time.sleep(self.POLL_S)


def run_job(job_dir, resume: bool = False, stream=sys.stdout, session: Session | None = None, **tags) -> int:
    """Run (or resume) one job folder; `session` shares loaded models with the process's other runs,
    `tags` go into every event."""
    job_dir = Path(job_dir)
    session = session or Session()
    emit = EventLog(job_dir, stream, **tags)
    try:
        job = protocol.read_job(job_dir)
        emit.to_file = False  # until the folder is ours and known to take the events
        lock = claim_job_folder(job_dir)
        emit.to_file = True
    except ProtocolError as exc:
        emit("error", message=str(exc), kind=type(exc).__name__)
        return EXIT_BAD_JOB
    with lock:  # held until the run ends, whichever way
        return _run_claimed(job_dir, job, resume, emit, session)


def run_title(job_dirs, stream=sys.stdout, session: Session | None = None) -> int:
    """A title's glyph jobs, one after another, in one process that loads the model once: each in its
    own folder (events, previews, checkpoints, cancel file, result), each event on stdout tagged with
    `job`, its folder. A glyph whose folder holds a result keeps it (a `done` event with `held`); one
    with a checkpoint resumes from it; the others start. The first glyph that does not finish
    (cancelled, failed) ends the title with its exit code: the later glyphs are left as they are."""
    session = session or Session()
    for job_dir in map(Path, job_dirs):
        if (job_dir / protocol.RESULT_FILE).is_file():
            try:
                steps = protocol.read_result(job_dir, protocol.read_job(job_dir))["steps_done"]
            except ProtocolError as exc:
                EventLog(job_dir, stream, job=str(job_dir))("error", message=str(exc), kind=type(exc).__name__)
                return EXIT_BAD_JOB
            EventLog(job_dir, stream, job=str(job_dir))("done", step=steps, result=str(job_dir / protocol.RESULT_FILE),
                                                       held=True)
            continue
        resume = (job_dir / protocol.CHECKPOINT_FILE).is_file()
        code = run_job(job_dir, resume=resume, stream=stream, session=session, job=str(job_dir))
        if code != EXIT_DONE:
            return code
    return EXIT_DONE


def checkpoint_within_s() -> float:
    """The most seconds a run goes without a checkpoint: protocol.CHECKPOINT_S_ENV's, else CHECKPOINT_WITHIN_S."""
    value = os.environ.get(protocol.CHECKPOINT_S_ENV)
    if value is None:
        return CHECKPOINT_WITHIN_S
    try:
        seconds = float(value)
    except ValueError:
        seconds = float("nan")
    if not seconds >= 0:
        raise ProtocolError(f"{protocol.CHECKPOINT_S_ENV}={value!r} is not a number of seconds (e.g. 30; 0: after "
                            "every step; inf: only every checkpoint_every steps); set one or leave it unset")
    return seconds


def _run_claimed(job_dir: Path, job: dict, resume: bool, emit: EventLog, session: Session) -> int:
    s = job["settings"]
    opt = None
    try:
        try:
            hold, within_s = Hold(job_dir, s["steps"]), checkpoint_within_s()
            device, dtype = resolve_device(s)
            prior = session.prior(job, device, dtype)
            opt = ModalOptimization(job, prior)
            checkpoint = job_dir / protocol.CHECKPOINT_FILE
            if resume:
                load_checkpoint(opt, checkpoint)
            elif checkpoint.exists():
                checkpoint.unlink()  # a fresh run must not leave an older run's state to resume
            (job_dir / protocol.RESULT_FILE).unlink(missing_ok=True)
        except (ProtocolError, PriorError, DeviceError) as exc:
            emit("error", message=str(exc), kind=type(exc).__name__)
            return EXIT_BAD_JOB
        return _optimize(job_dir, job, opt, device, dtype, resume, emit, hold, session.cancel_flag(job_dir),
                         models_loaded=session.loads, checkpoint_within_s=within_s)
    except (RuntimeError, MemoryError) as exc:
        memory = out_of_memory(exc)
        if memory is None:
            raise
        where = f"at step {opt.step}" if opt is not None else "before the first step"
        if memory == "GPU":
            message = (f"out of GPU memory {where}; lower frames (now {s['frames']}), set dtype float16, "
                       "or close other programs using the GPU, then resume")
        else:
            model_resolution = s["model_resolution"] or "the model's own"
            message = (f"out of memory (RAM) {where}; lower frames per loop (now {s['frames']}) or the resolution "
                       f"(canvas {s['canvas']}, model resolution {model_resolution}), or close other programs, "
                       "then resume")
        emit.last("error", kind="OutOfMemory", step=opt.step if opt is not None else 0, message=message)
        return EXIT_FAILED
    except OSError as exc:
        if exc.errno != errno.ENOSPC:
            raise
        emit.last("error", kind="DiskFull", step=opt.step if opt is not None else 0,
                  message=disk_full_message(job_dir, exc))
        return EXIT_FAILED


def _optimize(job_dir: Path, job: dict, opt: ModalOptimization, device, dtype, resume: bool, emit: EventLog,
              hold: Hold, cancel: CancelFlag, models_loaded: int, checkpoint_within_s: float) -> int:
    """The steps, from `opt`'s, to the result; faults propagate to `_run_claimed`. `models_loaded`, the
    process's model loads so far, goes into the `started` event: a title's glyphs after the first say
    they reused its model. A checkpoint every `checkpoint_every` steps, and once `checkpoint_within_s`
    have passed since the last."""
    s = job["settings"]
    checkpoint = job_dir / protocol.CHECKPOINT_FILE
    cancel.file.unlink(missing_ok=True)
    emit("started", steps=s["steps"], step=opt.step, device=str(device), dtype=str(dtype).replace("torch.", ""),
         prior=s["prior"]["kind"], model=None if s["prior"]["kind"] == "target" else protocol.prior_model(s),
         perceptual=PERCEPTUAL_STANDIN, resumed=resume, models_loaded=models_loaded)
    bar, start, first = ProgressBar(s["steps"]), time.perf_counter(), opt.step
    last_good, saved_at = (opt.step if resume else None), start
    try:
        while opt.step < s["steps"]:
            # Blender gone (it crashed or was killed): nobody sees the run, so it stops as if cancelled
            # and Resume continues it from here
            if cancel or emit.reader_gone:
                save_checkpoint(opt, checkpoint)
                emit("cancelled", step=opt.step, checkpoint=str(checkpoint),
                     reason="stdout closed" if emit.reader_gone else "cancel requested")
                return EXIT_CANCELLED
            terms = opt.take_step()
            if not np.isfinite(terms["total"]):
                where = f"the last good checkpoint (step {last_good}) is kept" if last_good is not None \
                    else "no checkpoint had been written yet"
                emit("error", kind="NaNLoss", step=opt.step,
                     message=f"the loss became {terms['total']} at step {opt.step} ({terms}); {where}. "
                             "Lower the learning rates or the guidance scale and run again")
                return EXIT_FAILED
            elapsed = time.perf_counter() - start
            eta = elapsed / (opt.step - first) * (s["steps"] - opt.step)
            emit("step", step=opt.step, steps=s["steps"], loss=terms, eta_s=round(eta, 2), elapsed_s=round(elapsed, 2))
            bar.update(opt.step, terms["total"], eta)
            if opt.step % s["preview_every"] == 0 or opt.step == s["steps"]:
                preview = job_dir / protocol.PREVIEW_DIR / "latest.png"
                write_preview(opt, preview)
                emit("preview", step=opt.step, path=str(preview))
            if (opt.step % s["checkpoint_every"] == 0 or opt.step == s["steps"]
                    or time.perf_counter() - saved_at >= checkpoint_within_s):
                save_checkpoint(opt, checkpoint)
                last_good, saved_at = opt.step, time.perf_counter()
                emit("checkpoint", step=opt.step, path=str(checkpoint))
            hold(opt.step, cancel)
    finally:
        bar.close()
    protocol.write_json_atomic(job_dir / protocol.RESULT_FILE, opt.result())
    emit("done", step=opt.step, result=str(job_dir / protocol.RESULT_FILE))
    return EXIT_DONE
