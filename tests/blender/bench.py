"""Benchmarks of the extension in Blender (not timed tests): medians over repeats.

    python -m tests.blender.bench [--repeat 7]

Goals (2-core CPU): Compute Modes on a 4-part letter under 0.5 s including the shape keys; a
frame change with every mode driven under 2 ms; baking a 48-frame loop.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from tests.blender import harness

LETTERS = ("E", "M", "K")  # E and M have four parts, K three


def timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.blender.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args(argv)
    harness.start()
    import bpy

    rows = []
    for letter in LETTERS:
        bpy.ops.wm.read_homefile(use_empty=True)
        harness.text_object(letter)
        bpy.ops.mkt.compute_modes()  # warm: imports, caches
        compute = [timed(bpy.ops.mkt.compute_modes) for _ in range(args.repeat)]
        obj = bpy.context.active_object
        settings = obj.modal_letter
        settings.loop_frames = 48
        bpy.ops.mkt.apply_preset(preset='gait')
        scene = bpy.context.scene
        frames = []
        for _ in range(args.repeat):
            frames += [timed(lambda f=f: scene.frame_set(f)) for f in range(1, 49)]
        bake = []
        for _ in range(args.repeat):
            bake.append(timed(bpy.ops.mkt.bake_drive))
            bpy.ops.mkt.unbake_drive()
        rows.append((letter, len(settings.parts), len(settings.modes),
                     sum(len(s.bezier_points) for s in obj.data.splines), obj.data.resolution_u,
                     np.median(compute) * 1e3, np.median(frames) * 1e3, np.median(bake) * 1e3))

    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")),
               platform.processor()) if os.path.exists("/proc/cpuinfo") else platform.processor()
    print(f"\nBlender {bpy.app.version_string}, built-in font, {os.cpu_count()} cores: {cpu}")
    print(f"medians of {args.repeat} runs (frame change: {args.repeat} x 48 frames)\n")
    header = f"{'letter':<7}{'parts':>6}{'modes':>6}{'points':>7}{'res':>4}" \
             f"{'Compute Modes ms':>18}{'frame change ms':>17}{'bake 48 frames ms':>19}"
    print(header + "\n" + "-" * len(header))
    for letter, parts, modes, points, res, compute, frame, bake in rows:
        print(f"{letter:<7}{parts:>6}{modes:>6}{points:>7}{res:>4}{compute:>18.1f}{frame:>17.3f}{bake:>19.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
