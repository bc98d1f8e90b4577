"""`make demo`: the built-in font's K, computed, driven by a preset and rendered with Cycles.

Runs Blender headless (the bpy module) with the built extension installed in a throw-away user
folder, exactly as a designer would use it: Compute Modes, a preset, Set Up Render. Writes
`K_loop.gif` (one seamless loop), `K_strip.png` (eight frames of it side by side) and
`K_loop.blend` (which plays without the extension: its drivers are simple expressions).

    python -m tests.blender.demo --out out [--preset wave] [--frames 36] [--size 240]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from PIL import Image

from tests.blender import harness

STRIP_FRAMES = 8


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.blender.demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out"))
    parser.add_argument("--preset", default="wave")
    parser.add_argument("--frames", type=int, default=36, help="frames per loop")
    parser.add_argument("--size", type=int, default=240, help="image width and height in px")
    parser.add_argument("--samples", type=int, default=16)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    harness.start()
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0  # no K_loop.blend1 beside the file
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = args.size
    scene.render.resolution_percentage = 100
    scene.render.fps = 24
    scene.render.engine = 'CYCLES'
    scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = 'CPU', args.samples, False

    harness.text_object("K")
    bpy.ops.mkt.compute_modes()
    letter = bpy.context.active_object.modal_letter
    letter.loop_frames = args.frames
    bpy.ops.mkt.apply_preset(preset=args.preset)
    bpy.ops.mkt.setup_render()
    bpy.ops.wm.save_as_mainfile(filepath=str((args.out / "K_loop.blend").resolve()))

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        scene.render.filepath = f"{tmp}/frame_"
        scene.render.image_settings.file_format = 'PNG'
        bpy.ops.render.render(animation=True)
        frames = [Image.open(p).convert("RGB") for p in sorted(Path(tmp).glob("frame_*.png"))]
    print(f"rendered {len(frames)} frames at {args.size} px in {time.perf_counter() - start:.1f} s")

    gif = args.out / "K_loop.gif"
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=round(1000 / scene.render.fps), loop=0)
    picks = [frames[i * len(frames) // STRIP_FRAMES] for i in range(STRIP_FRAMES)]
    strip = Image.new("RGB", (args.size * STRIP_FRAMES, args.size))
    for i, frame in enumerate(picks):
        strip.paste(frame, (i * args.size, 0))
    strip.save(args.out / "K_strip.png")
    print(f"wrote {gif}, {args.out / 'K_strip.png'} and {args.out / 'K_loop.blend'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
