"""Benchmark of live text (not a timed test): Compute Modes on a ten-glyph title solved anew, again
with nothing changed, and after retyping one letter, which solves only that glyph (the others come
from the shape cache); medians over repeats. Then a 100-glyph title computed as the timer runs it,
solved anew in the solver processes, without a drive and with a wave preset played again: how
long the interface is held at a time (reading the text, the longest tick while solving, making and
playing, putting it in place, pushing its undo step) and in all.

    python -m tests.blender.bench_title [--repeat 5]

Goals (2-core CPU): MODALTYPES solved anew ≤ 1 s, retyping one of its letters ≤ 0.3 s, 100 glyphs
never holding the interface longer than 0.1 s at a time.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from tests.blender import harness

TITLES = (("MODALTYPES", "MODALTYPEZ"), ("HELLO WORLD", "HELLO WORLT"))
LONG = "MODALTYPES" * 10  # 100 glyphs


def stepped(extension, text) -> dict:
    """A title's Compute Modes as the timer runs it: how long reading the text and each tick hold the
    interface (ms), by the phase a tick began in (solving, making, playing the carried drive)."""
    import bpy
    modes, tasks = extension.operators.modes, extension.operators.tasks
    start = time.perf_counter()
    glyphs = extension.operators.letter.text_glyphs(text, bpy.context.evaluated_depsgraph_get())
    job = modes.title_compute(text, glyphs)
    times = {"read": time.perf_counter() - start, "solve": 0.0, "make": 0.0, "play": 0.0, "swap": 0.0, "undo": 0.0}
    while job.live:
        phase = "swap" if job.steps_done == job.steps - 1 else ("solve", "make", "play")[job.steps_done // len(glyphs)]
        began = time.perf_counter()
        job.update(tasks.STEP_BUDGET)
        times[phase] = max(times[phase], time.perf_counter() - began)
        time.sleep(tasks.COMPUTE_TICK)  # the timer's interval: the solver processes go on meanwhile
    assert job.status == tasks.DONE and job.undo_pending, job.message
    began = time.perf_counter()
    job.push_undo()  # the timer's next tick: Undo Push evaluates every new glyph
    times["undo"] = time.perf_counter() - began
    times["total"] = time.perf_counter() - start
    return {"glyphs": len(glyphs), **{k: v * 1e3 for k, v in times.items()}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.blender.bench_title", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    extension = harness.start()
    import bpy
    cache = extension.operators.live_text.MODE_CACHE

    def compute(text, body=None, clear=False):
        if body is not None:
            text.data.body = body
        if clear:
            cache.clear()
        bpy.context.view_layer.objects.active = text
        start = time.perf_counter()
        assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
        return time.perf_counter() - start, extension.operators.tasks.COMPUTES[text.session_uid].solved

    rows = []
    for body, retyped in TITLES:
        bpy.ops.wm.read_homefile(use_empty=True)
        text = harness.text_object(body)
        compute(text)  # warm: imports
        bpy.ops.mkt.apply_title_preset(preset='wave', stagger=0.5)
        cold = [compute(text, body, clear=True) for _ in range(args.repeat)]
        same = [compute(text, body) for _ in range(args.repeat)]
        retype = []
        for _ in range(args.repeat):
            compute(text, body)
            retype.append(compute(text, retyped))
        for label, runs in (("solved anew", cold), ("nothing changed", same), ("one letter retyped", retype)):
            rows.append((body, label, runs[0][1], np.median([t for t, _ in runs]) * 1e3))

    print(f"\nBlender {bpy.app.version_string}, built-in font, {os.cpu_count()} cores; medians of {args.repeat} "
          "runs, a wave preset carried over each time\n")
    header = f"{'title':<13}{'Compute Modes':<22}{'glyphs solved':>14}{'ms':>9}"
    print(header + "\n" + "-" * len(header))
    for body, label, solved, ms in rows:
        print(f"{body:<13}{label:<22}{solved:>14}{ms:>9.0f}")

    bpy.ops.wm.read_homefile(use_empty=True)
    cache.clear()
    text = harness.text_object(LONG)
    first = stepped(extension, text)
    bpy.context.view_layer.objects.active = bpy.data.objects["Text Modes"]
    assert bpy.ops.mkt.apply_title_preset(preset='wave', stagger=0.5) == {'FINISHED'}
    carried = []
    for _ in range(args.repeat):
        cache.clear()
        carried.append(stepped(extension, text))
    print(f"\n{first['glyphs']} glyphs as the timer runs them, solved anew: the longest block of the interface "
          f"(ms), in all (s); medians of {args.repeat} runs where the title's wave preset is played again\n")
    header = (f"{'':<16}{'reading the text':>17}{'a tick solving':>16}{'making':>8}{'playing':>9}{'the swap':>10}"
              f"{'undo step':>11}{'in all':>8}")
    print(header + "\n" + "-" * len(header))
    for label, chosen in (("no drive", [first]), ("wave carried", carried)):
        print(f"{label:<16}" + "".join(f"{np.median([r[k] for r in chosen]):>{w}.0f}" for k, w in
                                       (("read", 17), ("solve", 16), ("make", 8), ("play", 9), ("swap", 10),
                                        ("undo", 11)))
              + f"{np.median([r['total'] for r in chosen]) / 1e3:>8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
