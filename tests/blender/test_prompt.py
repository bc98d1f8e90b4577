"""Animate from Prompt: the real bpy module and a real backend process on the tiny random prior.

bpy as a module has no event loop, so timers never fire: the tests tick the extension's timer
callback themselves, as Blender would. A step on the tiny prior takes a fraction of a second, so a
test that cancels or kills a run holds the backend at a known step (protocol.HOLD_ENV) and acts
there, instead of racing the steps. How long a tick holds the interface is a benchmark
(`python -m tests.blender.bench_prompt`), not a timed test.
"""
import json
import os
import signal
import sys
import venv
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from modal_core.geometry.outline import CanvasTransform
from sds_backend import protocol
from tests import waits
from tests.blender import harness
from tests.blender.harness import run_until
from tests.blender.predict import evaluated_points

STEPS = 8
CAPTION = "a letter kicking a ball"


@pytest.fixture
def tasks(extension):
    """The extension's queue (conftest's `empty_queue` stops and empties it after every test)."""
    return extension.operators.tasks


@pytest.fixture
def hold(monkeypatch):
    """Backends started from now on hold after this step until released or cancelled."""
    def at(step: int) -> int:
        monkeypatch.setenv(protocol.HOLD_ENV, str(step))
        return step
    return at


@pytest.fixture
def prefs(bpy, tiny_pipeline, tasks):
    prefs = bpy.context.preferences.addons[harness.PACKAGE].preferences
    prefs.backend_python, prefs.model, prefs.device = sys.executable, str(tiny_pipeline), 'cpu'
    return prefs


def modal_letter(bpy, body="K"):
    harness.text_object(body, name=f"Text {body}")
    assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
    obj = bpy.context.active_object
    obj.modal_letter.loop_frames = 16  # the backend's 16 frames are then the loop's every frame
    return obj


def scene_state(obj):
    """Everything a job may change on the object: keys and their points, drivers, the drive, the record."""
    key = obj.data.shape_keys
    anim = key.animation_data
    letter = obj.modal_letter
    record = letter.prompt
    return {
        "keys": {kb.name: (kb.value, [p.co[:] + p.handle_left[:] + p.handle_right[:] for p in kb.data])
                 for kb in key.key_blocks},
        "drivers": [(fc.data_path, fc.driver.expression) for fc in anim.drivers] if anim else [],
        "amplitudes": [m.amplitudes[:] for m in letter.modes],
        "phases": [p.phase for p in letter.parts] + [letter.whole_phase],
        "record": [record.caption, record.job_dir, record.steps, record.seed],
    }


def backend_outlines_in_object_units(result):
    """Each result frame's control points (co, handle_left, handle_right of every Bézier point, in the
    order `evaluated_points` gives them), mapped from canvas px to the object's units."""
    transform = CanvasTransform(**result["transform"])
    frames = []
    for frame in result["frames"]:
        parts = [[], [], []]
        for contour in frame:
            c = np.asarray(contour)  # per segment: on-curve point, its right handle, the next point's left
            parts[0].append(c[0::3])
            parts[1].append(np.roll(c[2::3], 1, axis=0))
            parts[2].append(c[1::3])
        frames.append(transform.from_canvas(np.concatenate([np.concatenate(p) for p in parts])))
    return frames, transform.scale


def assert_plays_the_backends_frames(bpy, obj, job_dir, loop_frames=16):
    result = json.loads((Path(job_dir) / protocol.RESULT_FILE).read_text())
    letter = obj.modal_letter
    frames, scale = backend_outlines_in_object_units(result)
    assert letter.loop_frames == len(frames) == loop_frames
    tolerance = 1e-4 * result["settings"]["canvas"] / scale  # 1e-4 of the canvas, in object units
    for i, expected in enumerate(frames):
        bpy.context.scene.frame_set(letter.start_frame + i)
        got = evaluated_points(obj, bpy.context.evaluated_depsgraph_get())
        np.testing.assert_allclose(got[:, :2], expected, atol=tolerance, err_msg=f"loop frame {i}")
        np.testing.assert_array_equal(got[:, 2], 0.0)
    drivers = obj.data.shape_keys.animation_data.drivers
    turned = sum(m.kind == "rotate" for m in letter.modes) if letter.real_turns else 0
    assert len(drivers) == len(letter.modes) + turned  # a turned rotate mode drives its turn key too
    assert all(fc.driver.is_simple_expression and fc.driver.is_valid for fc in drivers)
    return result


def assert_untouched_and_blender_works(bpy, obj, before, tasks):
    assert scene_state(obj) == before  # no half-written shape keys, drivers or settings
    assert not any(job.live for job in tasks.JOBS.values()) and tasks.tick() is None  # the timer stops
    assert bpy.ops.mkt.apply_preset(preset='sway') == {'FINISHED'}  # and Blender keeps working
    bpy.context.scene.frame_set(5)


def test_animate_cancel_resume_and_the_curve_plays_the_backends_frames(bpy, prefs, tasks, tmp_path, monkeypatch,
                                                                       hold):
    leak = tmp_path / "leak" / "torch"
    leak.mkdir(parents=True)
    (leak / "__init__.py").write_text("raise ImportError('PYTHONPATH leaked into the backend')")
    monkeypatch.setenv("PYTHONPATH", str(leak.parent))  # must not reach the backend
    obj = modal_letter(bpy)
    bpy.ops.ed.undo_push(message="before")
    before = scene_state(obj)

    held = hold(2)  # the cancel lands at step 2; the resumed run starts after it, so it never holds
    assert bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, seed=3, wait=False) == {'FINISHED'}
    job = tasks.job_of(obj)
    assert job.process.argv[:2] == [sys.executable, "-I"]
    environ = Path(f"/proc/{job.process.process.pid}/environ").read_bytes().split(b"\0")
    assert not any(var.startswith(b"PYTHON") for var in environ)
    assert not bpy.ops.mkt.animate_from_prompt.poll()  # one job per object
    run_until(tasks, lambda: job.step >= held)
    assert 0 < job.fraction < 1 and "left" in job.progress_text
    assert bpy.ops.mkt.cancel_prompt() == {'FINISHED'}
    run_until(tasks, lambda: not job.live)

    assert job.status == tasks.CANCELLED, job.message
    assert scene_state(obj) == before
    assert not (job.job_dir / protocol.RESULT_FILE).exists()
    checkpoint = torch.load(job.job_dir / protocol.CHECKPOINT_FILE, weights_only=True)
    assert checkpoint["step"] == job.cancelled_step == held and job.resumable
    assert f"step {job.cancelled_step}" in job.message

    assert bpy.ops.mkt.resume_prompt(wait=False) == {'FINISHED'}
    resumed = tasks.job_of(obj)
    assert resumed is not job and resumed.job_dir == job.job_dir
    run_until(tasks, lambda: not resumed.live)
    assert resumed.status == tasks.DONE, resumed.message
    events = [json.loads(line) for line in (job.job_dir / protocol.EVENTS_FILE).read_text().splitlines()]
    assert [e["resumed"] for e in events if e["event"] == "started"] == [False, True]

    result = assert_plays_the_backends_frames(bpy, obj, job.job_dir)
    sculpted = obj.data.shape_keys.key_blocks["K.sculpted"]
    assert sculpted.value == 1.0 and sculpted.relative_key.name == "Basis"
    base = np.array([p for c in result["base_outline"] for p in c])
    source = np.array([p for c in json.loads((job.job_dir / protocol.JOB_FILE).read_text())["outline"]["contours"]
                       for p in c])
    assert np.abs(base - source).max() > 1e-3  # the shape was sculpted, and the curve follows it
    record = obj.modal_letter.prompt
    assert (record.caption, record.seed, record.steps, record.frames, record.frozen_shape) == (CAPTION, 3, STEPS, 16,
                                                                                              False)
    assert record.model == prefs.model and Path(record.job_dir) == job.job_dir
    assert Path(job.job_dir).is_relative_to(bpy.utils.extension_path_user(harness.PACKAGE))
    assert tuple(resumed.preview.image_size) == (320, 320)  # 16 frames of 80 px in a 4 x 4 grid
    pixels = np.array(resumed.preview.image_pixels_float[:])
    assert pixels.min() < 0.5 < pixels.max()  # ink on paper


    bpy.ops.ed.undo()  # the result came with an undo step of its own
    assert scene_state(bpy.data.objects[job.name]) == before


def test_background_mode_blocks_and_the_result_applies_again_after_reopening(bpy, prefs, tasks, tmp_path):
    obj = modal_letter(bpy)
    assert bpy.app.background  # the bpy module is Blender in background mode: no timers, so it blocks
    assert bpy.ops.mkt.animate_from_prompt(caption="a jelly letter", steps=4, frozen_shape=True) == {'FINISHED'}
    job = tasks.job_of(obj)
    assert job.status == tasks.DONE
    assert "K.sculpted" not in obj.data.shape_keys.key_blocks  # frozen: the letter keeps its own shape
    assert_plays_the_backends_frames(bpy, obj, job.job_dir)

    path = tmp_path / "k.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.context.active_object
    assert obj.modal_letter.prompt.job_dir == str(job.job_dir)
    bpy.ops.mkt.apply_preset(preset='flap')  # the drive is edited away...
    assert bpy.ops.mkt.apply_prompt_result() == {'FINISHED'}  # ...and the result comes back
    assert_plays_the_backends_frames(bpy, obj, job.job_dir)

    # a result driven beyond what the sliders can play is refused, the curve left as it was
    job_file = Path(job.job_dir) / protocol.JOB_FILE
    data = json.loads(job_file.read_text())
    data["settings"]["a_max"] = 30.0
    job_file.write_text(json.dumps(data))
    expressions = [fc.driver.expression for fc in obj.data.shape_keys.animation_data.drivers]
    with pytest.raises(RuntimeError, match="a_max of 30 px is beyond the 20.7 px"):
        bpy.ops.mkt.apply_prompt_result()
    assert [fc.driver.expression for fc in obj.data.shape_keys.animation_data.drivers] == expressions


def test_no_backend_python_says_what_to_set(bpy, prefs, tasks, tmp_path):
    obj = modal_letter(bpy)
    before = scene_state(obj)
    prefs.backend_python = str(tmp_path / "nowhere" / "python")
    with pytest.raises(RuntimeError, match="does not exist: choose another .* or press Set Up Backend"):
        bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, wait=False)
    not_a_program = tmp_path / "python"
    not_a_program.write_text("not a program")
    prefs.backend_python = str(not_a_program)
    with pytest.raises(RuntimeError, match="cannot start .*Permission denied"):
        bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, wait=False)
    assert tasks.job_of(obj) is None
    assert_untouched_and_blender_works(bpy, obj, before, tasks)


@pytest.fixture(scope="module")
def python_without_torch(tmp_path_factory):
    """A virtual environment with numpy (the backend's first import) but no torch."""
    folder = tmp_path_factory.mktemp("no-torch")
    venv.create(folder, with_pip=False)
    site = next(folder.glob("lib/python*/site-packages"))
    for package in ("numpy", "numpy.libs"):
        source = Path(np.__file__).parents[1] / package
        if source.exists():
            (site / package).symlink_to(source)
    return folder / "bin" / "python"


def test_backend_without_torch_fails_readably_and_the_queue_moves_on(bpy, prefs, tasks, python_without_torch):
    prefs.backend_python = str(python_without_torch)
    first, second = modal_letter(bpy, "K"), modal_letter(bpy, "L")
    before = scene_state(second)
    bpy.context.view_layer.objects.active = first
    assert bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, wait=False) == {'FINISHED'}
    bpy.context.view_layer.objects.active = second
    assert bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, wait=False) == {'FINISHED'}
    assert tasks.job_of(second).status == tasks.QUEUED  # one backend at a time
    run_until(tasks, lambda: not tasks.job_of(first).live)
    run_until(tasks, lambda: not tasks.job_of(second).live)
    for obj in (first, second):
        job = tasks.job_of(obj)
        assert job.status == tasks.FAILED
        assert "cannot import torch" in job.message and "Set Up Backend" in job.message
    assert_untouched_and_blender_works(bpy, second, before, tasks)


def test_missing_model_folder_fails_with_where_to_get_the_weights(bpy, prefs, tasks, tmp_path):
    prefs.model = str(tmp_path / "models" / "text-to-video-ms-1.7b")
    obj = modal_letter(bpy)
    before = scene_state(obj)
    assert bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, wait=False) == {'FINISHED'}
    job = tasks.job_of(obj)
    run_until(tasks, lambda: not job.live)
    assert job.status == tasks.FAILED and not job.resumable
    assert "not found or not a diffusers pipeline" in job.message and "huggingface-cli download" in job.message
    assert_untouched_and_blender_works(bpy, obj, before, tasks)


def test_the_backend_runs_behind_blender_and_killed_mid_run_fails_readably_and_can_resume(bpy, prefs, tasks, hold,
                                                                                          monkeypatch):
    """Below normal priority and on a core fewer than Blender has (a step waits for its slowest thread);
    SIGKILLed, it fails readably and resumes."""
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    obj = modal_letter(bpy)
    before = scene_state(obj)
    held = hold(2)  # killed while it holds, after step 2's checkpoint
    assert bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, wait=False) == {'FINISHED'}
    job = tasks.job_of(obj)
    run_until(tasks, lambda: job.checkpoint_step == held)
    pid = job.process.process.pid
    assert os.getpriority(os.PRIO_PROCESS, pid) >= 10
    environ = dict(entry.split("=", 1) for entry in Path(f"/proc/{pid}/environ").read_text().split("\0") if entry)
    assert environ["OMP_NUM_THREADS"] == str(max(1, len(os.sched_getaffinity(0)) - 1))
    os.kill(job.process.process.pid, signal.SIGKILL)
    run_until(tasks, lambda: not job.live)
    assert job.status == tasks.FAILED
    assert f"was killed (SIGKILL) at step {held}" in job.message
    assert f"Resume continues from its checkpoint at step {held}" in job.message
    assert job.resumable and bpy.ops.mkt.resume_prompt.poll()
    assert_untouched_and_blender_works(bpy, obj, before, tasks)


def test_set_up_backend_needs_online_access(bpy, prefs):
    assert not bpy.app.online_access
    assert not bpy.ops.mkt.setup_backend.poll()
    with pytest.raises(RuntimeError, match="Online access is off"):
        bpy.ops.mkt.setup_backend()


def test_preview_strip_becomes_a_grid_first_frame_top_left(extension):
    strip = np.concatenate([np.full((4, 4, 4), i, np.float32) for i in range(16)], axis=1)
    grid = extension.operators.tasks.strip_to_grid(strip)
    assert grid.shape == (16, 16, 4)
    assert grid[-1, 0, 0] == 0 and grid[-1, -1, 0] == 3 and grid[0, 0, 0] == 12 and grid[0, -1, 0] == 15


def test_disabling_the_extension_stops_its_backend(bpy, prefs, tasks, hold):
    import addon_utils
    obj = modal_letter(bpy)
    held = hold(1)  # disabled while it runs: held at step 1, not done before the disable lands
    assert bpy.ops.mkt.animate_from_prompt(caption=CAPTION, steps=STEPS, wait=False) == {'FINISHED'}
    job = tasks.job_of(obj)
    run_until(tasks, lambda: job.step >= held)
    addon_utils.disable(harness.PACKAGE)
    try:
        assert waits.wait(job.process.process) == 3  # cancelled by SIGTERM, after a checkpoint
        assert (job.job_dir / protocol.CHECKPOINT_FILE).is_file() and tasks.JOBS == {}
        assert not bpy.app.timers.is_registered(tasks.tick)
    finally:
        addon_utils.enable(harness.PACKAGE, default_set=True)


def test_set_up_backend_runs_its_commands_in_turn_and_says_how_they_end(tasks, tmp_path):
    done = []
    tasks.start_setup([[sys.executable, "-c", "print('making the environment')"],
                       [sys.executable, "-c", "print('installing')"]], tmp_path / "setup.log", lambda: done.append(1))
    run_until(tasks, lambda: not tasks.SETUP.live)
    assert tasks.SETUP.message == "The backend is set up" and done == [1]
    tasks.start_setup([[sys.executable, "-c", "import sys; sys.exit('no network')"]], tmp_path / "setup.log",
                      lambda: done.append(2))
    run_until(tasks, lambda: not tasks.SETUP.live)
    assert "failed (exit code 1): no network" in tasks.SETUP.message and done == [1]


class Layout:
    """Stands in for UILayout (headless Blender cannot draw): records the calls, checks the names."""

    def __init__(self, calls):
        self.calls = calls

    def __getattr__(self, name):
        def call(*args, **kwargs):
            import bpy
            if name == "operator":
                assert hasattr(bpy.ops.mkt, args[0].split(".")[1]), args[0]
            if name == "prop":
                assert args[1] in args[0].bl_rna.properties, args[1]
            if "icon" in kwargs:
                assert kwargs["icon"] in bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items
            self.calls.append((name, args, kwargs))
            return Layout(self.calls)
        return call


def drawn(draw, context, **owner) -> tuple[list, list]:
    """(operators, texts) a draw function shows; `owner`: attributes of its `self` besides the layout."""
    calls = []
    draw(SimpleNamespace(layout=Layout(calls), **owner), context)
    return ([c[1][0] for c in calls if c[0] == "operator"],
            [c[2].get("text", "") for c in calls if c[0] in ("label", "progress")])


def test_panel_status_bar_and_preferences_show_each_state(bpy, extension, prefs, tasks, tmp_path):
    obj = modal_letter(bpy)
    panel = extension.panels.sidebar.MKT_PT_prompt
    status = extension.panels.status.draw
    operators, _ = drawn(panel.draw, bpy.context)
    assert operators == ["mkt.animate_from_prompt"]
    job = tasks.PromptJob(obj, tmp_path, sys.executable, STEPS)  # queued, never started
    tasks.JOBS[obj.session_uid] = job
    operators, texts = drawn(panel.draw, bpy.context)
    assert operators == ["mkt.cancel_prompt"] and "Waiting" in texts[0]
    job.status, job.step, job.eta_s = tasks.RUNNING, 3, 75.0
    assert drawn(status, bpy.context)[1] == [f"{obj.name}: Step 3/{STEPS}, 1 min 15 s left"]
    job.status, job.message = tasks.FAILED, "The backend was killed (SIGKILL) at step 3; Resume continues " * 3
    (tmp_path / protocol.CHECKPOINT_FILE).touch()
    obj.modal_letter.prompt.job_dir, obj.modal_letter.prompt.caption = str(tmp_path), CAPTION
    operators, texts = drawn(panel.draw, bpy.context)
    assert operators == ["mkt.animate_from_prompt", "mkt.resume_prompt", "mkt.apply_prompt_result"]
    assert max(len(t) for t in texts) < 60 and texts[0].startswith("The backend was killed")  # wrapped
    assert drawn(status, bpy.context) == ([], [])
    operators, _ = drawn(type(prefs).draw, bpy.context, bl_rna=prefs.bl_rna, prior=prefs.prior)
    assert operators == ["mkt.setup_backend"]
