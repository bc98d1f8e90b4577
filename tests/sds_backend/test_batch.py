"""Batches (#14) with the tiny prior: a 6-job batch on a local Ray cluster (2 CPUs, shared by the
module) and on the local pool, a lost worker and a killed runner resumed, a broken job failing
alone, Ctrl-C leaving every job resumable, re-runs skipping what is done; and bad input."""
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from PIL import Image

from sds_backend import protocol
from sds_backend.__main__ import main
from sds_backend.batch.execute import run_batch_job
from sds_backend.batch.loopback import descendants, off_loopback, stay_on_loopback, tcp_sockets
from sds_backend.batch.sheet import CELL, LABEL
from sds_backend.batch.spec import BATCH_FILE, BATCH_VERSION, prepare_jobs, read_batch
from tests import waits
from tests.sds_backend.test_backend import ROOT
from tests.sds_backend.test_faults import ENV, folder_bytes

FRAMES = 8
SPEC = """
faces = ["dejavu_sans"]
characters = "K"
captions = ["a letter kicking a ball", "a jelly letter wobbling"]
steps = [{steps}]
[settings]
frames = {frames}
motion_only_steps = 6
preview_every = 6
checkpoint_every = 3
learning_rates = {{motion_warmup = 3, shape_warmup = 3}}
prior = {{kind = "modelscope", model = "{model}"}}
{variants}
"""
VARIANTS = """
[variants.full]
[variants.global_only]
basis_options = {global_only = true}
[variants.frozen_shape]
frozen_shape = true
"""


def write_spec(path: Path, pipeline, steps=12, variants=VARIANTS, frames=FRAMES) -> Path:
    path.write_text(SPEC.format(steps=steps, frames=frames, model=pipeline, variants=variants))
    return path


def batch(*args, env=ENV, **popen) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sds_backend", "batch", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def finish(proc: subprocess.Popen, watch=()) -> tuple[int, str, str]:
    """Its exit code and output, once it ends; a failure once it has stalled (`waits`): nothing
    printed, no CPU time spent, nothing changed under `watch` (the folders its jobs write)."""
    out, err = waits.communicate(proc, watch=watch)
    return proc.returncode, out, err


def new_batch(spec: Path, out: Path) -> list:
    code, stdout, stderr = finish(batch("new", spec, out))
    assert code == 0, stderr
    return read_batch(out)


def events(job_dir: Path) -> list[dict]:
    return [protocol.parse_event(line) for line in (job_dir / protocol.EVENTS_FILE).read_text().splitlines()]


def wait_for_step(job_dir: Path, step: int, proc: subprocess.Popen) -> int:
    """Until the job's runner has logged `step`; the runner's pid (it holds backend.lock)."""
    while proc.poll() is None:
        if (job_dir / protocol.EVENTS_FILE).exists() and any(
                e and e["event"] == "step" and e["step"] >= step for e in events(job_dir)):
            return int((job_dir / protocol.LOCK_FILE).read_text())
        time.sleep(0.02)
    raise AssertionError(f"the batch ended (exit {proc.returncode}) before {job_dir.name} reached step {step}: "
                         f"{proc.stderr.read()}")


def parent_pid(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[1])


def results(out: Path) -> dict:
    """Every job's learned drive and outlines, by folder."""
    keys = ("amplitudes", "phases", "base_outline", "frames")
    return {job.folder: {k: json.loads((out / job.folder / protocol.RESULT_FILE).read_text())[k] for k in keys}
            for job in read_batch(out)}


def is_free(job_dir: Path) -> bool:
    try:
        protocol.lock_job_folder(job_dir).close()
    except protocol.JobFolderBusy:
        return False
    return True


@pytest.fixture(scope="module")
def ray_address():
    """One local Ray cluster for the module (it takes seconds to start on 2 cores), owned by this process:
    a new one ("local") even where `ray start` runs another (the Blender tests' head, in make test's
    other lane), which ray.init would otherwise join. On 127.0.0.1 only: Ray is imported here, after
    stay_on_loopback (requirements-cluster.txt, which `make test` installs)."""
    stay_on_loopback()
    import ray
    context = ray.init(address="local", num_cpus=2, include_dashboard=False, object_store_memory=80 * 1024 ** 2,
                       logging_level="ERROR", log_to_driver=False)
    yield context.address_info["gcs_address"]
    ray.shutdown()


@pytest.fixture(scope="module")
def spec(tiny_pipeline, tmp_path_factory) -> Path:
    return write_spec(tmp_path_factory.mktemp("spec") / "batch.toml", tiny_pipeline)


def job_named(out: Path, caption_start: str, variant: str) -> Path:
    return out / next(j.folder for j in read_batch(out) if j.caption.startswith(caption_start) and j.variant == variant)


@pytest.fixture(scope="module")
def expanded(spec, tmp_path_factory) -> Path:
    """The spec's 6 job folders, not run: each pool runs a copy."""
    out = tmp_path_factory.mktemp("expanded") / "batch"
    new_batch(spec, out)
    return out


@pytest.fixture(scope="module")
def ray_batch(ray_address, expanded, tmp_path_factory):
    """The 6-job batch on Ray; mid-run the Ray worker running one job is SIGKILLed."""
    out = tmp_path_factory.mktemp("ray-batch") / "batch"
    shutil.copytree(expanded, out)
    victim = job_named(out, "a letter kicking", "full")
    proc = batch("run", out, "--ray", ray_address)
    runner = wait_for_step(victim, 4, proc)  # past its checkpoint at step 3
    sockets = tcp_sockets(descendants(os.getpid()))  # the cluster's, the driver's and the workers' at work
    worker = parent_pid(runner)
    assert "ray" in Path(f"/proc/{worker}/cmdline").read_text()
    os.kill(worker, signal.SIGKILL)
    code, stdout, stderr = finish(proc)
    return out, victim, code, stdout, stderr, sockets


def test_every_socket_of_the_tests_ray_cluster_and_batch_is_on_loopback(ray_batch, ray_address):
    sockets = ray_batch[-1]
    port = ray_address.rpartition(":")[2]
    assert any(state == "LISTEN" and local.endswith(f":{port}") for state, local, _, _ in sockets), sockets
    assert any(state == "ESTAB" for state, *_ in sockets)  # the driver and the workers talking to the head
    assert off_loopback(sockets) == []


def test_a_six_job_batch_on_ray_writes_contact_sheets_and_metrics(ray_batch):
    out, _, code, stdout, stderr, _ = ray_batch
    assert code == 0, stderr
    jobs = read_batch(out)
    assert len(jobs) == 6 and "6/6 done, 0 failed" in stderr
    for job in jobs:
        protocol.read_result(out / job.folder, protocol.read_job(out / job.folder))
    sheets = sorted((out / "contact_sheet").iterdir())
    assert [p.suffix for p in sheets] == [".gif", ".png", ".gif", ".png"]  # one of each per caption
    row = CELL + LABEL
    for gif in sheets[0::2]:
        with Image.open(gif) as image:
            assert image.n_frames == FRAMES and image.size == (2 * CELL, 2 * row)  # 3 jobs in a 2×2 grid
    for png in sheets[1::2]:
        with Image.open(png) as image:
            strip = image.convert("L")
        assert strip.size == (FRAMES * CELL, 3 * row)  # a row of frames per job
        darkest = [strip.crop((0, r * row, CELL, r * row + CELL)).getextrema()[0] for r in range(3)]
        assert max(darkest) < 64  # every job's letter is drawn, not a blank cell
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["folder"] for r in rows) == sorted(j.folder for j in jobs)
    assert all(0 <= float(r["Articulated (% of radius)"]) for r in rows)
    with open(out / "metrics_by_variant.csv") as f:
        means = {r["variant"]: r for r in csv.DictReader(f)}
    assert list(means) == ["full", "global_only", "frozen_shape"] and all(m["jobs"] == "2" for m in means.values())
    mine = [float(r["Articulated (% of radius)"]) for r in rows if r["variant"] == "global_only"]
    assert float(means["global_only"]["Articulated (% of radius)"]) == pytest.approx(sum(mine) / 2)
    assert "| variant | jobs | Global ↓ | Articulated ↑" in stdout
    assert "# Means per variant" in (out / "metrics.md").read_text()


def test_a_lost_ray_worker_is_retried_and_resumes_from_the_checkpoint(ray_batch):
    out, victim, code, _, stderr, _ = ray_batch
    started = [e for e in events(victim) if e["event"] == "started"]
    assert len(started) == 2 and started[0]["step"] == 0 and not started[0]["resumed"]
    assert started[1]["resumed"] and started[1]["step"] >= 3  # not from step 0
    assert f"done: {victim.name} (resumed from step {started[1]['step']})" in stderr


def test_rerunning_skips_what_is_done_and_reexpanding_keeps_it(ray_batch, ray_address, spec):
    out = ray_batch[0]
    before = {job.folder: folder_bytes(out / job.folder) for job in read_batch(out)}
    code, stdout, stderr = finish(batch("new", spec, out))
    assert code == 0 and "6 jobs" in stdout and "(6 kept as they were)" in stdout
    code, _, stderr = finish(batch("run", out, "--ray", ray_address))
    assert code == 0 and "6 jobs, 6 already done, 0 to run" in stderr
    after = {job.folder: folder_bytes(out / job.folder) for job in read_batch(out)}
    assert after == before  # no job ran again: events, checkpoints, results untouched
    text = spec.read_text()
    try:  # the smallest change of a setting: refused, every finished job kept byte for byte
        spec.write_text(text.replace("preview_every = 6", "preview_every = 5"))
        code, _, stderr = finish(batch("new", spec, out))
    finally:
        spec.write_text(text)
    assert code == 2 and "changes the settings of 6 job(s) that have run" in stderr
    assert {job.folder: folder_bytes(out / job.folder) for job in read_batch(out)} == before


def test_the_local_pool_gives_the_same_results_and_a_killed_runner_resumes(ray_batch, expanded, tmp_path):
    """Each job run once uninterrupted and once killed (here the runner itself) gives one result."""
    tmp_path = tmp_path / "batch"
    shutil.copytree(expanded, tmp_path)
    victim = job_named(tmp_path, "a jelly letter", "global_only")
    proc = batch("run", tmp_path, "--workers", 2, "--cpus-per-job", 1)
    os.kill(wait_for_step(victim, 4, proc), signal.SIGKILL)
    code, _, stderr = finish(proc)
    assert code == 0, stderr
    started = [e for e in events(victim) if e["event"] == "started"]
    assert len(started) == 2 and started[1]["resumed"] and started[1]["step"] >= 3
    assert results(tmp_path) == results(ray_batch[0])


@pytest.fixture(scope="module")
def cancelled_batch(ray_address, tiny_pipeline, tmp_path_factory):
    """A batch of a good job and one whose model is missing, stopped by Ctrl-C once the good one has
    a checkpoint, then run again."""
    out = tmp_path_factory.mktemp("cancelled")
    variants = '[variants.full]\n[variants.no_model]\nprior = {model = "/nonexistent/model"}\n'
    spec = write_spec(out / "spec.toml", tiny_pipeline, steps=24, variants=variants)
    spec.write_text(spec.read_text().replace('captions = ["a letter kicking a ball", "a jelly letter wobbling"]',
                                             'captions = ["a letter kicking a ball"]'))
    new_batch(spec, out / "batch")
    out = out / "batch"
    proc = batch("run", out, "--ray", ray_address)
    wait_for_step(job_named(out, "a letter", "full"), 4, proc)
    proc.send_signal(signal.SIGINT)
    first = finish(proc)
    state = {job.folder: ((out / job.folder / protocol.RESULT_FILE).exists(), is_free(out / job.folder),
                          (out / job.folder / protocol.CHECKPOINT_FILE).exists()) for job in read_batch(out)}
    second = finish(batch("run", out, "--ray", ray_address))
    return out, first, state, second


def test_ctrl_c_stops_the_batch_and_leaves_every_job_resumable(cancelled_batch):
    out, (code, _, stderr), state, (again, _, stderr_again) = cancelled_batch
    assert code == 3 and "cancelled:" in stderr and "each resumable" in stderr, stderr
    assert not any(result for result, _, _ in state.values())  # nothing half-finished claims to be done
    assert all(free for _, free, _ in state.values())  # no runner left behind
    full = job_named(out, "a letter", "full")
    assert state[full.name][2]  # it had passed step 3: its checkpoint is there
    started = [e for e in events(full) if e["event"] == "started"]
    assert started[-1]["resumed"] and started[-1]["step"] >= 3
    assert f"done: {full.name} (resumed from step {started[-1]['step']})" in stderr_again


def test_a_broken_job_fails_alone_with_its_message(cancelled_batch):
    out, _, _, (code, _, stderr) = cancelled_batch
    broken = job_named(out, "a letter", "no_model").name
    assert code == 1 and "1/2 done, 1 failed" in stderr, stderr
    line = next(line for line in stderr.splitlines() if line.startswith(f"failed: {broken}: "))
    assert "/nonexistent/model" in line
    job_dir = job_named(out, "a letter", "full")
    protocol.read_result(job_dir, protocol.read_job(job_dir))
    assert "no_model" not in (out / "metrics_by_variant.csv").read_text()
    assert broken in (out / "metrics.md").read_text().split("# Failed")[1]


# -- one job from Blender: `remote` -------------------------------------------------------------
def remote(address, command, job_dir) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sds_backend", "remote", "--ray", address, command, str(job_dir)],
                            cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def relayed_until(proc: subprocess.Popen, done) -> list[dict]:
    """The events `remote` prints, read as they come, until `done(event)` (then it is still running)."""
    seen = []
    for line in proc.stdout:
        seen.append(protocol.parse_event(line))
        if done(seen[-1]):
            assert proc.poll() is None, "the event arrived only after the job ended"
            return seen
    raise AssertionError(f"remote ended (exit {proc.wait()}) without that event: {seen} {proc.stderr.read()}")


def learned(job_dir: Path) -> dict:
    result = json.loads((job_dir / protocol.RESULT_FILE).read_text())
    return {k: result[k] for k in ("amplitudes", "phases", "base_outline", "frames")}


@pytest.fixture(scope="module")
def local_result(expanded, tmp_path_factory) -> tuple[Path, dict]:
    """A job of the batch, its folder written but not run, and its result run here as the local pool
    runs it (1 CPU)."""
    copy = shutil.copytree(expanded, tmp_path_factory.mktemp("prepared") / "batch")
    source = job_named(copy, "a letter kicking", "full")
    prepare_jobs(copy, [source.name])
    local = tmp_path_factory.mktemp("local") / source.name
    shutil.copytree(source, local)
    assert run_batch_job(local, local / "no-cancel", cpus=1)["status"] == "done"
    return source, learned(local)


@pytest.fixture(scope="module")
def remote_runs(ray_address, local_result, tmp_path_factory):
    """The same job through `remote`: run, SIGTERM once past its checkpoint, then resume."""
    source, _ = local_result
    job_dir = shutil.copytree(source, tmp_path_factory.mktemp("remote") / source.name)
    proc = remote(ray_address, "run", job_dir)
    live = relayed_until(proc, lambda e: e["event"] == "step" and e["step"] >= 4)  # past its checkpoint at 3
    runner = int((job_dir / protocol.LOCK_FILE).read_text())
    proc.send_signal(signal.SIGTERM)
    out = proc.stdout.read()  # from the same buffer as the lines read so far (communicate would skip it)
    err, code = proc.stderr.read(), proc.wait()
    stopped = (code, live + [protocol.parse_event(line) for line in out.splitlines()], err)
    state = (is_free(job_dir), Path(f"/proc/{runner}").exists(), (job_dir / protocol.RESULT_FILE).exists())
    code, out, err = finish(remote(ray_address, "resume", job_dir), watch=[job_dir])
    return job_dir, stopped, state, (code, [protocol.parse_event(line) for line in out.splitlines()], err)


def test_remote_relays_the_runners_events_live_and_gives_the_local_result(remote_runs, local_result):
    job_dir, (_, first, _), _, (code, second, err) = remote_runs
    assert code == 0, err
    assert first[0]["event"] == "started" and not first[0]["resumed"]
    assert second[0]["event"] == "started" and second[0]["resumed"] and second[0]["step"] >= 3
    assert second[-1]["event"] == "done"
    assert first + second == events(job_dir)  # every event the runner printed, once, in order
    assert learned(job_dir) == local_result[1]


def test_sigterm_to_remote_stops_its_ray_task_and_leaves_the_job_resumable(remote_runs):
    job_dir, (code, first, err), (free, runner_alive, has_result), _ = remote_runs
    assert code == 3, err
    assert first[-1]["event"] == "cancelled" and first[-1]["step"] >= 4
    assert free and not runner_alive and not has_result  # no runner left on the cluster, nothing half-done


def test_remote_to_an_unreachable_address_fails_at_once_with_an_error_event(one_job, capsys):
    (job,) = read_batch(one_job)
    import socket
    with socket.socket() as unused:
        unused.bind(("127.0.0.1", 0))
        port = unused.getsockname()[1]
    assert main(["remote", "--ray", f"127.0.0.1:{port}", "run", str(one_job / job.folder)]) == 2
    event = protocol.parse_event(capsys.readouterr().out)
    assert event["event"] == "error" and f"no Ray cluster answers at 127.0.0.1:{port}" in event["message"]


def test_a_hang_up_stops_a_local_batch_at_the_step_it_is_at_and_it_resumes_from_there(tiny_pipeline, tmp_path):
    """SIGHUP to `batch run` (its terminal or SSH session closed) while its job is held at step 4, one
    past its periodic checkpoint at 3: the batch ends cancelled, the job checkpointed step 4 itself,
    and running the batch again resumes it from step 4 to the end."""
    spec = write_spec(tmp_path / "spec.toml", tiny_pipeline, steps=8, variants="")
    spec.write_text(spec.read_text().replace(', "a jelly letter wobbling"', ""))
    (job,) = new_batch(spec, tmp_path / "out")
    job_dir = tmp_path / "out" / job.folder
    proc = batch("run", tmp_path / "out", "--workers", 1, env={**ENV, protocol.HOLD_ENV: "4"})
    wait_for_step(job_dir, 4, proc)
    proc.send_signal(signal.SIGHUP)
    code, _, stderr = finish(proc, watch=[job_dir])
    assert code == 3 and "each resumable" in stderr, stderr
    assert [(e["event"], e["step"]) for e in events(job_dir)][-1] == ("cancelled", 4)
    code, _, stderr = finish(batch("run", tmp_path / "out", "--workers", 1), watch=[job_dir])
    started = [e for e in events(job_dir) if e["event"] == "started"]
    assert code == 0 and started[-1]["resumed"] and started[-1]["step"] == 4, stderr
    assert protocol.read_result(job_dir, protocol.read_job(job_dir))["steps_done"] == 8


# -- bad input ----------------------------------------------------------------------------------
@pytest.fixture
def one_job(tiny_pipeline, tmp_path) -> Path:
    """A batch of one job, its folder written (`batch prepare`), not run."""
    spec = write_spec(tmp_path / "spec.toml", tiny_pipeline, steps=2, variants="")
    spec.write_text(spec.read_text().replace(', "a jelly letter wobbling"', ""))
    assert main(["batch", "new", str(spec), str(tmp_path / "out")]) == 0
    assert main(["batch", "prepare", str(tmp_path / "out")]) == 0
    return tmp_path / "out"


@pytest.mark.parametrize("edit, message", [
    (('"dejavu_sans"', '"dejavu_snas"'), "faces[0] 'dejavu_snas' is neither a bundled typeface (dejavu_sans, "),
    (("[variants.full]", "[variants.full]\nstepz = 3"), "variants.full (with settings): unknown setting 'stepz'; "
                                                       "settings holds a_max, basis_options"),
    (("frames = 8", "frames = 8\nseed = 1"), "settings sets 'seed', which the spec's seed list gives every job"),
    (('characters = "K"', 'characters = "K"\nfonts = []'), "unknown spec key 'fonts'"),
])
def test_a_bad_spec_says_what_is_wrong_and_writes_nothing(tiny_pipeline, tmp_path, capsys, edit, message):
    spec = write_spec(tmp_path / "spec.toml", tiny_pipeline)
    spec.write_text(spec.read_text().replace(*edit))
    assert main(["batch", "new", str(spec), str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_an_unreachable_ray_address_is_refused_at_once(one_job, capsys):
    import socket
    with socket.socket() as unused:  # a port nothing listens on
        unused.bind(("127.0.0.1", 0))
        port = unused.getsockname()[1]
    assert main(["batch", "run", str(one_job), "--ray", f"127.0.0.1:{port}"]) == 2
    assert (f"no Ray cluster answers at 127.0.0.1:{port} (Connection refused); start one with `ray start --head`"
            in capsys.readouterr().err)
    assert main(["batch", "run", str(one_job), "--ray", "head-node"]) == 2
    assert "is not HOST:PORT" in capsys.readouterr().err
    with socket.create_server(("127.0.0.1", 0)) as server:  # a web server's port, say: ray.init would wait
        threading.Thread(target=lambda: server.accept()[0].sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n"),
                         daemon=True).start()
        address = f"127.0.0.1:{server.getsockname()[1]}"
        assert main(["batch", "run", str(one_job), "--ray", address]) == 2
    assert f"something answers at {address}, but not a Ray cluster" in capsys.readouterr().err


def test_without_ray_installed_ray_says_how_to_install_it(one_job, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    assert main(["batch", "run", str(one_job), "--ray", "auto"]) == 2
    assert "pip install -r requirements-cluster.txt" in capsys.readouterr().err


def test_a_job_folder_of_a_newer_protocol_fails_alone_and_a_newer_batch_is_refused(one_job, capsys):
    (job,) = read_batch(one_job)
    data = json.loads((one_job / job.folder / protocol.JOB_FILE).read_text())
    (one_job / job.folder / protocol.JOB_FILE).write_text(json.dumps({**data, "protocol": 2}))
    assert main(["batch", "run", str(one_job), "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert (f"failed: {job.folder}: the job was written for protocol 2, this backend speaks 1; update the backend"
            in err)
    listing = json.loads((one_job / BATCH_FILE).read_text())
    (one_job / BATCH_FILE).write_text(json.dumps({**listing, "batch": BATCH_VERSION + 1}))
    assert main(["batch", "run", str(one_job)]) == 2
    assert (f"was written for batch version {BATCH_VERSION + 1}, this backend reads {BATCH_VERSION}; update the "
            "backend") in capsys.readouterr().err
