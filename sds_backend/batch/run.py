"""`batch run OUT_DIR`: every job of the batch not yet done, on a pool, with progress, then the
contact sheet and the metrics table. Exit codes as the runner's: 0 all done, 1 some job failed,
2 the batch could not start, 3 cancelled (Ctrl-C, SIGTERM, SIGHUP or OUT_DIR/cancel; every job resumable).
"""
from __future__ import annotations

import collections
import itertools
import signal
import sys
from pathlib import Path

from .. import protocol
from ..protocol import ProtocolError
from .execute import BATCH_CANCEL_FILE, POLL_S, STOP_SIGNALS, Outcome
from .ledger import DoneLedger
from .pools import lost_outcome
from .sheet import write_contact_sheets
from .spec import Batch, BatchJob, read_plan
from .table import METRICS_FILE, write_metrics

EXIT_DONE, EXIT_FAILED, EXIT_BAD_BATCH, EXIT_CANCELLED = 0, 1, 2, 3


def finished_result(job_dir: Path) -> dict | None:
    """The job's result when it has one that is valid and complete, else None."""
    if not (job_dir / protocol.RESULT_FILE).is_file():
        return None
    try:
        job = protocol.read_job(job_dir)
        result = protocol.read_result(job_dir, job)
    except ProtocolError:
        return None
    return result if result.get("steps_done") == job["settings"]["steps"] else None


class Progress:
    """Done/running/starting/failed/queued and time left: one bar redrawn on a terminal, else a line
    each time a count changes (a log). Running jobs are read from their events.jsonl, which the
    runner appends to wherever it runs (the folders are shared); a job the pool has a worker for
    but whose runner has not started its steps yet (the model loading) is starting; the others,
    handed to the pool or not yet, are queued."""

    WIDTH = 30

    def __init__(self, out_dir: Path, total: int, workers: int, stream):
        self.out_dir, self.total, self.workers, self.stream = out_dir, total, workers, stream
        self.tty = stream.isatty()
        self.counts = {"done": 0, "failed": 0, "cancelled": 0}
        self.offsets: dict[str, int] = {}  # jobs handed to the pool: events.jsonl's size then
        self.running: dict[str, float | None] = {}  # job → its runner's last estimate of seconds left
        self.seconds: list[float] = []
        self.last_line = ""

    def submitted(self, folder: str) -> None:
        path = self.out_dir / folder / protocol.EVENTS_FILE
        self.offsets[folder] = path.stat().st_size if path.exists() else 0

    def finished(self, outcome: dict) -> None:
        self.offsets.pop(outcome["folder"], None)
        self.running.pop(outcome["folder"], None)
        self.counts[outcome["status"]] += 1
        if outcome["status"] == "done":
            self.seconds.append(outcome["seconds"])

    def poll_events(self) -> None:
        """The new events of the running jobs and of the next few in line (the pools start jobs in the
        order submitted): a poll reads a handful of files, not one per job of a large batch (and
        run_batch hands the pool only a few more jobs than it has workers)."""
        waiting = (folder for folder in self.offsets if folder not in self.running)
        for folder in [*self.running, *itertools.islice(waiting, 2 * self.workers)]:
            try:
                with open(self.out_dir / folder / protocol.EVENTS_FILE, "rb") as f:
                    f.seek(self.offsets[folder])
                    tail = f.read()
            except OSError:
                continue
            complete = tail[:tail.rfind(b"\n") + 1]  # a line still being written: read at the next poll
            self.offsets[folder] += len(complete)
            for line in complete.decode("utf-8", "replace").splitlines():
                event = protocol.parse_event(line)
                if event and event["event"] == "started":
                    self.running.setdefault(folder, None)  # no estimate before its first step
                elif event and event["event"] == "step" and "eta_s" in event:
                    self.running[folder] = float(event["eta_s"])

    def waiting(self) -> tuple[int, int]:
        """(starting, queued): jobs with a worker whose runner has not begun, and those without one."""
        starting = max(0, min(self.workers, len(self.offsets)) - len(self.running))
        return starting, self.total - sum(self.counts.values()) - len(self.running) - starting

    def time_left(self) -> str:
        unknown = sum(eta is None for eta in self.running.values()) + sum(self.waiting())
        if unknown and not self.seconds:
            return "time left: estimating"
        per_job = sum(self.seconds) / len(self.seconds) if self.seconds else 0.0
        left = (sum(eta for eta in self.running.values() if eta is not None) + unknown * per_job) / self.workers
        return f"~{int(left // 60)}m{int(left % 60):02d}s left"

    def show(self) -> None:
        self.poll_events()
        done, failed, cancelled = self.counts["done"], self.counts["failed"], self.counts["cancelled"]
        starting, queued = self.waiting()
        filled = int(self.WIDTH * (done + failed + cancelled) / max(self.total, 1))
        line = (f"[{'#' * filled}{'.' * (self.WIDTH - filled)}] {done}/{self.total} done · {len(self.running)} "
                f"running · {starting} starting · {failed} failed · {queued} queued"
                + (f" · {cancelled} cancelled" if cancelled else ""))
        if self.tty:
            self.stream.write(f"\r{line} · {self.time_left()}  ")
        elif line != self.last_line:
            self.stream.write(f"{line} · {self.time_left()}\n")
        self.stream.flush()
        self.last_line = line

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")


class _Stop:
    """SIGINT/SIGTERM/SIGHUP to the batch: write OUT_DIR/cancel, which every job's task watches."""

    def __init__(self, cancel_file: Path):
        self.cancel_file = cancel_file
        self.previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}

    def _on_signal(self, signum, frame):
        self.cancel_file.touch()

    def restore(self):
        for s, handler in self.previous.items():
            signal.signal(s, handler)


def jobs_to_run(out_dir: Path, jobs: list[BatchJob], ledger: DoneLedger) -> tuple[list[BatchJob], dict[str, str]]:
    """The jobs not done yet, and those that cannot run at all (a damaged or newer job.json) with why.
    A job whose folder has no job.json yet has not started, and one whose result the ledger saw
    finished is done: nothing of either is read."""
    todo, broken, finished = [], {}, []
    for job in jobs:
        job_dir = out_dir / job.folder
        if not (job_dir / protocol.JOB_FILE).is_file():
            todo.append(job)
            continue
        if ledger.is_done(job_dir):
            continue
        if finished_result(job_dir) is not None:
            finished.append(job_dir)
            continue
        try:
            protocol.read_job(job_dir)
        except ProtocolError as exc:
            broken[job.folder] = str(exc)
            continue
        todo.append(job)
    ledger.record(finished)
    return todo, broken


def _feed(pool, batch: Batch, queue: collections.deque, cancel_file: Path, progress: Progress) -> list[dict]:
    """Hand the pool the next jobs in line until it holds two per worker, each job's folder written
    as it is handed over; the outcomes of jobs that end without reaching it (the batch cancelled,
    the cluster lost, a job.json that cannot be written)."""
    ended = []
    while queue and len(progress.offsets) < 2 * pool.workers:
        job = queue.popleft()
        if cancel_file.exists():
            ended.append(Outcome(job.folder, "cancelled").to_dict())
            continue
        if pool.lost:
            ended.append(lost_outcome(batch.out_dir / job.folder, pool.lost))
            continue
        try:
            job_dir = batch.prepare(job)
        except (ProtocolError, OSError) as exc:
            ended.append(Outcome(job.folder, "failed", f"its job.json cannot be written: {exc}").to_dict())
            continue
        pool.submit(job_dir, cancel_file)
        progress.submitted(job.folder)
    return ended


def run_batch(out_dir, make_pool, stream=None) -> int:
    """Run OUT_DIR's jobs on `make_pool()` (called only when some job needs running); progress and
    the summary go to `stream` (stderr)."""
    out_dir, stream = Path(out_dir), stream or sys.stderr
    batch = read_plan(out_dir)
    jobs = batch.jobs
    cancel_file = out_dir / BATCH_CANCEL_FILE
    cancel_file.unlink(missing_ok=True)
    ledger = DoneLedger(out_dir)
    todo, failed = jobs_to_run(out_dir, jobs, ledger)
    for folder, message in failed.items():
        print(f"failed: {folder}: {message}", file=stream)
    print(f"batch {out_dir}: {len(jobs)} jobs, {len(jobs) - len(todo) - len(failed)} already done, "
          f"{len(todo)} to run", file=stream)
    outcomes: dict[str, dict] = {}
    if todo:
        pool = make_pool()
        print(f"on the {pool.describe}", file=stream)
        stop = _Stop(cancel_file)
        progress = Progress(out_dir, len(todo), pool.workers, stream)
        queue = collections.deque(todo)
        try:
            while len(outcomes) < len(todo):
                for outcome in [*_feed(pool, batch, queue, cancel_file, progress), *pool.wait(POLL_S * 2)]:
                    outcomes[outcome["folder"]] = outcome
                    progress.finished(outcome)
                progress.show()
        finally:
            progress.close()
            stop.restore()
            pool.close()
    cancelled = cancel_file.exists()
    cancel_file.unlink(missing_ok=True)
    for folder, outcome in sorted(outcomes.items()):
        if outcome["status"] == "failed":
            failed[folder] = outcome["message"]
            print(f"failed: {folder}: {outcome['message']}", file=stream)
        elif outcome["resumed_from"] is not None:
            print(f"{outcome['status']}: {folder} (resumed from step {outcome['resumed_from']})", file=stream)
    if cancelled:
        stopped = sum(o["status"] == "cancelled" for o in outcomes.values())
        print(f"cancelled: {stopped} job(s) stopped or not started, each resumable; run the batch again to go on",
              file=stream)
        return EXIT_CANCELLED
    finished = [(job, r) for job in jobs if (r := finished_result(out_dir / job.folder)) is not None]
    ledger.record(out_dir / job.folder for job, _ in finished)
    sheets = write_contact_sheets(out_dir, finished)
    means = write_metrics(out_dir, finished, failed)
    print(means, end="")  # the batch's table on stdout, its progress and summary on stderr
    written = (f"contact sheets: {', '.join(str(p) for p in sheets)}; metrics: {out_dir / METRICS_FILE}" if finished
               else "no contact sheet or metrics (no job finished)")
    print(f"{len(finished)}/{len(jobs)} done, {len(failed)} failed; {written}", file=stream)
    return EXIT_FAILED if failed else EXIT_DONE
