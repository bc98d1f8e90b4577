"""Animate from Prompt sent to a Ray cluster (#14): with the preference set to a local cluster's
address, the job runs as a Ray task (`python -m sds_backend remote`) and its result is applied
exactly as a run on this machine applies it (the tiny prior on the CPU, one thread each); a title's
glyphs run as a task each, one after another."""
import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from sds_backend import protocol
from sds_backend.batch.loopback import LOOPBACK_ENV, descendants, off_loopback, tcp_sockets
from sds_backend.batch.remote import RELAY_FILE
from tests.blender import harness
from tests.blender.test_prompt import (CAPTION, STEPS, assert_plays_the_backends_frames, modal_letter, prefs,
                                       scene_state, tasks)
from tests.blender.test_prompt_title import FRAMES, assert_every_glyph_plays_its_own_result, modal_title
from tests.blender.test_prompt_title import STEPS as TITLE_STEPS

RAY = Path(sys.executable).with_name("ray")  # requirements-cluster.txt's CLI, in the backend's Python


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def answers(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), 1).close()
    except OSError:
        return False
    return True


def written(folder: str) -> int:
    """The bytes under Ray's temp folder: its logs and session files grow as each daemon comes up."""
    total = 0
    for path in Path(folder).rglob("*"):
        with contextlib.suppress(OSError):  # a file Ray renamed or removed meanwhile
            total += path.stat().st_size if path.is_file() else 0
    return total


@pytest.fixture(scope="module")
def ray_head():
    """A head node of 2 CPUs on free ports, owned by this module: started in a session of its own
    (`--block` keeps `ray start` in front of its daemons), stopped with that session. On 127.0.0.1
    only (its sockets checked), with a token of its own, which Blender's `remote` reads through
    RAY_AUTH_TOKEN_PATH: no token an earlier cluster left in ~/.ray is needed."""
    port = free_port()
    temp = tempfile.mkdtemp(prefix="ray-")  # short: Ray's socket paths must fit in 107 bytes
    subprocess.run([str(RAY), "get-auth-token", "--generate"], env={**os.environ, "HOME": temp}, check=True,
                   capture_output=True)
    token = {"RAY_AUTH_TOKEN_PATH": str(Path(temp) / ".ray" / "auth_token")}
    previous = os.environ.get("RAY_AUTH_TOKEN_PATH")
    os.environ.update(token)  # for the clients Blender starts
    log = open(Path(temp) / "ray-start.log", "w")  # a file: a pipe nobody reads would fill and block it
    head = subprocess.Popen(
        [str(RAY), "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false", "--block",
         f"--dashboard-agent-listen-port={free_port()}",
         f"--temp-dir={temp}", "--disable-usage-stats"],
        stdout=subprocess.DEVNULL, stderr=log, start_new_session=True, env={**os.environ, **LOOPBACK_ENV, **token})
    try:
        seen, since = written(temp), time.monotonic()
        while not answers(port):
            assert head.poll() is None, f"ray start failed: {log.name}: {Path(log.name).read_text()}"
            if written(temp) != seen:
                seen, since = written(temp), time.monotonic()
            assert time.monotonic() - since < harness.STALL_S, \
                f"the Ray head wrote nothing for {harness.STALL_S:.0f} s and does not answer: {temp}"
            time.sleep(0.2)
        assert off_loopback(tcp_sockets(descendants(head.pid))) == []
        yield f"127.0.0.1:{port}"
    finally:
        if previous is None:
            os.environ.pop("RAY_AUTH_TOKEN_PATH")
        else:
            os.environ["RAY_AUTH_TOKEN_PATH"] = previous
        head.terminate()  # `ray start --block` stops its daemons (in a second; SIGTERM to them all takes 40)
        try:
            head.wait(timeout=60)
        finally:
            with contextlib.suppress(ProcessLookupError):  # whatever it left behind; usually nothing
                os.killpg(head.pid, signal.SIGKILL)
            head.wait()
            log.close()
            shutil.rmtree(temp, ignore_errors=True)


@pytest.fixture
def sockets_seen():
    """Every TCP socket held while the test runs by this process's descendants (the head's daemons
    and workers, the clients Blender starts, their runners), sampled every 0.2 s."""
    seen, stop = {}, threading.Event()

    def sample():
        while not stop.is_set():
            seen.update({s[:3]: s for s in tcp_sockets(descendants(os.getpid()))})
            stop.wait(0.2)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    yield seen
    stop.set()
    sampler.join()


def learned(job_dir) -> dict:
    result = json.loads((Path(job_dir) / protocol.RESULT_FILE).read_text())
    return {k: result[k] for k in ("amplitudes", "phases", "base_outline", "frames", "steps_done")}


def test_animate_from_prompt_on_a_ray_cluster_applies_what_a_local_run_does(bpy, prefs, tasks, ray_head,
                                                                            monkeypatch, sockets_seen):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # as a Ray task's runner: the same sums, bit for bit
    here = modal_letter(bpy)
    assert bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, seed=3) == {'FINISHED'}
    local = tasks.job_of(here)
    assert local.status == tasks.DONE and "remote" not in local.process.argv  # no address: as before

    prefs.ray_address = ray_head
    try:
        there = modal_letter(bpy)
        assert bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, seed=3) == {'FINISHED'}
    finally:
        prefs.ray_address = ""
    job = tasks.job_of(there)
    assert job.status == tasks.DONE, job.message
    assert job.process.argv[-5:] == ["remote", "--ray", ray_head, "run", str(job.job_dir)]
    assert job.step == STEPS and job.checkpoint_step is not None  # the runner's events reached Blender
    relayed = (job.job_dir / RELAY_FILE).read_text().splitlines()
    assert relayed == (job.job_dir / protocol.EVENTS_FILE).read_text().splitlines()
    # the client Blender started talked to the cluster, and it and every Ray socket stayed on 127.0.0.1
    assert any(f"pid={job.process.process.pid}," in s[3] for s in sockets_seen.values()), sockets_seen
    assert off_loopback(sockets_seen.values()) == []

    assert learned(job.job_dir) == learned(local.job_dir)
    assert_plays_the_backends_frames(bpy, there, job.job_dir)
    mine, theirs = scene_state(there), scene_state(here)
    record, their_record = mine.pop("record"), theirs.pop("record")
    assert record[:1] + record[2:] == their_record[:1] + their_record[2:]  # all but the job folder
    assert mine == theirs


def test_a_title_on_a_ray_cluster_runs_a_task_per_glyph_one_after_another(bpy, extension, prefs, tasks, ray_head,
                                                                          monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    title, glyphs = modal_title(bpy, extension, body="KB")  # two: enough for one after another
    prefs.ray_address = ray_head
    try:
        assert bpy.ops.mkt.animate_title_from_prompt(caption=CAPTION, steps=TITLE_STEPS, seed=3, frames=FRAMES) == \
            {'FINISHED'}
    finally:
        prefs.ray_address = ""
    run = tasks.title_job_of(title)
    assert run.status == tasks.DONE, run.message
    first, second = run.jobs
    assert first.process is not second.process  # a process, and a task, of its own each
    assert [job.process.argv[-5:] for job in run.jobs] == \
        [["remote", "--ray", ray_head, "run", str(job.job_dir)] for job in run.jobs]
    assert_every_glyph_plays_its_own_result(bpy, tasks, glyphs, run, seed=3)
