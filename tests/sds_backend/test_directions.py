"""The backend's held parts and real turns (issue #21): the optimizer plays the projection and the turns'
formula, so its frames are what Blender will play."""
import io
import json

import numpy as np
import pytest
import torch

from modal_core.drive.once import Once
from modal_core.drive.periodic import Drive
from sds_backend import protocol
from sds_backend.geometry import turned_frames
from sds_backend.jobs import make_job
from sds_backend.runner import EXIT_DONE, run_job
from tests.sds_backend.test_backend import tiny_settings


def finished(job_dir):
    assert run_job(job_dir, stream=io.StringIO()) == EXIT_DONE
    job = protocol.read_job(job_dir)
    return job, protocol.read_result(job_dir, job)


def frames_of(result):
    return np.array([[p for c in f for p in c] for f in result["frames"]])


def test_a_held_stem_stays_still_in_every_frame_the_optimizer_makes(tiny_pipeline, tmp_path):
    make_job(tmp_path, "a signpost in the wind", "F", settings=tiny_settings(tiny_pipeline, hold=["stem"],
                                                                           frozen_shape=True))
    job, result = finished(tmp_path)
    stem = [m["part"] == "stem" for m in job["basis"]["modes"]]
    np.testing.assert_allclose(np.asarray(result["amplitudes"])[stem], 0.0, atol=1e-5)
    frames = frames_of(result)
    travel = np.linalg.norm(frames - frames.mean(axis=0), axis=2).max(axis=0)
    core = np.asarray(job["basis"]["hold_core"])
    assert core.sum() >= 5 and travel[~core].max() > 0.1  # px: the arms move (the font's own 30 points)
    assert travel[core].max() <= 0.03 * travel[~core].max()


def test_turned_frames_follow_the_drive_through_the_turns_formula(tiny_pipeline, tmp_path):
    make_job(tmp_path, "a letter turning cartwheels", "K", settings=tiny_settings(tiny_pipeline, turns=True))
    job, result = finished(tmp_path)
    drive = Drive(result["amplitudes"], result["phases"], result["phase_group"], result["a_max"], result["speed"])
    alpha = drive.coefficients(drive.loop_times(job["settings"]["frames"]))
    rates = np.asarray(job["basis"]["turn_rates"])
    turned = np.flatnonzero(rates)
    assert [job["basis"]["modes"][m]["name"].endswith(".rotate") for m in turned] == [True] * 3
    fields = np.asarray(job["basis"]["displacements"])
    expected = np.einsum("fm,mqd->fqd", np.where(rates == 0, alpha, 0.0), fields)
    for m in turned:  # θ = rate·α: (sin θ / rate) Φ + ((1 − cos θ) / rate) JΦ
        angle = rates[m] * alpha[:, m]
        quarter = np.stack([-fields[m, :, 1], fields[m, :, 0]], axis=-1)
        expected += (np.sin(angle) / rates[m])[:, None, None] * fields[m] + \
            ((1 - np.cos(angle)) / rates[m])[:, None, None] * quarter
    base = np.array([p for c in result["base_outline"] for p in c])
    np.testing.assert_allclose(frames_of(result), base[None] + expected, atol=1e-3)


def test_a_spin_turns_a_separate_piece_whole_turns_per_loop():
    field = torch.tensor([[[0.0, 1.0], [0.0, -1.0]]])  # a dot of two points about its centre, J(x − p) per radian
    alpha = torch.zeros(4, 1)
    times = torch.arange(4) / 4
    moved = turned_frames(alpha, field, [0], torch.tensor([1.0]), torch.tensor([1.0]), times)
    points = torch.tensor([[1.0, 0.0], [-1.0, 0.0]])
    np.testing.assert_allclose((points + moved).numpy(), [[[1, 0], [-1, 0]], [[0, 1], [0, -1]],
                                                         [[-1, 0], [1, 0]], [[0, -1], [0, 1]]], atol=1e-6)


@pytest.mark.parametrize("settings, message", [
    ({"hold": ["tail"]}, "settings.hold\\[0\\] is \"tail\", not one of parts.names"),
    ({"spins": [1, 0, 0]}, "settings.spins .* needs settings.turns"),
])
def test_directions_that_name_no_part_are_refused(tmp_path, settings, message):
    with pytest.raises(protocol.ProtocolError, match=message):
        make_job(tmp_path, "x", "K", settings=settings)
    assert not (tmp_path / protocol.JOB_FILE).exists()


def test_a_once_job_ends_in_the_pose_it_learned_by_the_once_drives_formula(tiny_pipeline, tmp_path):
    make_job(tmp_path, "a letter taking a bow", "K", settings=tiny_settings(tiny_pipeline, drive="once",
                                                                          hold=["stem"], frozen_shape=True))
    job, result = finished(tmp_path)
    frames_count = job["settings"]["frames"]
    assert result["drive"] == "once" and np.abs(result["end"]).max() > 1e-3  # the end pose moved off rest
    drive = Drive(result["amplitudes"], result["phases"], result["phase_group"], result["a_max"], result["speed"])
    once = Once(drive, np.zeros(len(result["end"])), np.asarray(result["end"]), 0.0, frames_count - 1, frames_count)
    alpha = once.alpha(np.arange(frames_count))  # what Blender plays, a frame per backend frame
    base = np.array([p for c in result["base_outline"] for p in c])
    expected = base[None] + np.einsum("fm,mqd->fqd", alpha, np.asarray(job["basis"]["displacements"]))
    frames = frames_of(result)
    np.testing.assert_allclose(frames, expected, atol=1e-3)
    np.testing.assert_allclose(frames[0], base, atol=1e-4)  # from rest...
    np.testing.assert_allclose(frames[-1], expected[-1], atol=1e-4)  # ...to the pose, which the stem keeps still
    core = np.asarray(job["basis"]["hold_core"])
    moved = np.linalg.norm(frames - base[None], axis=2).max(axis=0)
    assert moved[core].max() <= 0.03 * moved[~core].max()
