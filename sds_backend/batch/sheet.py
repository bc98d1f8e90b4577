"""The batch's contact sheet: per caption, an animated GIF grid of its jobs and a PNG strip (one row
of frames per job), drawn from each result.json's outlines on the job's canvas."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from modal_core.geometry.outline import CANVAS_SIZE, filled, winding_numbers
from modal_core.metrics.clip import clip_from_dict

from .. import protocol
from .spec import BatchJob, caption_tag

CELL = 128  # px per job (and per frame in the strip)
LABEL = 26  # px of label under each cell: two lines of PIL's built-in font
SUPERSAMPLE = 2  # ink sampled on a finer grid, then averaged: smooth edges without a rasterizer
FRAME_MS = 1000 // 12  # the GIF plays 12 frames a second


def ink_frames(result: dict) -> list[Image.Image]:
    """Each frame's ink, the whole layout canvas scaled into a CELL² greyscale image (black on white)."""
    clip = clip_from_dict(result, "result.json")
    side = CELL * SUPERSAMPLE
    centres = (np.arange(side) + 0.5) * CANVAS_SIZE / side
    xs, ys = np.meshgrid(centres, centres)
    grid = np.column_stack([xs.ravel(), ys.ravel()])
    frames = []
    for t in range(clip.n_frames):
        ink = filled(winding_numbers(grid, clip.frame_contours(t)), clip.fill_rule).reshape(side, side)
        coverage = ink.reshape(CELL, SUPERSAMPLE, CELL, SUPERSAMPLE).mean(axis=(1, 3))
        frames.append(Image.fromarray((255 * (1 - coverage)).astype(np.uint8), "L"))
    return frames


def label(job: BatchJob) -> str:
    """What tells a caption's jobs apart, in two lines of about 20 characters (a cell's width)."""
    return f"{job.letter} | {job.face[:16]}\n{job.variant[:12]} | s{job.seed} | {job.steps} st"


def _labelled(image: Image.Image, text: str) -> Image.Image:
    cell = Image.new("L", (CELL, CELL + LABEL), 255)
    cell.paste(image, (0, 0))
    ImageDraw.Draw(cell).text((2, CELL + 1), text, fill=0)
    return cell


def write_contact_sheets(out_dir: Path, jobs: list[tuple[BatchJob, dict]]) -> list[Path]:
    """One GIF and one PNG per caption of the finished `jobs` (entry, result) in OUT_DIR/contact_sheet/."""
    folder = out_dir / "contact_sheet"
    folder.mkdir(exist_ok=True)
    written = []
    by_caption: dict[str, list] = {}
    for job, result in jobs:
        by_caption.setdefault(job.caption, []).append((job, ink_frames(result)))
    for caption, cells in by_caption.items():
        tag = caption_tag(caption)
        columns = int(np.ceil(np.sqrt(len(cells))))
        rows = int(np.ceil(len(cells) / columns))
        n_frames = max(len(frames) for _, frames in cells)
        grid = []
        for t in range(n_frames):
            sheet = Image.new("L", (columns * CELL, rows * (CELL + LABEL)), 255)
            for i, (job, frames) in enumerate(cells):
                sheet.paste(_labelled(frames[t % len(frames)], label(job)),
                            ((i % columns) * CELL, (i // columns) * (CELL + LABEL)))
            grid.append(sheet)
        gif = folder / f"{tag}.gif"
        protocol.write_atomic(gif, lambda tmp: grid[0].save(tmp, format="GIF", save_all=True, append_images=grid[1:],
                                                            duration=FRAME_MS, loop=0), ".tmp.gif")
        strip = Image.new("L", (n_frames * CELL, len(cells) * (CELL + LABEL)), 255)
        for row, (job, frames) in enumerate(cells):
            for t, frame in enumerate(frames):
                strip.paste(_labelled(frame, label(job) if t == 0 else f"frame {t}"), (t * CELL, row * (CELL + LABEL)))
        png = folder / f"{tag}.png"
        protocol.write_atomic(png, lambda tmp: strip.save(tmp, format="PNG"), ".tmp.png")
        written += [gif, png]
    return written
