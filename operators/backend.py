"""Starting the backend's Python and reading what it prints, without ever blocking Blender.

The backend (`sds_backend`, torch and diffusers) runs in its own interpreter. It is started with
an argument list, never a shell, and isolated from Blender's environment: `-I` ignores every
PYTHON* variable and the user's site-packages, and the environment we pass has no PYTHON* variable
either (an inherited PYTHONPATH pointing at Blender's Python broke Dream Textures' backend). With
`-I` neither the working directory nor a script's folder is on `sys.path`, so a two-line bootstrap
puts this extension's own folder there, given as an explicit argument: the backend then runs the
`sds_backend` and `modal_core` shipped beside this file, the same version as the job it reads.

A reader thread puts stdout lines on a queue, each as the caller's `read_line` makes it (a job's
`done` event comes with its result, read and checked there), and after the exit reads whatever
files it was asked to (`conclude`); it never touches Blender data. Blender drains the queue from a
timer.
"""
from __future__ import annotations

import contextlib
import os
import queue
import subprocess
import sys
import threading
from pathlib import Path

from ..sds_backend import protocol

EXTENSION_ROOT = Path(__file__).resolve().parents[1]
BOOTSTRAP = ("import runpy, sys; sys.path.insert(0, sys.argv.pop(1)); "
             "runpy.run_module('sds_backend', run_name='__main__', alter_sys=True)")
LINE, EXIT = "line", "exit"
# Below-normal priority: on a machine without a GPU the backend would otherwise take every core
# from Blender's interface.
NICENESS = 10
WINDOWS_FLAGS = getattr(subprocess, "CREATE_NO_WINDOW", 0) | getattr(subprocess, "BELOW_NORMAL_PRIORITY_CLASS", 0)


class BackendError(RuntimeError):
    """The backend could not be started; the message says what to set."""


def venv_python(venv: Path) -> Path:
    return venv / ("Scripts/python.exe" if sys.platform == "win32" else "bin/python")


def backend_command(python, *args) -> list[str]:
    """`python -m sds_backend ARGS`, isolated, from this extension's own folder."""
    return [str(python), "-I", "-c", BOOTSTRAP, str(EXTENSION_ROOT), *(str(a) for a in args)]


def usable_cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def clean_environment() -> dict:
    """Blender's environment for a child: no PYTHON* variables (they would steer its interpreter),
    and torch held to one core fewer than Blender may use, unless the user set OMP_NUM_THREADS. The
    backend runs behind everything else (NICENESS) and each parallel step waits for its slowest
    thread, so a thread on a busy core (Blender's own, or anyone's) holds back every step: on 2 cores
    with one kept busy, test_prompt_title.py took 437 s with 2 threads, 79 s with 1 (65 s quiet)."""
    env = {key: value for key, value in os.environ.items() if not key.startswith("PYTHON")}
    if "OMP_NUM_THREADS" not in env:
        env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(max(1, usable_cores() - 1))
    return env


def log_tail(path: Path, lines: int = 12) -> list[str]:
    """The last non-empty lines of a log (stderr of a child that has exited)."""
    if not Path(path).is_file():
        return []
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    return [line for line in text.splitlines() if line.strip()][-lines:]


class ChildProcess:
    """A running command whose output lines and exit arrive on `lines`: (LINE, whatever
    `read_line(text)` gave), then (EXIT, return code, whatever `conclude(return code)` gave), both
    computed on the reader thread."""

    def __init__(self, argv: list[str], log_path: Path, conclude=None, read_line=None):
        self.argv = argv
        self.lines: queue.SimpleQueue = queue.SimpleQueue()
        try:
            # stderr: tracebacks and library chatter, kept on disk (a new file, never through a link)
            with protocol.open_fresh(log_path, "wb") as log:
                self.process = subprocess.Popen(
                    argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=log, env=clean_environment(),
                    text=True, encoding="utf-8", errors="replace", creationflags=WINDOWS_FLAGS)
        except OSError as exc:
            raise BackendError(f"cannot start {argv[0]!r}: {exc.strerror or exc}") from exc
        if hasattr(os, "setpriority"):
            with contextlib.suppress(ProcessLookupError):  # it may already have ended (a broken interpreter)
                os.setpriority(os.PRIO_PROCESS, self.process.pid, NICENESS)
        self.thread = threading.Thread(target=self._read, args=(conclude, read_line or str), daemon=True,
                                       name=f"backend reader {self.process.pid}")
        self.thread.start()

    def _read(self, conclude, read_line) -> None:
        for line in self.process.stdout:
            self.lines.put((LINE, read_line(line)))  # `read_line` must not raise: the exit would never arrive
        code = self.process.wait()
        try:
            concluded = conclude(code) if conclude else None
        except Exception as exc:  # the exit must still arrive, or the job would look alive for ever
            concluded = f"reading the job folder failed: {type(exc).__name__}: {exc}"
        self.lines.put((EXIT, code, concluded))

    def drain(self) -> list[tuple]:
        items = []
        while True:
            try:
                items.append(self.lines.get_nowait())
            except queue.Empty:
                return items

    def stop(self) -> None:
        """SIGTERM: the backend checkpoints and exits at its next step (before its first, it just ends)."""
        if self.process.poll() is None:
            self.process.terminate()
