"""Benchmark: file sizes and export time of K and a 10-glyph title, 48 frames per loop.

`python -m modal_core.export.bench [--frames 48] [--size 512] [--repeat 3]`
Goal: the 10-glyph, 48-frame Lottie under 1 MB, written in under 2 s. "frames" is the drive
played on every glyph's modal curve (what Blender's frame changes give the operator); "write" is
framing, merging segments, dropping keys and writing the file. Times are medians of `repeat`.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from ..drive.presets import PRESETS, preset_drive
from ..geometry.glyph import load_glyph
from ..geometry.typefaces import default_font
from ..modes.curve_modes import modal_curve
from .frames import DEFAULT_TOLERANCE, frame_loop
from .lottie import write_lottie
from .sources import curve_frames
from .svg import write_svg

TITLE = "MODALTYPES"
ADVANCE = 1.1  # glyph heights between letters' origins (the test title's spacing, roughly a font's)


def _median_time(work, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = work()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), out


def bench(text: str, frames: int, size: int, repeat: int, folder: Path) -> dict:
    curves = [modal_curve(load_glyph(default_font(), c), c) for c in text]
    presets = list(PRESETS)
    drives = [preset_drive(presets[i % len(presets)], c.basis.modes, seed=i) for i, c in enumerate(curves)]
    height = max(float(np.ptp(c.outline.control_points[:, 1])) for c in curves)

    def make_frames():
        return [curve_frames(c, d, frames, f"{ch}{i}", offset=(ADVANCE * height * i, 0.0))
                for i, (ch, c, d) in enumerate(zip(text, curves, drives))]

    frames_time, glyphs = _median_time(make_frames, repeat)
    # every letter as many px tall as K alone: a title's picture is as many times wider
    size = size if len(text) == 1 else round(size * ADVANCE * len(text))
    row = {"text": text, "glyphs": len(text), "frames": frames, "frames_s": frames_time, "size": size}
    for kind, write, suffix in (("lottie", write_lottie, ".json"), ("svg", write_svg, ".svg")):
        path = folder / f"{text}{suffix}"
        seconds, _ = _median_time(lambda: write(frame_loop(glyphs, 24.0, size=size, y_up=True), path), repeat)
        row[f"{kind}_kb"], row[f"{kind}_s"] = path.stat().st_size / 1e3, seconds
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m modal_core.export.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--size", type=int, default=512, help="px of K's height; a title is as wide as its letters")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        rows = [bench(text, args.frames, args.size, args.repeat, Path(folder)) for text in ("K", TITLE)]
    print(f"{args.frames} frames per loop, K's picture {args.size} px tall (a title's as many times wider), "
          f"tolerance {DEFAULT_TOLERANCE} px; "
          "goal: 10 glyphs' Lottie < 1000 kB and < 2 s")
    print(f"{'text':<12}{'glyphs':>7}{'px':>7}{'frames s':>10}{'lottie kB':>11}{'lottie s':>10}{'svg kB':>9}{'svg s':>8}")
    for r in rows:
        print(f"{r['text']:<12}{r['glyphs']:>7}{r['size']:>7}{r['frames_s']:>10.3f}{r['lottie_kb']:>11.1f}{r['lottie_s']:>10.3f}"
              f"{r['svg_kb']:>9.1f}{r['svg_s']:>8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
