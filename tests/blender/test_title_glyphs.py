"""Titles with punctuation become titles (a hyphen, a full stop: glyphs with no letter stroke), and a
title that fails while its glyphs are made leaves nothing of itself behind."""
import os

import pytest

from tests.blender.test_title import compute_title, glyphs, title_text


@pytest.mark.parametrize("body,count", [("Hi.", 3), ("e-mail", 6), ("A-B", 3), ("v2.0", 4)])
def test_punctuation_makes_a_title(bpy, extension, body, count):
    title = compute_title(bpy, title_text(bpy, body))
    made = glyphs(extension, title)
    assert "".join(g.modal_letter.letter for g in made) == body and len(made) == count
    assert bpy.ops.mkt.apply_title_preset(preset='wave') == {'FINISHED'}


def test_a_title_that_fails_half_made_leaves_nothing_behind(bpy, extension, monkeypatch):
    text = title_text(bpy, "HELLO")
    before = (set(bpy.data.objects), set(bpy.data.collections), set(bpy.data.curves))
    title_module = extension.operators.title
    made = []

    def failing(*args, **kwargs):  # the third glyph fails as a full disk or a bug would
        if len(made) == 2:
            raise MemoryError("out of memory while making the third glyph")
        made.append(real(*args, **kwargs))
        return made[-1]

    real = title_module.make_modal_letter
    monkeypatch.setattr(title_module, "make_modal_letter", failing)
    bpy.context.view_layer.objects.active = text
    with pytest.raises(RuntimeError, match="out of memory"):
        bpy.ops.mkt.compute_modes()
    assert len(made) == 2
    assert (set(bpy.data.objects), set(bpy.data.collections)) == before[:2]
    assert set(bpy.data.curves) == before[2]


def _stepped(bpy, extension, text):
    glyphs = extension.operators.letter.text_glyphs(text, bpy.context.evaluated_depsgraph_get())
    return extension.operators.modes.title_compute(text, glyphs)


def _scene(bpy):
    return ({o.name for o in bpy.data.objects}, {c.name for c in bpy.data.collections},
            {c.name for c in bpy.data.curves})


def test_a_titles_compute_modes_runs_a_step_per_glyph_and_the_earlier_title_stays_till_the_end(bpy, extension):
    text = title_text(bpy, "HELLO")
    compute_title(bpy, text)
    earlier = _scene(bpy)
    text.data.body = "HULLO"
    job = _stepped(bpy, extension, text)
    assert job.steps == 11  # a solve and a make per glyph, then putting the title in place
    fractions, shown = [job.fraction], []
    while job.live:
        shown.append(job.progress_text)
        job.step()
        fractions.append(job.fraction)
        if job.live:  # meanwhile the earlier title is whole and keeps its names
            assert all(earlier_set <= now for earlier_set, now in zip(earlier, _scene(bpy)))
            assert "Text Modes 02 E" in bpy.data.objects
    assert fractions == [i / 11 for i in range(12)]
    assert shown[0] == "Solving glyph 1 of 5 ('H')" and shown[1] == "Solving glyph 2 of 5 ('U')"
    assert shown[5] == "Making glyph 1 of 5 ('H')" and shown[9] == "Making glyph 5 of 5 ('O')"
    assert shown[10] == "Putting the title in place"
    assert job.status == "done" and "5 glyphs" in job.message and "1 solved" in job.message
    title = bpy.context.active_object
    assert title.name == "Text Modes" and "".join(g.modal_letter.letter for g in glyphs(extension, title)) == "HULLO"
    assert [g.name for g in glyphs(extension, title)] == [f"Text Modes {i:02d} {c}" for i, c in enumerate("HULLO", 1)]
    assert "Text Modes 02 E" not in bpy.data.objects and len(bpy.data.collections) == 1


@pytest.mark.parametrize("steps", [2, 7, 12])  # while solving; while making; while the wave plays again
def test_a_cancelled_compute_modes_leaves_the_scene_and_the_earlier_title_as_they_were(bpy, extension, steps):
    tasks = extension.operators.tasks
    text = title_text(bpy, "HELLO")
    compute_title(bpy, text)
    bpy.ops.mkt.apply_title_preset(preset='wave')
    before = _scene(bpy)
    text.data.body = "HULLO"
    job = _stepped(bpy, extension, text)
    assert job.steps == 16  # a solve, a make and the wave played again per glyph, and the swap
    tasks.submit_compute(job)
    for _ in range(steps):
        job.step()
    assert job.steps_done == steps and job.live
    assert job.progress_text.startswith(("Solving", "Making", "Playing the drive on")[steps // 5])
    bpy.context.view_layer.objects.active = bpy.data.objects["Text Modes"]
    assert bpy.ops.mkt.cancel_compute() == {'FINISHED'}
    assert job.status == "cancelled" and not job.live and _scene(bpy) == before
    title = bpy.data.objects["Text Modes"]
    assert "".join(g.modal_letter.letter for g in glyphs(extension, title)) == "HELLO"
    assert title.modal_title.preset == 'wave'
    assert all(extension.operators.animation.is_driven(g) for g in glyphs(extension, title))  # still playing


def test_the_timer_runs_a_titles_compute_modes_to_its_end(bpy, extension):
    tasks = extension.operators.tasks
    job = _stepped(bpy, extension, title_text(bpy, "KAB"))
    tasks.submit_compute(job)
    seen = []
    tasks.wait(job, report=seen.append)
    assert job.status == "done" and seen[-1].startswith("Compute Modes, 'Text': 'Text Modes': 3 glyphs")
    assert [g.modal_letter.letter for g in glyphs(extension, bpy.data.objects["Text Modes"])] == list("KAB")


def test_a_titles_glyphs_are_solved_in_the_solver_processes(bpy, extension, monkeypatch):
    modes = extension.operators.modes
    monkeypatch.setattr(modes, "solve_glyph", lambda source: pytest.fail(f"{source.where} was solved in Blender"))
    title = compute_title(bpy, title_text(bpy, "KAB"))
    assert [g.modal_letter.letter for g in glyphs(extension, title)] == list("KAB")
    assert modes.solvers().pids() and all(pid != os.getpid() for pid in modes.solvers().pids())


def test_where_no_solver_process_can_start_the_title_is_solved_in_blender_and_says_so(bpy, extension, monkeypatch):
    modes = extension.operators.modes
    unavailable = modes.SolverPool(1, python="/nonexistent/python3")
    monkeypatch.setattr(modes, "_SOLVERS", unavailable)
    try:
        title = compute_title(bpy, title_text(bpy, "KAB"))
    finally:
        unavailable.close()
    assert [g.modal_letter.letter for g in glyphs(extension, title)] == list("KAB")
    job = extension.operators.tasks.COMPUTES[bpy.data.objects["Text"].session_uid]
    assert job.solved == 3
    [warning] = [w for w in job.warnings if "could not start" in w]
    assert "/nonexistent/python3" in warning and warning.endswith("solved in Blender instead")
