"""Apply Result checks everything in job.json and result.json before it writes anything: a tampered
field is refused by name, with what to do, and the curve keeps its keys, drivers and settings.

One real job runs once (the tiny random prior, a few steps); every test applies a copy of its folder
to a fresh curve, then tampers with one field and presses Apply Result again.
"""
import json
import math
import shutil
import sys

import pytest

from sds_backend import protocol
from tests.blender import harness
from tests.blender.test_prompt import CAPTION, modal_letter, scene_state, tasks


@pytest.fixture(scope="module")
def finished_job(extension, tiny_pipeline, tmp_path_factory):
    """A job folder the backend finished for the letter K (its shape sculpted, not frozen)."""
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True)
    settings = bpy.context.preferences.addons[harness.PACKAGE].preferences
    settings.backend_python, settings.model, settings.device = sys.executable, str(tiny_pipeline), 'cpu'
    obj = modal_letter(bpy)
    assert bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=2, seed=3) == {'FINISHED'}  # blocks
    job = extension.operators.tasks.job_of(obj)
    folder = tmp_path_factory.mktemp("finished") / "job"
    shutil.copytree(job.job_dir, folder)
    extension.operators.tasks.JOBS.clear()
    return folder


def everything_applied(obj):
    """`scene_state` and the rest of what Apply Result writes: the drive's a_max and speed, the record."""
    letter, record = obj.modal_letter, obj.modal_letter.prompt
    return {**scene_state(obj), "drive": (letter.a_max, letter.speed),
            "record": (record.caption, record.seed, record.steps, record.frames, record.frozen_shape,
                       record.model, record.job_dir)}


@pytest.fixture
def applied(bpy, finished_job, tmp_path):
    """A fresh K with the finished job applied, then its drive edited (so a half-written result shows)."""
    folder = tmp_path / "job"
    shutil.copytree(finished_job, folder)
    obj = modal_letter(bpy)
    obj.modal_letter.prompt.job_dir = str(folder)
    assert bpy.ops.mkt.apply_prompt_result() == {'FINISHED'}
    assert f"{obj.modal_letter.letter}.sculpted" in obj.data.shape_keys.key_blocks
    assert bpy.ops.mkt.apply_preset(preset='flap') == {'FINISHED'}
    return obj, folder


def tamper(folder, file, path, value):
    """Set one field of job.json or result.json; `path` ends in "+" to append `value` to a list."""
    data = json.loads((folder / file).read_text())
    *parents, last = path
    target = data
    for key in parents:
        target = target[key]
    if last == "+":
        target.append(value)
    else:
        target[last] = value
    (folder / file).write_text(json.dumps(data))  # NaN and 1e300 as JSON writes them: NaN, 1e+300


JOB, RESULT = protocol.JOB_FILE, protocol.RESULT_FILE


@pytest.mark.parametrize("edits, message", [
    ([(JOB, ("settings", "seed"), "7")], r"settings\.seed must be a whole number"),
    ([(JOB, ("settings", "prior", "model"), 42)], r"settings\.prior\.model must be"),
    ([(JOB, ("settings", "frozen_shape"), "no")], r"settings\.frozen_shape must be true or false"),
    ([(JOB, ("settings", "speed"), 10**12)], r"settings\.speed must be a whole number .*16"),
    ([(JOB, ("settings", "steps"), 10**12)], r"settings\.steps must be"),
    ([(JOB, ("settings", "a_max"), 1000)],
     r"settings\.a_max of 1000 px is beyond the 20\.7 px Blender's 'a max' holds; run the job with a_max at most"),
    ([(JOB, ("settings", "a_max"), 0.1)],
     r"settings\.a_max of 0\.1 px is below the 0\.5 px Blender's 'a max' holds; run the job with a_max at least"),
    ([(RESULT, ("amplitudes", 0, 0), math.nan)], r"amplitudes\[0\]\[0\] is NaN.*run the job again"),
    ([(RESULT, ("base_outline", 0, 0), [1e300, 1e300])],
     r"base_outline\[0\]\[0\]\[0\] must be a finite number .*got 1e\+300"),
    ([(RESULT, ("phase_names", 0), 7)], r"phase_names\[0\] is 7, not a part name of .*run the job again"),
    ([(RESULT, ("phases", "+"), 0.0), (RESULT, ("phase_names", "+"), ["a", "list"])],
     r"phase_names\[\d+\] is \[\"a\", \"list\"\], not a part name"),
], ids=["seed-text", "model-number", "frozen-no", "speed-huge", "steps-huge", "a_max-huge", "a_max-tiny",
        "amplitude-nan", "base-1e300", "phase-name-number", "phase-name-list"])
def test_a_tampered_field_is_refused_by_name_and_nothing_is_written(bpy, applied, edits, message):
    obj, folder = applied
    before = everything_applied(obj)
    for file, path, value in edits:
        tamper(folder, file, path, value)
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.mkt.apply_prompt_result()
    assert everything_applied(obj) == before  # no key, driver or setting written
    assert len(obj.data.shape_keys.animation_data.drivers) == len(obj.modal_letter.modes)  # flap still plays


@pytest.mark.parametrize("damage", ["no-fields", "fields-text", "transform-text", "no-point-parts"])
def test_a_damaged_stored_basis_is_refused_before_a_job_starts_or_a_result_applies(bpy, applied, tasks, damage):
    obj, _ = applied
    before = everything_applied(obj)
    record = obj.modal_letter["basis"]
    {"no-fields": lambda: record.pop("fields"), "fields-text": lambda: record.__setitem__("fields", "damaged"),
     "transform-text": lambda: record.__setitem__("transform", "damaged"),
     "no-point-parts": lambda: record.pop("point_parts")}[damage]()
    for press in (lambda: bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=2, wait=False),
                  bpy.ops.mkt.apply_prompt_result):
        with pytest.raises(RuntimeError, match="press Compute Modes again"):
            press()
    assert tasks.job_of(obj) is None  # no backend started
    assert everything_applied(obj) == before
