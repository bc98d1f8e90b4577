"""Ray as a new user meets it (#25): the README's single-machine recipe run as written in a fresh home
folder (no token left by an earlier cluster), every socket of it on 127.0.0.1, stopped by its own PID;
a client without the token told where the token goes; a server that speaks HTTP/2 but never lets a
client join refused within a bound."""
import contextlib
import os
import re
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
from sds_backend.batch.loopback import descendants, off_loopback, tcp_sockets
from sds_backend.batch.pools import HTTP2_SETTINGS
from sds_backend.batch.spec import read_batch
from tests import waits
from tests.sds_backend.test_backend import ROOT
from tests.sds_backend.test_batch import write_spec
from tests.sds_backend.test_faults import ENV


def readme_recipe() -> str:
    """The README's `sh` block that starts a cluster of this machine only."""
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```sh\n(.*?)```", readme, re.S)
    (recipe,) = [b for b in blocks if "export RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0" in b]
    return recipe


def started_at(pid: int) -> str | None:
    """A process's start time (clock ticks since boot), None when it has ended: with its pid, it names
    one process, never a later one given the same pid."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[19]
    except OSError:
        return None


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_the_readmes_single_machine_cluster_works_as_written_on_loopback_only(tiny_pipeline, tmp_path):
    work, home, stranger = tmp_path / "work", tmp_path / "home", tmp_path / "stranger"
    for folder in (work, home, stranger):
        folder.mkdir()
    (work / ".venv").symlink_to(ROOT / ".venv")
    spec = write_spec(tmp_path / "alphabet.toml", tiny_pipeline, steps=2, variants="")
    spec.write_text(spec.read_text().replace(', "a jelly letter wobbling"', ""))
    env = {**ENV, "HOME": str(home), "PYTHONPATH": str(ROOT), "TMPDIR": tempfile.mkdtemp(prefix="ray-")}
    env.pop("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", None)  # the recipe sets it, nothing before it
    subprocess.run([sys.executable, "-m", "sds_backend", "batch", "new", str(spec), "batches/alphabet"], cwd=work,
                   env=env, check=True, capture_output=True)
    (job,) = read_batch(work / "batches/alphabet")
    port = free_port()
    recipe = readme_recipe().replace("6379", str(port))
    # one probe before the head is stopped: a client with no token (another home) is told where it goes
    probe = (f"HOME={stranger} .venv/bin/python -m sds_backend remote --ray 127.0.0.1:{port} run "
             f"batches/alphabet/{job.folder} > stranger.out 2> stranger.err || true\n")
    recipe = recipe.replace("kill $HEAD_PID", probe + "kill $HEAD_PID")
    assert not (home / ".ray").exists()
    shell = subprocess.Popen(["bash", "-c", recipe], cwd=work, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    seen: dict = {}
    pids: dict = {}  # pid → its start time

    def watch():  # every TCP socket the recipe's processes hold, while they run
        while shell.poll() is None:
            mine = descendants(shell.pid)
            pids.update({pid: started_at(pid) for pid in mine if pid not in pids})
            with_pids = tcp_sockets(mine)
            seen.update({(s[1], s[2]): s for s in with_pids})
            time.sleep(0.2)

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        out, err = waits.communicate(shell)
    finally:
        watcher.join()
        left = [p for p, start in pids.items() if p != shell.pid and start is not None and started_at(p) == start]
        for pid in left:  # a recipe that broke off before its kill: its head must not outlive the test
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    assert "1/1 done, 0 failed" in err, f"{out}\n{err}\n{(work / 'ray-head.log').read_text()}"
    assert (home / ".ray" / "auth_token").is_file()
    assert protocol.read_result(work / "batches/alphabet" / job.folder,
                                protocol.read_job(work / "batches/alphabet" / job.folder))["steps_done"] == 2
    sockets = list(seen.values())
    assert any(s[0] == "LISTEN" and s[1].endswith(f":{port}") for s in sockets), sockets
    assert off_loopback(sockets) == []
    stranger_events = [protocol.parse_event(line) for line in (work / "stranger.out").read_text().splitlines()]
    assert stranger_events and all(stranger_events), (work / "stranger.out").read_text()  # events only
    assert stranger_events[-1]["event"] == "error" and "token" in stranger_events[-1]["message"]
    assert "ray start --head" not in stranger_events[-1]["message"]
    assert left == [], "the recipe's kill left processes of its head running"


@pytest.fixture
def silent_http2_server():
    """A loopback listener that answers HTTP/2's preface with a SETTINGS frame, then says nothing."""
    server = socket.create_server(("127.0.0.1", 0))
    held = []

    def serve():
        while True:
            try:
                connection, _ = server.accept()
            except OSError:  # closed: the test is over
                return
            held.append(connection)
            connection.recv(4096)
            connection.sendall(bytes([0, 0, 0, HTTP2_SETTINGS, 0, 0, 0, 0, 0]))

    threading.Thread(target=serve, daemon=True).start()
    yield f"127.0.0.1:{server.getsockname()[1]}"
    server.close()
    for connection in held:
        connection.close()


def test_a_server_that_never_lets_ray_join_is_given_up_on_with_a_clear_message(silent_http2_server, tiny_pipeline,
                                                                            tmp_path):
    spec = write_spec(tmp_path / "spec.toml", tiny_pipeline, steps=2, variants="")
    spec.write_text(spec.read_text().replace(', "a jelly letter wobbling"', ""))
    env = {**ENV, "MKT_RAY_JOIN_TIMEOUT_S": "5"}  # the bound itself, made short (90 s by default)
    command = [sys.executable, "-m", "sds_backend"]
    for step in (["new", str(spec)], ["prepare"]):  # its job folder written: `remote` runs an existing one
        subprocess.run([*command, "batch", *step, str(tmp_path / "out")], cwd=ROOT, env=env, check=True,
                       capture_output=True)
    (job,) = read_batch(tmp_path / "out")
    said = f"the server at {silent_http2_server} answers but has not let this process join it as a Ray cluster in 5 s"
    # a bound, not a wait: the hang this test is about (ray.init on a silent server) would hold the suite
    batch = subprocess.run([*command, "batch", "run", str(tmp_path / "out"), "--ray", silent_http2_server], cwd=ROOT,
                           env=env, capture_output=True, text=True, timeout=600)
    assert batch.returncode == 2 and said in batch.stderr
    remote = subprocess.run([*command, "remote", "--ray", silent_http2_server, "run", str(tmp_path / "out" / job.folder)],
                            cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    event = protocol.parse_event(remote.stdout.splitlines()[-1])
    assert remote.returncode == 2 and event["event"] == "error" and said in event["message"]


def test_a_lost_cluster_ends_the_batch_with_each_job_named_once(tiny_pipeline, tmp_path):
    """The head (a `ray start --block` in a session of its own) SIGKILLed, daemons and all, while the
    first of three one-at-a-time jobs is held at step 4: the batch reports every job once, as not
    finished for the cluster's loss (no retries it never made, no metrics it never wrote), with
    where each had got to, at once rather than when Ray ends the driver a minute later."""
    spec = write_spec(tmp_path / "spec.toml", tiny_pipeline, variants="")
    spec.write_text(spec.read_text().replace('characters = "K"', 'characters = "KA"'))
    home = Path(tempfile.mkdtemp(prefix="ray-"))
    env = {**ENV, "HOME": str(home), "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
    command = [sys.executable, "-m", "sds_backend"]
    subprocess.run([*command, "batch", "new", str(spec), str(tmp_path / "out")], cwd=ROOT, env=env, check=True,
                   capture_output=True)
    ray = Path(sys.executable).with_name("ray")
    subprocess.run([str(ray), "get-auth-token", "--generate"], env=env, check=True, capture_output=True)
    port = free_port()
    log = open(home / "head.log", "w")
    head = subprocess.Popen([str(ray), "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
                             "--disable-usage-stats", "--block", f"--temp-dir={home}"], stdout=log, stderr=log,
                            env={**env, protocol.HOLD_ENV: "4"}, start_new_session=True)  # its runners hold
    try:
        while "Ray runtime started" not in (home / "head.log").read_text():
            assert head.poll() is None, (home / "head.log").read_text()
            time.sleep(0.5)
        proc = subprocess.Popen([*command, "batch", "run", str(tmp_path / "out"), "--ray", f"127.0.0.1:{port}",
                                 "--cpus-per-job", "2"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        held = list((tmp_path / "out").glob("*/events.jsonl"))
        while not any('"step": 4,' in path.read_text() for path in held):
            assert proc.poll() is None, proc.stderr.read()
            time.sleep(0.5)
            held = list((tmp_path / "out").glob("*/events.jsonl"))
        os.killpg(head.pid, signal.SIGKILL)
        out, err = proc.communicate(timeout=600)  # a bound, not a wait: a batch hung on a dead cluster fails
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)
        head.wait()
        log.close()
    jobs = read_batch(tmp_path / "out")
    assert proc.returncode == 1, err
    for job in jobs:
        assert err.count(f"failed: {job.folder}: the Ray cluster at 127.0.0.1:{port} stopped answering") == 1, err
    # the held job says where it was and where a re-run resumes; the three behind it that they never started
    said = [line for line in err.splitlines() if line.startswith("failed: ")]
    assert sum(line.endswith("it was at step 4; run the batch again to resume it from its checkpoint at step 3")
               for line in said) == 1, said
    assert sum(line.endswith("it had not started; run the batch again to start it") for line in said) == 3, said
    assert "time(s)" not in err and "metrics.md" not in err
    assert f"0/{len(jobs)} done, {len(jobs)} failed; no contact sheet or metrics (no job finished)" in err
