"""End-to-end runs of the backend on the CPU: tiny diffusion prior, target prior, cancel/resume."""
import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from modal_core.drive.periodic import Drive
from sds_backend import protocol
from sds_backend.jobs import make_job
from sds_backend.optimize import ModalOptimization
from sds_backend.runner import EXIT_BAD_JOB, EXIT_CANCELLED, EXIT_DONE, load_checkpoint, run_job, target_frames
from tests import waits

ROOT = Path(__file__).resolve().parents[2]
# 8 frames: every backend path at half the work per step of the model's 16
QUICK = {"steps": 20, "motion_only_steps": 10, "preview_every": 10, "checkpoint_every": 5, "frames": 8,
         "learning_rates": {"motion_warmup": 5, "shape_warmup": 5}}


def tiny_settings(pipeline, **extra):
    return {**QUICK, "prior": {"kind": "modelscope", "model": str(pipeline)}, **extra}


def run(job_dir, resume=False):
    out = io.StringIO()
    code = run_job(job_dir, resume=resume, stream=out)
    return code, [json.loads(line) for line in out.getvalue().splitlines()]


def held_run(job_dir, step: int) -> subprocess.Popen:
    """`python -m sds_backend run` held after `step` (protocol.HOLD_ENV), once it says so on stderr:
    every event up to that step is written, and no later one until it is released or cancelled."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {protocol.HOLD_ENV: str(step)}
    proc = subprocess.Popen([sys.executable, "-m", "sds_backend", "run", str(job_dir)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stderr:  # blocks until the runner holds; ends (and the test fails) if it never does
        if line.startswith(f"holding at step {step} until"):
            return proc
    proc.kill()
    out, _ = proc.communicate()
    pytest.fail(f"the run never held at step {step} (exit code {proc.returncode}); stdout: {out[-2000:]}")


@pytest.fixture(scope="module")
def finished(tiny_pipeline, tmp_path_factory):
    job_dir = tmp_path_factory.mktemp("job")
    make_job(job_dir, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline))
    code, events = run(job_dir)
    return job_dir, code, events


def test_tiny_pipeline_job_finishes_with_a_valid_result(finished):
    job_dir, code, events = finished
    assert code == EXIT_DONE
    kinds = [e["event"] for e in events]
    assert kinds[0] == "started" and kinds[-1] == "done"
    steps = [e for e in events if e["event"] == "step"]
    assert [e["step"] for e in steps] == list(range(1, 21))
    assert {"sds", "edge"} <= set(steps[0]["loss"]) and {"perceptual", "conformal"} <= set(steps[-1]["loss"])
    assert all(e["eta_s"] >= 0 for e in steps)
    job = protocol.read_job(job_dir)
    result = protocol.read_result(job_dir, job)  # validates shapes, finiteness, names
    assert result["steps_done"] == 20
    assert (job_dir / protocol.PREVIEW_DIR / "latest.png").read_bytes()[:4] == b"\x89PNG"
    assert (job_dir / protocol.EVENTS_FILE).read_text().count("\n") == len(events)


def test_result_frames_follow_from_the_drive_and_match_the_backends_own(finished):
    job_dir, _, _ = finished
    job = protocol.read_job(job_dir)
    result = protocol.read_result(job_dir, job)
    drive = Drive(result["amplitudes"], result["phases"], result["phase_group"], result["a_max"], result["speed"])
    alpha = drive.coefficients(drive.loop_times(job["settings"]["frames"]))
    base = np.array([p for c in result["base_outline"] for p in c])
    displacements = np.asarray(job["basis"]["displacements"])
    expected = base[None] + np.einsum("fm,mqd->fqd", alpha, displacements)
    frames = np.array([[p for c in f for p in c] for f in result["frames"]])
    np.testing.assert_allclose(frames, expected, atol=1e-3)
    # the backend's own frames, from its final checkpoint, rasterize to the same images
    opt = ModalOptimization(job, prior=None)
    load_checkpoint(opt, job_dir / protocol.CHECKPOINT_FILE)
    _, own = opt.current_frames()
    with torch.no_grad():
        np.testing.assert_allclose(opt.coverage(torch.tensor(frames, dtype=torch.float32)).numpy(),
                                   opt.coverage(own).numpy(), atol=1e-4)


def test_same_seed_same_result(finished, tiny_pipeline, tmp_path):
    job_dir, _, _ = finished
    make_job(tmp_path, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline))
    assert run(tmp_path)[0] == EXIT_DONE
    a = json.loads((job_dir / protocol.RESULT_FILE).read_text())
    b = json.loads((tmp_path / protocol.RESULT_FILE).read_text())
    assert a["amplitudes"] == b["amplitudes"] and a["frames"] == b["frames"]


def test_frozen_shape_leaves_the_base_outline_exactly_unchanged(tiny_pipeline, tmp_path):
    job = make_job(tmp_path, "a jelly letter", "B", settings=tiny_settings(tiny_pipeline, frozen_shape=True))
    code, events = run(tmp_path)
    assert code == EXIT_DONE
    result = protocol.read_result(tmp_path, job)
    source = np.asarray([p for c in job["outline"]["contours"] for p in c], np.float32)
    assert np.array_equal(np.asarray([p for c in result["base_outline"] for p in c], np.float32), source)
    assert all("perceptual" not in e["loss"] for e in events if e["event"] == "step")


def test_sigterm_then_resume_equals_an_uninterrupted_run(finished, tiny_pipeline, tmp_path):
    reference, _, _ = finished
    make_job(tmp_path, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline))
    proc = held_run(tmp_path, 7)  # SIGTERM lands after step 7 for certain, not some steps later
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate()
    assert proc.returncode == EXIT_CANCELLED
    last = protocol.parse_event(out.splitlines()[-1])
    assert last["event"] == "cancelled" and last["step"] == 7
    cancelled = last["step"]
    assert not (tmp_path / protocol.RESULT_FILE).exists()
    code, events = run(tmp_path, resume=True)
    assert code == EXIT_DONE and events[0]["step"] == cancelled
    a = json.loads((reference / protocol.RESULT_FILE).read_text())
    b = json.loads((tmp_path / protocol.RESULT_FILE).read_text())
    assert a["amplitudes"] == b["amplitudes"] and a["phases"] == b["phases"] and a["frames"] == b["frames"]


def test_cancel_file_stops_at_the_next_step(tiny_pipeline, tmp_path):
    make_job(tmp_path, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline))

    class CancelAfterThird(io.StringIO):
        def write(self, text):
            if '"step": 3,' in text:
                (tmp_path / protocol.CANCEL_FILE).touch()
            return super().write(text)

    out = CancelAfterThird()
    assert run_job(tmp_path, stream=out) == EXIT_CANCELLED
    events = [json.loads(line) for line in out.getvalue().splitlines()]
    assert events[-1]["event"] == "cancelled" and events[-1]["step"] == 3
    state = torch.load(tmp_path / protocol.CHECKPOINT_FILE, weights_only=True)
    assert state["step"] == 3


@pytest.mark.parametrize("orthogonal,worst,mean", [(True, 0.95, 0.97), (False, 0.95, 0.97)])
def test_target_prior_recovers_a_known_drive(tmp_path, orthogonal, worst, mean):
    """Gradients flow from pixels to amplitudes and phases: the frames converge to the target's,
    learning in the paper's orthogonalized coordinates or (the ablation) the modes' own."""
    amplitudes = np.zeros((16, 3))
    amplitudes[[2, 5, 8], 0] = [12.0, -10.0, 9.0]  # the three parts' rotations, in counterpoint
    target = {"amplitudes": amplitudes.tolist(), "phases": [0.5, 1.5, 2.5, 0.0]}
    job = make_job(tmp_path, "target", "K", settings={
        "steps": 120, "frozen_shape": True, "preview_every": 1000, "checkpoint_every": 1000,
        "prior": {"kind": "target", "target": target},
        "basis_options": {"orthogonalize": orthogonal, "global_only": False, "eigenmodes_per_part": 2},
        "learning_rates": {"amplitude": 0.3, "phase": 0.03, "motion_warmup": 10}})
    assert run(tmp_path)[0] == EXIT_DONE
    result = protocol.read_result(tmp_path, job)
    opt = ModalOptimization(job, prior=None)
    with torch.no_grad():
        want = 1.0 - target_frames(job)[:, 0]
        got = opt.coverage(torch.tensor([[p for c in f for p in c] for f in result["frames"]]))
        still = opt.coverage(opt.source[None].expand(16, -1, -1))

    def iou(a, b):
        return (torch.minimum(a, b).sum((1, 2)) / torch.maximum(a, b).sum((1, 2))).numpy()

    assert iou(still, want).mean() < 0.8  # the target really moves
    assert iou(got, want).min() >= worst and iou(got, want).mean() >= mean


@pytest.mark.parametrize("mutate,message", [
    (lambda job: job.update(caption="  "), "caption is empty"),
    (lambda job: job.update(protocol=protocol.PROTOCOL_VERSION + 1), "update the backend"),
    (lambda job: job["settings"]["prior"].update(model="/nowhere/t2v"), "huggingface-cli download"),
    (lambda job: job["settings"]["prior"].update(model="someone/some-model"), "downloads are off"),
])
def test_bad_jobs_give_an_error_event_and_exit_2(tiny_pipeline, tmp_path, mutate, message):
    job = make_job(tmp_path, "a letter", "K", settings=tiny_settings(tiny_pipeline))
    mutate(job)
    (tmp_path / protocol.JOB_FILE).write_text(json.dumps(job))
    code, events = run(tmp_path)
    assert code == EXIT_BAD_JOB
    assert events[-1]["event"] == "error" and message in events[-1]["message"]


def test_corrupt_checkpoint_is_a_clear_error(tiny_pipeline, tmp_path):
    make_job(tmp_path, "a letter", "K", settings=tiny_settings(tiny_pipeline))
    (tmp_path / protocol.CHECKPOINT_FILE).write_bytes(b"not a checkpoint")
    code, events = run(tmp_path, resume=True)
    assert code == EXIT_BAD_JOB and "corrupt" in events[-1]["message"]


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tiny_pipeline, tmp_path, monkeypatch):
    make_job(tmp_path, "a letter", "K", settings=tiny_settings(tiny_pipeline))
    original = ModalOptimization.losses

    def poisoned(self):
        terms = original(self)
        if self.step == 12:
            terms["sds"] = terms["sds"] * float("nan")
        return terms

    monkeypatch.setattr(ModalOptimization, "losses", poisoned)
    code, events = run(tmp_path)
    assert code == 1 and events[-1]["kind"] == "NaNLoss" and "step 10" in events[-1]["message"]
    assert torch.load(tmp_path / protocol.CHECKPOINT_FILE, weights_only=True)["step"] == 10


def test_cli_validate(finished):
    job_dir, _, _ = finished
    out = subprocess.run([sys.executable, "-m", "sds_backend", "validate", str(job_dir)], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 0 and "result valid" in out.stdout


def test_free_per_frame_drive_ablation_runs(tiny_pipeline, tmp_path):
    job = make_job(tmp_path, "a letter", "L", settings=tiny_settings(tiny_pipeline, free_drive=True, steps=4,
                                                                       basis_options={"global_only": True}))
    assert {m["layer"] for m in job["basis"]["modes"]} == {"whole"}
    assert run(tmp_path)[0] == EXIT_DONE
    result = protocol.read_result(tmp_path, job)
    table = np.asarray(result["free_table"])
    assert table.shape == (QUICK["frames"], 11)
    base = np.array([p for c in result["base_outline"] for p in c])
    frames = np.array([[p for c in f for p in c] for f in result["frames"]])
    np.testing.assert_allclose(frames, base + np.einsum("fm,mqd->fqd", table, job["basis"]["displacements"]),
                               atol=1e-3)


def test_out_of_gpu_memory_says_what_to_lower(tiny_pipeline, tmp_path, monkeypatch):
    make_job(tmp_path, "a letter", "K", settings=tiny_settings(tiny_pipeline))

    def exhausted(self):
        raise torch.cuda.OutOfMemoryError("CUDA out of memory. Tried to allocate 2.00 GiB")

    monkeypatch.setattr(ModalOptimization, "losses", exhausted)
    code, events = run(tmp_path)
    assert code == 1 and events[-1]["kind"] == "OutOfMemory" and "lower frames" in events[-1]["message"]


def test_sds_benchmark_reports_time_and_memory():
    out = waits.run([sys.executable, "-m", "sds_backend.bench", "sds", "--warmup", "0", "--repeats", "2",
                     "--frames", "4", "--json"], cwd=ROOT, text=True)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["median_s"] > 0 and report["peak_memory_gb"] > 0 and report["frames"] == 4


@pytest.mark.parametrize("orthogonal", [True, False])
def test_the_first_frames_are_the_letter(tmp_path, orthogonal):
    """The initial drive is drawn for the modes themselves (1 px), whatever the coordinates the
    optimizer learns in: drawn for the orthogonal coordinates instead, R⁻¹ with the parts' phases
    threw K's outline 37-67 px (RMS) away at step 0."""
    job = make_job(tmp_path, "a letter", "K", settings={
        "basis_options": {"orthogonalize": orthogonal, "global_only": False, "eigenmodes_per_part": 2}})
    opt = ModalOptimization(job, prior=None)
    with torch.no_grad():
        frames = opt.frame_points(opt.source)
    rms = float(((frames - opt.source[None]) ** 2).sum(-1).mean().sqrt())
    assert 0.5 < rms < 8.0


@pytest.mark.parametrize("canvas", [96, 640])
def test_the_canvas_setting_is_the_rasters_size_of_the_same_layout(tmp_path, canvas):
    """The job's points are laid out on the 320 px canvas; a smaller or larger canvas rasterizes
    that same picture at another size (a 96 px canvas once showed a blank corner of it)."""
    layout = ModalOptimization(make_job(tmp_path / "320", "a letter", "K"), prior=None)
    sized = ModalOptimization(make_job(tmp_path / str(canvas), "a letter", "K", settings={"canvas": canvas}),
                              prior=None)
    with torch.no_grad():
        ink = layout.coverage(layout.source[None])[0]
        resized = sized.coverage(sized.source[None])[0]
    assert resized.shape == (canvas, canvas)
    # the same picture: the ink's share of the canvas and its centre agree
    assert float(resized.mean()) == pytest.approx(float(ink.mean()), rel=0.03)
    rows = torch.arange(canvas, dtype=torch.float32) + 0.5
    centre = (resized.sum(1) @ rows / resized.sum()) / canvas
    assert float(centre) == pytest.approx(float((ink.sum(1) @ (torch.arange(320.) + 0.5)) / ink.sum() / 320), abs=0.01)


def test_links_planted_in_a_job_folder_are_replaced_never_written_through(tiny_pipeline, tmp_path):
    """Links at the events, checkpoint and result files (and their temporaries) that lead out of
    the folder: the job runs, every one becomes a file of the folder's own, the outside is untouched;
    a job.json that is a link out of the folder is refused."""
    job_dir, outside = tmp_path / "job", tmp_path / "outside"
    outside.mkdir()
    make_job(job_dir, "a letter kicking a ball", "K", settings=tiny_settings(tiny_pipeline, steps=4))
    names = [protocol.EVENTS_FILE, protocol.CHECKPOINT_FILE, protocol.RESULT_FILE,
             protocol.CHECKPOINT_FILE + ".tmp", protocol.RESULT_FILE + ".tmp"]
    for name in names:
        (outside / name).write_text("keep me")
        (job_dir / name).symlink_to(outside / name)
    assert run(job_dir)[0] == EXIT_DONE
    for name in names:
        assert (outside / name).read_text() == "keep me", name
    for name in names[:3]:
        assert (job_dir / name).is_file() and not (job_dir / name).is_symlink(), name
    assert protocol.read_result(job_dir, protocol.read_job(job_dir))["steps_done"] == 4

    (outside / protocol.JOB_FILE).write_text((job_dir / protocol.JOB_FILE).read_text())
    (job_dir / protocol.JOB_FILE).unlink()
    (job_dir / protocol.JOB_FILE).symlink_to(outside / protocol.JOB_FILE)
    with pytest.raises(protocol.ProtocolError, match="link out of its job folder"):
        protocol.read_job(job_dir)


@pytest.mark.parametrize("damage", ["truncated", "no_outlines", "bad_glyph"])
def test_cli_new_with_a_damaged_font_says_so(damaged_fonts, tmp_path, damage):
    out = subprocess.run([sys.executable, "-m", "sds_backend", "new", "--letter", "K", "--caption", "a bird",
                          "--font", str(damaged_fonts[damage]), str(tmp_path / "job")], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 2 and ("damaged" in out.stderr or "no outline tables" in out.stderr)
    assert "Traceback" not in out.stderr and not (tmp_path / "job").exists()
