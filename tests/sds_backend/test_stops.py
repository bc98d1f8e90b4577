"""A run stopped by a hang-up, a full disk or a planted link (#25): the steps since the last periodic
checkpoint are kept, the disk's error is an event, nothing is written outside the job folder; a run
checkpoints by the clock too, so an uncatchable SIGKILL loses at most that long."""
import io
import json
import os
import shutil
import signal
import subprocess

import pytest

from sds_backend import protocol, runner
from sds_backend.jobs import make_job
from sds_backend.runner import EXIT_BAD_JOB, EXIT_CANCELLED, EXIT_DONE, EXIT_FAILED, run_job
from tests.sds_backend.test_backend import finished, held_run, run, tiny_settings  # noqa: F401 (a fixture)


def test_sighup_checkpoints_and_the_resumed_result_is_byte_identical(finished, tiny_pipeline, tmp_path):
    """SIGHUP (a closed SSH session, Ray ending the worker) at step 7, two steps past the periodic
    checkpoint at 5: the run checkpoints step 7 and exits as cancelled; resumed, its result is the
    unkilled run's, byte for byte."""
    reference, code, _ = finished
    assert code == EXIT_DONE
    make_job(tmp_path, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline))
    proc = held_run(tmp_path, 7)
    proc.send_signal(signal.SIGHUP)
    out, _ = proc.communicate()
    assert proc.returncode == EXIT_CANCELLED
    last = protocol.parse_event(out.splitlines()[-1])
    assert last["event"] == "cancelled" and last["step"] == 7  # not back at the checkpoint of step 5
    code, events = run(tmp_path, resume=True)
    assert code == EXIT_DONE and events[0]["step"] == 7
    assert (tmp_path / protocol.RESULT_FILE).read_bytes() == (reference / protocol.RESULT_FILE).read_bytes()


def test_a_run_checkpoints_by_the_clock_too_and_its_result_is_unchanged(finished, tiny_pipeline, tmp_path,
                                                                       monkeypatch):
    """`checkpoint_every` equal to the job's steps would checkpoint only at the end; with the clock's
    bound at 0 s the run checkpoints after every step (a SIGKILL loses at most one), and its numbers
    are the run's that checkpointed every 5 steps. A bound that is no number fails the run at once."""
    reference, code, _ = finished
    make_job(tmp_path, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline, checkpoint_every=20))
    monkeypatch.delenv(protocol.CHECKPOINT_S_ENV)
    assert runner.checkpoint_within_s() == 30.0  # a user's run, unset
    monkeypatch.setenv(protocol.CHECKPOINT_S_ENV, "0")
    code, events = run(tmp_path)
    assert code == EXIT_DONE
    assert [e["step"] for e in events if e["event"] == "checkpoint"] == list(range(1, 21))
    ours, theirs = (json.loads((d / protocol.RESULT_FILE).read_text()) for d in (tmp_path, reference))
    assert ours.pop("settings")["checkpoint_every"] == 20 and theirs.pop("settings")["checkpoint_every"] == 5
    assert ours == theirs
    monkeypatch.setenv(protocol.CHECKPOINT_S_ENV, "soon")
    code, events = run(tmp_path)
    assert code == EXIT_BAD_JOB and events[-1]["event"] == "error"
    assert f"{protocol.CHECKPOINT_S_ENV}='soon' is not a number of seconds" in events[-1]["message"]
    assert (tmp_path / protocol.RESULT_FILE).is_file()  # the finished run's result is still there


@pytest.fixture
def small_disk(tmp_path):
    """A real 1 MiB file system (tmpfs), unmounted after the test; skipped where mounting is not allowed."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if shutil.which("mount") is None or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)],
                                                       capture_output=True).returncode != 0:
        pytest.skip("mounting a small tmpfs needs root; test_faults' disk-full tests patch the writers instead")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=True)


def test_a_disk_filling_up_at_a_checkpoint_is_an_error_event_not_a_traceback(tiny_pipeline, small_disk):
    job_dir = small_disk / "job"
    make_job(job_dir, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline))
    stats = os.statvfs(small_disk)
    room = 48 * 1024  # the events of five steps fit, the checkpoint (about 100 kB) at step 5 does not
    with open(small_disk / "filler", "wb") as f:
        f.write(b"\0" * (stats.f_bavail * stats.f_frsize - room))
    out = io.StringIO()
    code = run_job(job_dir, stream=out)
    last = protocol.parse_event(out.getvalue().splitlines()[-1])
    assert code == EXIT_FAILED and last["event"] == "error" and last["kind"] == "DiskFull", out.getvalue()[-500:]
    assert last["step"] == 5 and "no space left on the disk of the job folder" in last["message"]
    assert not (job_dir / protocol.CHECKPOINT_FILE).exists()
    assert not [p.name for p in job_dir.iterdir() if ".tmp" in p.name]  # no half-written checkpoint left


def test_a_previews_link_out_of_the_job_folder_is_not_written_through(tiny_pipeline, tmp_path):
    job_dir, outside = tmp_path / "job", tmp_path / "outside"
    outside.mkdir()
    make_job(job_dir, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline, steps=10))
    (job_dir / protocol.PREVIEW_DIR).symlink_to(outside, target_is_directory=True)
    code, events = run(job_dir)
    assert code == EXIT_DONE
    assert list(outside.iterdir()) == []
    previews = job_dir / protocol.PREVIEW_DIR
    assert not previews.is_symlink() and (previews / "latest.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((job_dir / protocol.RESULT_FILE).read_text())["steps_done"] == 10
