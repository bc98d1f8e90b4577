"""The runner's test hold (protocol.HOLD_ENV): a run held at a step stays there until it is released,
cancelled or terminated, so the Blender tests can act at a known step instead of racing the steps."""
import json
import signal

import pytest

from sds_backend import protocol
from sds_backend.jobs import make_job
from sds_backend.runner import EXIT_BAD_JOB, EXIT_CANCELLED, EXIT_DONE
from tests import waits
from tests.sds_backend.test_backend import held_run, run, tiny_settings

STEPS, HOLD = 4, 2
FEW = {"steps": STEPS, "motion_only_steps": 2, "checkpoint_every": 1, "preview_every": STEPS, "frames": 4}


def finish(proc) -> tuple[int, list[dict]]:
    out, _ = waits.communicate(proc)
    return proc.returncode, [json.loads(line) for line in out.splitlines()]


@pytest.fixture
def job_dir(tiny_pipeline, tmp_path):
    make_job(tmp_path, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline, **FEW))
    return tmp_path


def test_a_held_run_goes_on_when_released(job_dir):
    proc = held_run(job_dir, HOLD)
    (job_dir / protocol.RELEASE_FILE).touch()
    code, events = finish(proc)
    assert code == EXIT_DONE
    assert [e["step"] for e in events if e["event"] == "step"] == list(range(1, STEPS + 1))


@pytest.mark.parametrize("how", ["cancel file", "SIGTERM"])
def test_a_held_run_cancelled_stops_at_the_step_it_holds(job_dir, how):
    proc = held_run(job_dir, HOLD)
    if how == "SIGTERM":
        proc.send_signal(signal.SIGTERM)
    else:
        (job_dir / protocol.CANCEL_FILE).touch()
    code, events = finish(proc)
    assert code == EXIT_CANCELLED
    assert [e["step"] for e in events if e["event"] == "step"] == list(range(1, HOLD + 1))
    assert events[-1]["event"] == "cancelled" and events[-1]["step"] == HOLD


@pytest.mark.parametrize("value", ["0", "5", "two", "", "-1"])
def test_a_hold_that_is_no_step_of_the_job_is_refused_by_name(job_dir, monkeypatch, value):
    monkeypatch.setenv(protocol.HOLD_ENV, value)
    code, events = run(job_dir)
    assert code == EXIT_BAD_JOB and [e["event"] for e in events] == ["error"]
    assert events[0]["message"] == (f"{protocol.HOLD_ENV}={value!r} is not a step of this job: a whole number from "
                                    f"1 to {STEPS}, or leave it unset (it is for tests)")

