"""`batch run OUT_DIR`: every job of the batch not yet done, on a pool, with progress, then the
contact sheet and the metrics table. Exit codes as the runner's: 0 all done, 1 some job failed,
2 the batch could not start, 3 cancelled (Ctrl-C, SIGTERM or OUT_DIR/cancel; every job resumable).
"""
from __future__ import annotations

import signal
import sys
from pathlib import Path

from .. import protocol
from ..protocol import ProtocolError
from .execute import BATCH_CANCEL_FILE, POLL_S
from .sheet import write_contact_sheets
from .spec import BatchJob, read_batch
from .table import write_metrics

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
    """Done/running/failed/queued and time left: one bar redrawn on a terminal, else a line each
    time a count changes (a log). Running jobs are read from their events.jsonl, which the runner
    appends to wherever it runs (the folders are shared)."""

    WIDTH = 30

    def __init__(self, out_dir: Path, total: int, workers: int, stream):
        self.out_dir, self.total, self.workers, self.stream = out_dir, total, workers, stream
        self.tty = stream.isatty()
        self.counts = {"done": 0, "failed": 0, "cancelled": 0}
        self.offsets: dict[str, int] = {}  # queued jobs: events.jsonl's size when submitted
        self.running: dict[str, float] = {}  # job → its runner's last estimate of seconds left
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
        for folder, offset in self.offsets.items():
            try:
                with open(self.out_dir / folder / protocol.EVENTS_FILE, "rb") as f:
                    f.seek(offset)
                    tail = f.read().decode("utf-8", "replace")
            except OSError:
                continue
            for line in tail.splitlines():
                event = protocol.parse_event(line)
                if event and event["event"] in ("started", "step"):
                    self.running[folder] = float(event.get("eta_s", self.running.get(folder, 0.0)))

    def time_left(self) -> str:
        queued = len(self.offsets) - len(self.running)
        if queued and not self.seconds:
            return "time left: estimating"
        per_job = sum(self.seconds) / len(self.seconds) if self.seconds else 0.0
        left = (sum(self.running.values()) + queued * per_job) / self.workers
        return f"~{int(left // 60)}m{int(left % 60):02d}s left"

    def show(self) -> None:
        self.poll_events()
        done, failed, cancelled = self.counts["done"], self.counts["failed"], self.counts["cancelled"]
        running = len(self.running)
        queued = len(self.offsets) - running
        filled = int(self.WIDTH * (done + failed + cancelled) / max(self.total, 1))
        line = (f"[{'#' * filled}{'.' * (self.WIDTH - filled)}] {done}/{self.total} done · {running} running · "
                f"{failed} failed · {queued} queued" + (f" · {cancelled} cancelled" if cancelled else ""))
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
    """SIGINT/SIGTERM to the batch: write OUT_DIR/cancel, which every job's task watches."""

    def __init__(self, cancel_file: Path):
        self.cancel_file = cancel_file
        self.previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}

    def _on_signal(self, signum, frame):
        self.cancel_file.touch()

    def restore(self):
        for s, handler in self.previous.items():
            signal.signal(s, handler)


def jobs_to_run(out_dir: Path, jobs: list[BatchJob]) -> tuple[list[BatchJob], dict[str, str]]:
    """The jobs not done yet, and those that cannot run at all (a damaged or newer job.json) with why."""
    todo, broken = [], {}
    for job in jobs:
        if finished_result(out_dir / job.folder) is not None:
            continue
        try:
            protocol.read_job(out_dir / job.folder)
        except ProtocolError as exc:
            broken[job.folder] = str(exc)
            continue
        todo.append(job)
    return todo, broken


def run_batch(out_dir, make_pool, stream=None) -> int:
    """Run OUT_DIR's jobs on `make_pool()` (called only when some job needs running); progress and
    the summary go to `stream` (stderr)."""
    out_dir, stream = Path(out_dir), stream or sys.stderr
    jobs = read_batch(out_dir)
    cancel_file = out_dir / BATCH_CANCEL_FILE
    cancel_file.unlink(missing_ok=True)
    todo, failed = jobs_to_run(out_dir, jobs)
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
        try:
            for job in todo:
                pool.submit(out_dir / job.folder, cancel_file)
                progress.submitted(job.folder)
            while len(outcomes) < len(todo):
                for outcome in pool.wait(POLL_S * 2):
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
    sheets = write_contact_sheets(out_dir, finished)
    means = write_metrics(out_dir, finished, failed)
    print(means, end="")  # the batch's table on stdout, its progress and summary on stderr
    print(f"{len(finished)}/{len(jobs)} done, {len(failed)} failed; contact sheets: "
          f"{', '.join(str(p) for p in sheets)}; metrics: {out_dir / 'metrics.md'}", file=stream)
    return EXIT_FAILED if failed else EXIT_DONE
