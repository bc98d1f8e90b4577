"""The batch's ledger of finished jobs (OUT_DIR/done.jsonl), so that a re-run over thousands of
finished folders starts its first job at once instead of reading every result first.

Each line names a job folder and the size and modification time of its result.json when that
result was read valid and complete. A later run takes a job whose result still has that stat as
done without reading it; a result written, replaced or removed since has another stat (or none)
and is read and checked as before. The ledger is only ever appended to; a damaged or torn line is
skipped, so the worst a damaged ledger costs is reading a result again.
"""
from __future__ import annotations

import json
from pathlib import Path

from .. import protocol

LEDGER_FILE = "done.jsonl"


def _stat(job_dir: Path) -> list[int] | None:
    try:
        stat = (job_dir / protocol.RESULT_FILE).stat()
    except OSError:
        return None
    return [stat.st_size, stat.st_mtime_ns]


class DoneLedger:
    def __init__(self, out_dir):
        self.path = Path(out_dir) / LEDGER_FILE
        self._done: dict[str, list[int]] = {}
        try:
            lines = self.path.read_bytes().splitlines()
        except FileNotFoundError:
            lines = []
        for line in lines:
            try:
                entry = json.loads(line)
                self._done[entry["folder"]] = [int(v) for v in entry["result"]]
            except (ValueError, TypeError, KeyError):
                continue  # a torn last line, or one edited by hand: that job's result is read again

    def is_done(self, job_dir: Path) -> bool:
        """Whether the job's result is the one this ledger saw valid and complete."""
        known = self._done.get(job_dir.name)
        return known is not None and known == _stat(job_dir)

    def record(self, job_dirs) -> None:
        """Note these jobs, each just read valid and complete (those noted as they are stay once)."""
        lines = []
        for job_dir in job_dirs:
            stat = _stat(job_dir)
            if stat is not None and self._done.get(job_dir.name) != stat:
                self._done[job_dir.name] = stat
                lines.append(json.dumps({"folder": job_dir.name, "result": stat}) + "\n")
        if lines:
            with protocol.open_for_append(self.path) as ledger:  # never through a link planted there
                ledger.write("".join(lines))
