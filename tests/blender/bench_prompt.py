"""Benchmark: how long each timer tick holds Blender's interface while Animate from Prompt runs.

    python -m tests.blender.bench_prompt [--steps 20]

A real backend process on the tiny random prior (CPU), ticked as Blender's timer would tick it.
Goal (2-core CPU, the backend busy on both cores): under 20 ms per tick. The first image load of a
bpy session (ImBuf set-up, ~12 ms) lands in one tick; a windowed Blender has done it at start-up.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from sds_backend.priors import write_tiny_pipeline
from tests.blender import harness


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.blender.bench_prompt", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20)
    args = parser.parse_args(argv)
    extension = harness.start()
    import bpy

    tasks = extension.operators.tasks
    with tempfile.TemporaryDirectory() as folder:
        prefs = bpy.context.preferences.addons[harness.PACKAGE].preferences
        prefs.backend_python, prefs.device = sys.executable, 'cpu'
        prefs.model = str(write_tiny_pipeline(Path(folder) / "tiny"))
        bpy.ops.wm.read_homefile(use_empty=True)
        harness.text_object("K")
        bpy.ops.mkt.compute_modes()
        bpy.ops.mkt.animate_from_prompt(caption="a letter kicking a ball", steps=args.steps, wait=False)
        job = tasks.job_of(bpy.context.active_object)
        ticks = np.sort(harness.run_until(tasks, lambda: not job.live))
    print(f"{'ticks':>6} {'median':>9} {'p95':>9} {'2nd slowest':>12} {'slowest':>9}   (ms, {job.status})")
    print(f"{len(ticks):>6} {np.median(ticks):>9.2f} {np.percentile(ticks, 95):>9.2f} {ticks[-2]:>12.2f} "
          f"{ticks[-1]:>9.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
