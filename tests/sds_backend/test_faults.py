"""Faults around a run (#15): a second runner on a folder, Blender dying, a full disk, memory running out.
Each ends with a clear message and nothing of the job lost; none with a traceback."""
import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from PIL import Image

from sds_backend import protocol, runner
from sds_backend.jobs import make_job
from sds_backend.optimize import ModalOptimization
from sds_backend.runner import EXIT_BAD_JOB, EXIT_CANCELLED, EXIT_DONE, EXIT_FAILED
from tests.sds_backend.test_backend import QUICK, ROOT, held_run, run, tiny_settings

ENV = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def folder_bytes(job_dir: Path) -> dict:
    return {str(p.relative_to(job_dir)): p.read_bytes() for p in sorted(job_dir.rglob("*")) if p.is_file()}


def test_one_runner_per_folder_and_a_killed_runner_leaves_no_stale_lock(tiny_pipeline, tmp_path):
    make_job(tmp_path, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline))
    first = held_run(tmp_path, 6)  # past its first checkpoint (step 5), held: the folder's bytes hold still
    try:
        before = folder_bytes(tmp_path)
        assert protocol.CHECKPOINT_FILE in before and protocol.EVENTS_FILE in before
        for resume in (False, True):
            code, events = run(tmp_path, resume=resume)
            assert code == EXIT_BAD_JOB and len(events) == 1 and events[0]["kind"] == "JobFolderBusy"
            assert (f"job folder {str(tmp_path)!r} is being run by another backend (pid {first.pid}); "
                    "wait for it or cancel it") in events[0]["message"]
            assert folder_bytes(tmp_path) == before  # checkpoint, events, previews: not a byte changed
        validate = subprocess.run([sys.executable, "-m", "sds_backend", "validate", str(tmp_path)], cwd=ROOT,
                                  env=ENV, capture_output=True, text=True)
        assert validate.returncode == 0 and "job valid" in validate.stdout  # reading needs no lock
    finally:
        first.kill()  # SIGKILL: no code of the runner runs, only the OS releases its lock
        first.communicate()
    code, events = run(tmp_path)
    assert code == EXIT_DONE and events[0]["event"] == "started" and events[0]["step"] == 0
    assert protocol.read_result(tmp_path, protocol.read_job(tmp_path))["steps_done"] == 20


def test_a_lock_file_linked_out_of_the_folder_is_replaced_not_written_through(tiny_pipeline, tmp_path):
    job_dir, outside = tmp_path / "job", tmp_path / "outside.txt"
    make_job(job_dir, "a letter", "K", settings=tiny_settings(tiny_pipeline, steps=2))
    outside.write_text("keep me")
    (job_dir / protocol.LOCK_FILE).symlink_to(outside)
    assert run(job_dir)[0] == EXIT_DONE
    assert outside.read_text() == "keep me" and not (job_dir / protocol.LOCK_FILE).is_symlink()


def test_blender_dying_mid_run_checkpoints_and_exits_cleanly(tiny_pipeline, tmp_path):
    """The runner's stdout reader goes away (Blender crashed): the run stops at its next step with a
    checkpoint, as a cancel does, recorded in events.jsonl; no BrokenPipeError; Resume finishes it."""
    job_dir = tmp_path / "job"
    make_job(job_dir, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline))
    proc = held_run(job_dir, 2)
    proc.stdout.close()  # while it holds at step 2; released, it finds nobody reading at step 3's event
    (job_dir / protocol.RELEASE_FILE).touch()
    errors = proc.stderr.read()
    code = proc.wait()
    assert code == EXIT_CANCELLED and "Traceback" not in errors and "BrokenPipe" not in errors, errors
    logged = [protocol.parse_event(line) for line in (job_dir / protocol.EVENTS_FILE).read_text().splitlines()]
    assert logged[-1]["event"] == "cancelled" and logged[-1]["reason"] == "stdout closed"
    stopped = logged[-1]["step"]
    assert stopped == 3
    assert torch.load(job_dir / protocol.CHECKPOINT_FILE, weights_only=True)["step"] == stopped
    code, events = run(job_dir, resume=True)
    assert code == EXIT_DONE and events[0]["step"] == stopped


def _half_written(target, data: bytes = b"half a file") -> None:
    if isinstance(target, (str, os.PathLike)):
        Path(target).write_bytes(data)
    else:
        target.write(data)


@pytest.fixture
def disk_full_at(monkeypatch):
    """Patch a writer to write part of its file and fail with ENOSPC from step 10 on."""
    def install(writer: str):
        if writer == "checkpoint":
            real_save = torch.save

            def save(obj, f, *args, **kwargs):
                if obj["step"] < 10:
                    return real_save(obj, f, *args, **kwargs)
                _half_written(f)
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

            monkeypatch.setattr(torch, "save", save)
        else:  # the preview strip, first written at step 10
            def save(image, fp, *args, **kwargs):
                _half_written(fp)
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

            monkeypatch.setattr(Image.Image, "save", save)
    return install


@pytest.mark.parametrize("writer", ["checkpoint", "preview"])
def test_a_full_disk_says_so_and_keeps_the_last_checkpoint(tiny_pipeline, tmp_path, disk_full_at, writer):
    make_job(tmp_path, "a letter", "K", settings=tiny_settings(tiny_pipeline))
    kept, out = {}, []

    class Stream:  # keeps the checkpoint's bytes as its event for step 5 goes out
        def write(self, text):
            if '"event": "checkpoint"' in text and '"step": 5,' in text:
                kept["bytes"] = (tmp_path / protocol.CHECKPOINT_FILE).read_bytes()
            out.append(text)

        def flush(self):
            pass

    disk_full_at(writer)
    code = runner.run_job(tmp_path, stream=Stream())
    last = protocol.parse_event("".join(out).splitlines()[-1])
    assert code == EXIT_FAILED and last["kind"] == "DiskFull"
    assert (f"no space left on the disk of the job folder ({str(tmp_path)!r}" in last["message"]
            and "free some space and press Resume / run again" in last["message"])
    assert not [p.name for p in tmp_path.rglob("*") if ".tmp" in p.name]
    assert (tmp_path / protocol.CHECKPOINT_FILE).read_bytes() == kept["bytes"]
    assert torch.load(tmp_path / protocol.CHECKPOINT_FILE, weights_only=True)["step"] == 5


@pytest.mark.parametrize("exhausted", [
    MemoryError(),
    RuntimeError("[enforce fail at alloc_cpu.cpp:117] data. DefaultCPUAllocator: can't allocate memory: you tried "
                 "to allocate 9663676416 bytes. Error code 12 (Cannot allocate memory)"),
    RuntimeError("[enforce fail at C:\\actions-runner\\_work\\pytorch\\c10\\core\\impl\\alloc_cpu.cpp:72] data. "
                 "DefaultCPUAllocator: not enough memory: you tried to allocate 9663676416 bytes."),
], ids=["MemoryError", "torch-linux", "torch-windows"])
def test_out_of_cpu_memory_says_what_to_lower(tiny_pipeline, tmp_path, monkeypatch, exhausted):
    make_job(tmp_path, "a letter", "K", settings=tiny_settings(tiny_pipeline))
    original = ModalOptimization.losses

    def losses(self):
        if self.step == 7:
            raise exhausted
        return original(self)

    monkeypatch.setattr(ModalOptimization, "losses", losses)
    code, events = run(tmp_path)
    assert code == EXIT_FAILED and events[-1]["kind"] == "OutOfMemory" and events[-1]["step"] == 7
    message = events[-1]["message"]
    assert "out of memory (RAM) at step 7" in message and f"lower frames per loop (now {QUICK['frames']})" in message
    assert "resolution" in message


def test_out_of_memory_while_loading_the_model_and_other_errors(tiny_pipeline, tmp_path, monkeypatch):
    make_job(tmp_path, "a letter", "K", settings=tiny_settings(tiny_pipeline))

    def build_prior(job, device, dtype):
        raise MemoryError()

    monkeypatch.setattr(runner, "build_prior", build_prior)
    code, events = run(tmp_path)
    assert code == EXIT_FAILED and "out of memory (RAM) before the first step" in events[-1]["message"]

    def broken(job, device, dtype):
        raise RuntimeError("a bug, not a fault")

    monkeypatch.setattr(runner, "build_prior", broken)
    with pytest.raises(RuntimeError, match="a bug"):  # only memory running out is answered as such
        run(tmp_path)
