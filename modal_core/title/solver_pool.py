"""Worker processes that solve glyphs beside Blender, so a title's Compute Modes neither holds the
interface nor waits for one core.

Each worker is a Python (this one by default, `sys.executable`: Blender's own or the bpy module's) running
`solver_process.py`, started once and kept warm: its imports are paid when the pool starts, not
per title. A thread per worker feeds it one glyph at a time from a shared queue (a free worker
takes the next), writing a pickle to its stdin and reading the pickled answer from its stdout;
each glyph's answer is a `concurrent.futures.Future`. Only this process's own children read
those pickles. A worker that dies fails the glyph it held with `SolverLost` and is started again
for the next; a worker whose parent dies reads the end of its stdin and exits.
"""
from __future__ import annotations

import contextlib
import os
import pickle
import queue
import subprocess
import sys
import threading
from concurrent.futures import Future
from pathlib import Path

from ..errors import ModalCoreError
from .solving import GlyphSource, SolvedGlyph

SCRIPT = Path(__file__).with_name("solver_process.py")
# the package this modal_core lives in ("" when it is imported on its own, as the tests do)
PACKAGE = __package__.rpartition(".modal_core")[0] if ".modal_core" in __package__ else ""
MAX_WORKERS = 4  # a title is at most 100 glyphs; past a few workers the interface's core is what they take
# Below-normal priority, as the backend's: a worker on every core would otherwise take them from the
# interface; and no console window on Windows.
NICENESS = 10
CREATION_FLAGS = getattr(subprocess, "CREATE_NO_WINDOW", 0) | getattr(subprocess, "BELOW_NORMAL_PRIORITY_CLASS", 0)


class SolverLost(ModalCoreError):
    """A solver process ended while it held a glyph (killed, out of memory), or none could start."""


def default_workers() -> int:
    return max(1, min(MAX_WORKERS, os.cpu_count() or 1))


class _Worker:
    """One solver process and the thread that feeds it."""

    def __init__(self, pool: "SolverPool", number: int):
        self.pool = pool
        self.process: subprocess.Popen | None = None
        self.thread = threading.Thread(target=self._serve, name=f"modal solver {number}", daemon=True)

    def start(self) -> None:
        """The process, given this process's import path and package; it answers "ready" once its
        imports are done. A process that cannot start or dies first leaves the pool `unavailable`."""
        try:
            # stderr goes where Blender's own goes (the console): a worker's traceback is seen there
            # -I: no PYTHON* variable or user site of the desktop's steers it; the path is Blender's own
            self.process = subprocess.Popen([self.pool.python, "-I", str(SCRIPT)], stdin=subprocess.PIPE,
                                            stdout=subprocess.PIPE, creationflags=CREATION_FLAGS)
            if hasattr(os, "setpriority"):
                with contextlib.suppress(ProcessLookupError):  # it may have ended already
                    os.setpriority(os.PRIO_PROCESS, self.process.pid, NICENESS)
            self._send((list(sys.path), PACKAGE, str(SCRIPT.parents[2])))
            if self._receive() == "ready":
                self.pool.unavailable = None
                return
            problem = "it answered something other than ready"
        except (OSError, EOFError, pickle.UnpicklingError) as exc:
            problem = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        code = self._end()
        self.pool.unavailable = f"a solver process ({self.pool.python}) could not start ({problem}, exit code {code})"
        raise SolverLost(self.pool.unavailable)

    def _end(self) -> int | None:
        """The ended process's exit code (killed first if it lingers); none is kept."""
        if self.process is None:
            return None
        self.process.kill()
        code, self.process = self.process.wait(), None
        return code

    def _send(self, message) -> None:
        pickle.dump(message, self.process.stdin, protocol=pickle.HIGHEST_PROTOCOL)
        self.process.stdin.flush()

    def _receive(self):
        return pickle.load(self.process.stdout)

    def _serve(self) -> None:
        try:  # warm at once: the processes import side by side, before the first glyph comes
            self.start()
        except SolverLost:
            pass  # the pool says so; a glyph tries again
        while True:
            item = self.pool.tasks.get()
            if item is None:  # the pool is closing
                break
            future, source = item
            if not future.set_running_or_notify_cancel():
                continue  # cancelled while it waited
            try:
                if self.process is None:
                    self.start()
                self._send(source)
                ok, answer = self._receive()
            except SolverLost as exc:
                future.set_exception(exc)
                continue
            except (OSError, EOFError, pickle.UnpicklingError) as exc:
                code = self._end()  # the next glyph starts a fresh one
                future.set_exception(SolverLost(
                    f"the solver process for {source.where} ended (exit code {code}, {type(exc).__name__}): "
                    "nothing was made; press Compute Modes again, and if it ends again, see the console"))
                continue
            except BaseException as exc:  # anything else must still answer the glyph, or its title waits
                future.set_exception(exc)
                continue
            (future.set_result if ok else future.set_exception)(answer)
        self.stop()

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.stdin.close()  # it reads the end and exits
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._end()


class SolverPool:
    """`workers` warm solver processes of `python` (this one's by default); `submit` a glyph, get a
    Future of its `SolvedGlyph`."""

    def __init__(self, workers: int | None = None, python: str | None = None):
        self.python = python or sys.executable
        self.tasks: queue.Queue = queue.Queue()
        self.unavailable: str | None = None  # why a solver process could not start, if one could not
        self.workers = [_Worker(self, n) for n in range(workers or default_workers())]
        for worker in self.workers:
            worker.thread.start()

    def submit(self, source: GlyphSource) -> "Future[SolvedGlyph]":
        future: Future = Future()
        self.tasks.put((future, source))
        return future

    def pids(self) -> list[int]:
        return [w.process.pid for w in self.workers if w.process is not None and w.process.poll() is None]

    def close(self) -> None:
        """Stop every worker once it has answered its glyph (a waiting glyph is cancelled)."""
        while True:
            try:
                item = self.tasks.get_nowait()
            except queue.Empty:
                break
            if item is not None:
                item[0].cancel()
        for _ in self.workers:
            self.tasks.put(None)
        for worker in self.workers:
            worker.thread.join()
