"""Waiting on a child process as every wait of the suite must (#25, #26): it fails when the child has
made no progress for `STALL_S` (no output, no CPU time spent by it or its children, no file changed
under the folders it writes), never after a fixed time, so a busy machine makes a wait longer but
does not fail it. A child that is killed for stalling is named with its last output."""
import io
import subprocess
import threading
import time
from pathlib import Path

import psutil

# The longest a child may go without progress. The slowest silence is the backend's start (torch,
# then the model: about 20 s of CPU) at niceness 10: behind make test's other lane and a busy
# neighbour it got a tenth of a core here (the start took over 3 minutes), so the bound leaves room
# for half that share again. A stalled child is one that spends no CPU at all, so this is rarely met.
STALL_S = 600.0
POLL_S = 0.5


def cpu_seconds(pid: int) -> float:
    """The CPU time of a process, its living descendants and the children it has reaped."""
    try:
        root = psutil.Process(pid)
        processes = [root, *root.children(recursive=True)]
    except psutil.Error:
        return 0.0
    total = 0.0
    for process in processes:
        try:
            times = process.cpu_times()
        except psutil.Error:
            continue
        total += times.user + times.system + times.children_user + times.children_system
    return total


def files_state(folders) -> tuple:
    """Each file under `folders` with its size and modification time: what a writer changes."""
    state = []
    for folder in map(Path, folders):
        try:
            paths = list(folder.rglob("*"))
        except OSError:  # a folder removed while we walked it: a change, seen at the next look
            paths = []
        for path in paths:
            try:
                stat = path.stat()
            except OSError:  # removed while we looked
                continue
            state.append((str(path), stat.st_size, stat.st_mtime_ns))
    return tuple(sorted(state))


class Progress:
    """What `proc` has done so far, and when that last changed."""

    def __init__(self, proc: subprocess.Popen, watch=(), output=()):
        self.proc, self.watch, self.output = proc, tuple(watch), output
        self.seen, self.since = self.now(), time.monotonic()

    def now(self) -> tuple:
        return (sum(map(len, self.output)), cpu_seconds(self.proc.pid), files_state(self.watch))

    def stalled(self, stall_s: float) -> bool:
        now = self.now()
        if now != self.seen:
            self.seen, self.since = now, time.monotonic()
        return time.monotonic() - self.since > stall_s


def _collect(stream, into: list) -> None:
    for line in stream:
        into.append(line)


def _last_words(chunks: list, limit=2000) -> str:
    return "".join(c if isinstance(c, str) else c.decode("utf-8", "replace") for c in chunks)[-limit:]


def communicate(proc: subprocess.Popen, stall_s: float = STALL_S, watch=()) -> tuple:
    """`proc.communicate()` that kills `proc` and raises TimeoutError once it has stalled for
    `stall_s`; `watch`: the folders it writes, whose changes count as progress."""
    streams = [(stream, []) for stream in (proc.stdout, proc.stderr)]
    readers = [threading.Thread(target=_collect, args=pair, daemon=True) for pair in streams if pair[0] is not None]
    for reader in readers:
        reader.start()
    wait(proc, stall_s, watch, output=[chunks for _, chunks in streams])
    for reader in readers:
        reader.join()
    return tuple(None if stream is None else ("" if isinstance(stream, io.TextIOBase) else b"").join(chunks)
                 for stream, chunks in streams)


def wait(proc: subprocess.Popen, stall_s: float = STALL_S, watch=(), output=()) -> int:
    """`proc.wait()` that kills `proc` and raises TimeoutError once it has stalled for `stall_s`."""
    progress = Progress(proc, watch, output)
    while True:
        try:
            return proc.wait(timeout=POLL_S)
        except subprocess.TimeoutExpired:
            pass
        if progress.stalled(stall_s):
            proc.kill()
            proc.wait()
            said = " ".join(_last_words(chunks) for chunks in output)
            raise TimeoutError(f"{' '.join(map(str, proc.args))[:300]} made no progress for {stall_s:.0f} s (no "
                               f"output, no CPU time, no file changed); killed. Its last output: {said}")


def run(argv, stall_s: float = STALL_S, watch=(), **popen) -> subprocess.CompletedProcess:
    """`subprocess.run(argv, capture_output=True, ...)` whose wait follows progress (see `wait`)."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **popen)
    out, err = communicate(proc, stall_s, watch)
    return subprocess.CompletedProcess(argv, proc.returncode, out, err)
