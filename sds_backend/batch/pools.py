"""Where a batch's jobs run: a local pool of subprocesses, or Ray tasks on a cluster.

Both take a job folder and hand back its Outcome (execute.run_batch_job) and retry a job whose
runner was lost; neither schedules anything beyond that: Ray places the tasks. `lost` says why a
pool can take no more jobs (None while it can: a local pool always).
"""
from __future__ import annotations

import concurrent.futures
import json
import os
import queue
import socket
import threading
from pathlib import Path

from .. import protocol
from .execute import RunnerLost, run_batch_job
from .loopback import is_loopback, stay_on_loopback

CONNECT_TIMEOUT_S = 3
# ray.init on a cluster that answered the reachability check; a live one joins in seconds, a server
# that speaks HTTP/2 but is no Ray head would hold it for minutes (the environment variable: for tests)
JOIN_TIMEOUT_S = float(os.environ.get("MKT_RAY_JOIN_TIMEOUT_S", 90))
# Ray's head (and its client server) speak gRPC: to HTTP/2's client preface and an empty SETTINGS
# frame a gRPC server answers with a SETTINGS frame (type 4 in the frame header's fourth byte);
# ray.init would wait a minute or more on any other server.
HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
HTTP2_SETTINGS = 4
RAY_MISSING = ("Ray is not installed in this Python; install the cluster extra with "
               "`pip install -r requirements-cluster.txt` (in Blender: Set Up Backend with the Ray address set), "
               "or run without a Ray address to use this machine")


class PoolError(RuntimeError):
    """The pool cannot start (Ray missing, the cluster unreachable); the message says what to do."""


def lost_outcome(job_dir: Path, what: str) -> dict:
    """A job the pool lost (its runner, its task, the cluster): `what` happened, where the job had
    got to, and what running the batch again will do with it."""
    return {"folder": job_dir.name, "status": "failed", "resumed_from": None, "seconds": 0.0,
            "message": f"{what}; {where_it_stopped(job_dir)}"}


def where_it_stopped(job_dir: Path) -> str:
    """From the job's events (every run's, appended): not started, or its last step and the
    checkpoint a re-run resumes from (a fresh run discards an earlier run's)."""
    started, step, checkpoint = False, 0, None
    try:
        lines = (job_dir / protocol.EVENTS_FILE).read_text("utf-8", errors="replace").splitlines()
    except OSError:
        lines = []
    for line in lines:
        try:
            event = json.loads(line)
        except ValueError:  # a line torn by the runner's end
            continue
        kind = event.get("event") if isinstance(event, dict) else None
        if kind == "started":
            started, step, checkpoint = True, event.get("step"), event.get("step") if event.get("resumed") else None
        elif kind == "step":
            step = event.get("step")
        elif kind in ("checkpoint", "cancelled"):
            checkpoint = event.get("step")
    if not started:
        return "it had not started; run the batch again to start it"
    if checkpoint is None or not (job_dir / protocol.CHECKPOINT_FILE).is_file():
        return f"it was at step {step}, with no checkpoint to resume from; run the batch again to start it over"
    return f"it was at step {step}; run the batch again to resume it from its checkpoint at step {checkpoint}"


class LocalPool:
    """`workers` jobs at a time on this machine, one per GPU when there are GPUs."""

    def __init__(self, workers: int, cpus_per_job: int, retries: int, gpus: int = 0):
        self.workers, self.cpus, self.retries = workers, cpus_per_job, retries
        self.slots: queue.Queue = queue.Queue()
        for slot in range(workers):
            self.slots.put(str(slot) if gpus else None)
        self.executor = concurrent.futures.ThreadPoolExecutor(workers)
        self.pending: dict = {}
        self.lost: str | None = None
        self.describe = f"local pool, {workers} worker(s), {cpus_per_job} CPU(s) per job" + \
            (f", one GPU each of {gpus}" if gpus else "")

    def _run(self, job_dir: Path, cancel_file: Path) -> dict:
        gpu = self.slots.get()
        try:
            for attempt in range(self.retries + 1):
                try:
                    return run_batch_job(job_dir, cancel_file, self.cpus, gpu)
                except RunnerLost as exc:
                    if attempt == self.retries:
                        return lost_outcome(job_dir, f"its runner was lost {attempt + 1} time(s), the last: {exc}")
        finally:
            self.slots.put(gpu)

    def submit(self, job_dir: Path, cancel_file: Path) -> None:
        self.pending[self.executor.submit(self._run, job_dir, cancel_file)] = job_dir

    def wait(self, timeout: float) -> list[dict]:
        done, _ = concurrent.futures.wait(self.pending, timeout, return_when=concurrent.futures.FIRST_COMPLETED)
        return [future.result() for future in done if self.pending.pop(future)]

    def close(self) -> None:
        self.executor.shutdown(wait=True)


def check_reachable(address: str) -> None:
    """Refuse an address nothing listens on within seconds (ray.init would retry for a minute)."""
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not (host and port.isdigit()):
        raise PoolError(f"--ray {address!r} is not HOST:PORT (e.g. 127.0.0.1:6379, ray://head:10001) or auto")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), CONNECT_TIMEOUT_S) as connection:
            connection.sendall(HTTP2_PREFACE)
            reply = connection.recv(9)
    except OSError as exc:
        reason = "timed out" if isinstance(exc, socket.timeout) else (exc.strerror or str(exc))
        raise PoolError(f"no Ray cluster answers at {address} ({reason}); start one with `ray start --head` "
                        "(see the README's batch section) or check the address") from None
    if len(reply) < 4 or reply[3] != HTTP2_SETTINGS:
        raise PoolError(f"something answers at {address}, but not a Ray cluster (it does not speak gRPC); check the "
                        "port: `ray start --head` prints the address to use")


def _join(ray, address: str) -> None:
    """ray.init on `address` in a thread of its own, given up after JOIN_TIMEOUT_S (the thread is left
    to end with the process: ray.init cannot be interrupted)."""
    from .execute import CODE_ROOT
    failure: list[BaseException] = []

    def join():
        try:
            # workers import this package (the task) from the same path as here
            ray.init(address=address, logging_level="ERROR", log_to_driver=False,
                     runtime_env={"env_vars": {"PYTHONPATH": str(CODE_ROOT)}})
        except BaseException as exc:  # handed to the caller's thread
            failure.append(exc)

    thread = threading.Thread(target=join, daemon=True)
    thread.start()
    thread.join(JOIN_TIMEOUT_S)
    if thread.is_alive():
        raise PoolError(f"the server at {address} answers but has not let this process join it as a Ray cluster in "
                        f"{JOIN_TIMEOUT_S:g} s; check that it is a Ray head's port (`ray start --head` prints "
                        "the address) and that the cluster is up")
    if not failure:
        return
    if not isinstance(failure[0], (ConnectionError, RuntimeError, ValueError)):
        raise failure[0]
    message = str(failure[0]).strip().rstrip(".")
    # a missing or wrong token is no missing cluster: Ray's own message says where the token goes
    advice = "" if "token" in message.lower() else \
        "; start one with `ray start --head` (the README's batch section) or check the address"
    raise PoolError(f"cannot join the Ray cluster at {address}: {message}{advice}") from None


class RayPool:
    """Each job a Ray task asking for its CPUs (and a GPU where the cluster has them), retried when
    its worker or runner is lost. Job folders must be at the same path on every node (a shared
    filesystem), as must this code."""

    def __init__(self, address: str, cpus_per_job: int, retries: int, gpus_per_job: float | None = None):
        if is_loopback(address):  # this machine's cluster: talked to on 127.0.0.1, as it listens
            stay_on_loopback()
        try:
            import ray
        except ImportError:
            raise PoolError(RAY_MISSING) from None
        check_reachable(address)
        _join(ray, address)
        self.ray = ray
        resources = ray.cluster_resources()
        if gpus_per_job is None:
            gpus_per_job = 1 if resources.get("GPU", 0) >= 1 else 0
        self.task = ray.remote(run_batch_job).options(
            num_cpus=cpus_per_job, num_gpus=gpus_per_job, max_retries=retries, retry_exceptions=[RunnerLost])
        self.address, self.cpus, self.retries, self.pending, self.lost = address, cpus_per_job, retries, {}, None
        self.workers = max(1, int(resources.get("CPU", 1) // cpus_per_job))
        self.describe = (f"Ray cluster at {address}: {resources.get('CPU', 0):g} CPU(s), {resources.get('GPU', 0):g} "
                         f"GPU(s); per job {cpus_per_job} CPU(s), {gpus_per_job:g} GPU(s)")

    def submit(self, job_dir: Path, cancel_file: Path) -> None:
        # absolute: a task runs in its worker's own folder, on whichever node
        self.pending[self.task.remote(str(job_dir.resolve()), str(cancel_file.resolve()), self.cpus)] = job_dir

    def wait(self, timeout: float) -> list[dict]:
        if not self.pending:
            return []
        ready, _ = self.ray.wait(list(self.pending), num_returns=len(self.pending), timeout=timeout)
        if not ready and not self._cluster_answers():
            # Ray itself would end this process a minute later, with no word on the jobs
            self.lost = f"the Ray cluster at {self.address} stopped answering"
            lost = [lost_outcome(job_dir, self.lost) for job_dir in self.pending.values()]
            self.pending.clear()
            return lost
        outcomes = []
        for ref in ready:
            job_dir = self.pending.pop(ref)
            try:
                outcomes.append(self.ray.get(ref))
            except self.ray.exceptions.RayError as exc:
                # Ray's retries spent, or the cluster gone (a task that never started included): how
                # many tries it made is Ray's to know, so only what it says is reported
                outcomes.append(lost_outcome(job_dir, f"its Ray task ended without a result ({_first_line(exc)})"))
        return outcomes

    def _cluster_answers(self) -> bool:
        if self.address == "auto":
            return True
        host, _, port = self.address.removeprefix("ray://").rpartition(":")
        try:
            socket.create_connection((host.strip("[]"), int(port)), CONNECT_TIMEOUT_S).close()
        except OSError:
            return False
        return True

    def close(self) -> None:
        self.ray.shutdown()


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]
