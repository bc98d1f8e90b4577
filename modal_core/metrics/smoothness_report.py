"""The smoothness report: every preset on K A R S W in every bank face, and every mode alone.

`python -m modal_core.metrics.smoothness_report [--faces SLUG,...] [--letters KARSW] [--json PATH]`

Each clip is one loop of FRAMES frames of a preset at its default strength, measured on the curve
as Blender draws it (`ModalCurve.drawn`): Crease E, new inflections, sharpest new bend and stroke
width change (`metrics.smoothness`), next to Global and Articulated (`metrics.motion`, % of the
letter's radius) on the same samples. Then each mode of each letter alone at slider 0.3 and 1.
The last lines hold the issue's bars: mean E ≤ 15°, no new bend sharper than 5 px, < 0.5 new
inflections per frame, stroke width within 20 %.
"""
from __future__ import annotations

import argparse
import json
import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..drive.periodic import FRAMES_PER_LOOP
from ..drive.presets import PRESETS, preset_drive
from ..geometry.glyph import load_glyphs
from ..geometry.typefaces import typeface_bank
from ..modes.curve_modes import ModalCurve, modal_curve
from .clip import Clip
from .motion import motion_metrics
from .smoothness import Smoothness, StrokeCheck, smoothness

LETTERS = "KARSW"
SLIDER_POSES = (0.3, 1.0)
BARS = {"crease": 15.0, "sharpest_new_bend": 5.0, "new_inflections": 0.5, "stroke_width_change": 0.2}


@dataclass
class ClipRow:
    face: str
    letter: str
    preset: str
    smooth: Smoothness
    global_motion: float
    articulated: float


@dataclass
class ModeRow:
    face: str
    letter: str
    mode: str
    slider: float
    smooth: Smoothness


def preset_row(curve: ModalCurve, rest, face: str, letter: str, preset: str, strength: float = 1.0,
               joints=None, strokes=None, check=None) -> ClipRow:
    drive = preset_drive(preset, curve.basis.modes, strength=strength, joints=joints, strokes=strokes, check=check)
    alphas = drive.coefficients(drive.loop_times(FRAMES_PER_LOOP))
    frames = curve.drawn(alphas)
    points = np.concatenate(frames, axis=1)
    ids = np.repeat(np.arange(len(frames)), [f.shape[1] for f in frames])
    motion = motion_metrics(Clip(points, ids))
    return ClipRow(face, letter, preset, smoothness(rest, frames), motion.global_motion, motion.articulated)


def mode_rows(curve: ModalCurve, rest, face: str, letter: str) -> list[ModeRow]:
    rows = []
    for m, mode in enumerate(curve.basis.modes):
        for slider in SLIDER_POSES:
            alpha = np.zeros(curve.basis.n_modes)
            alpha[m] = slider * curve.key_units[m]
            # a pose: the same frame twice, so the measure's per-frame mean is the pose's own
            rows.append(ModeRow(face, letter, mode.name, slider, smoothness(rest, curve.drawn([alpha, alpha]))))
    return rows


def measure(faces, letters: str = LETTERS, presets=tuple(PRESETS), with_modes: bool = True):
    clips, modes = [], []
    for face in faces:
        for letter, outline in zip(letters, load_glyphs(face.path, letters)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                curve = modal_curve(outline, letter)
            rest = curve.drawn_rest()
            # as Blender's Apply Preset plays them
            joints, strokes, check = curve.basis.joints(), curve.stroke_rates(), StrokeCheck.of_curve(curve)
            clips += [preset_row(curve, rest, face.slug, letter, p, joints=joints, strokes=strokes, check=check)
                      for p in presets]
            if with_modes:
                modes += mode_rows(curve, rest, face.slug, letter)
    return clips, modes


def summary(clips: list[ClipRow]) -> dict:
    e = np.array([c.smooth.crease for c in clips])
    return {
        "clips": len(clips),
        "mean_crease": float(e.mean()),
        "worst_crease": float(e.max()),
        "clips_with_bend_under_5px": int(sum(c.smooth.sharpest_new_bend < BARS["sharpest_new_bend"] for c in clips)),
        "sharpest_new_bend": float(min(c.smooth.sharpest_new_bend for c in clips)),
        "mean_new_inflections": float(np.mean([c.smooth.new_inflections for c in clips])),
        "worst_stroke_width_change": float(max(c.smooth.stroke_width_change for c in clips)),
        "mean_articulated": float(np.mean([c.articulated for c in clips])),
        "mean_global": float(np.mean([c.global_motion for c in clips])),
    }


def meets_bars(s: dict) -> dict:
    return {"mean E ≤ 15°": s["mean_crease"] <= BARS["crease"],
            "no new bend < 5 px": s["clips_with_bend_under_5px"] == 0,
            "< 0.5 new inflections/frame": s["mean_new_inflections"] < BARS["new_inflections"],
            "stroke width within 20 %": s["worst_stroke_width_change"] <= BARS["stroke_width_change"]}


def _print_clips(clips: list[ClipRow]):
    print(f"{'face':18} {'ltr':3} {'preset':8} {'E °':>7} {'worst':>7} {'infl':>5} {'bend px':>8} "
          f"{'width':>6} {'global':>7} {'artic':>6}")
    for c in clips:
        s = c.smooth
        print(f"{c.face:18} {c.letter:3} {c.preset:8} {s.crease:7.1f} {s.crease_worst:7.1f} {s.new_inflections:5.2f} "
              f"{s.sharpest_new_bend:8.1f} {s.stroke_width_change:6.1%} {c.global_motion:7.2f} {c.articulated:6.2f}")


def _print_summary(clips: list[ClipRow]):
    print(f"\n{'preset':10} {'clips':>5} {'mean E':>7} {'worst E':>8} {'<5px':>5} {'infl':>5} {'width':>6} {'artic':>6}")
    for name in [*dict.fromkeys(c.preset for c in clips), "all"]:
        s = summary([c for c in clips if name in ("all", c.preset)])
        print(f"{name:10} {s['clips']:5d} {s['mean_crease']:7.1f} {s['worst_crease']:8.1f} "
              f"{s['clips_with_bend_under_5px']:5d} {s['mean_new_inflections']:5.2f} "
              f"{s['worst_stroke_width_change']:6.1%} {s['mean_articulated']:6.2f}")
    for bar, ok in meets_bars(summary(clips)).items():
        print(f"  {'met ' if ok else 'MISSED'} {bar}")


def _print_modes(rows: list[ModeRow]):
    print(f"\n{'face':18} {'mode':26} " + " ".join(f"{'E@' + str(v):>7} {'bend':>6}" for v in SLIDER_POSES))
    for i in range(0, len(rows), len(SLIDER_POSES)):
        group = rows[i:i + len(SLIDER_POSES)]
        print(f"{group[0].face:18} {group[0].letter + '.' + group[0].mode:26} "
              + " ".join(f"{r.smooth.crease:7.1f} {r.smooth.sharpest_new_bend:6.1f}" for r in group))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m modal_core.metrics.smoothness_report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", help="comma-separated bank slugs (default: every face)")
    parser.add_argument("--letters", default=LETTERS)
    parser.add_argument("--presets", default=",".join(PRESETS))
    parser.add_argument("--no-modes", action="store_true", help="skip the per-mode table")
    parser.add_argument("--json", help="also write every row here")
    args = parser.parse_args(argv)
    faces = typeface_bank()
    if args.faces:
        wanted = args.faces.split(",")
        faces = [f for f in faces if f.slug in wanted]
    start = time.perf_counter()
    clips, modes = measure(faces, args.letters, tuple(args.presets.split(",")), not args.no_modes)
    _print_clips(clips)
    if modes:
        _print_modes(modes)
    _print_summary(clips)
    print(f"\n{len(clips)} clips, {len(modes)} poses in {time.perf_counter() - start:.0f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"summary": summary(clips),
                       "clips": [{"face": c.face, "letter": c.letter, "preset": c.preset, **c.smooth.to_dict(),
                                  "global": c.global_motion, "articulated": c.articulated} for c in clips],
                       "modes": [{"face": r.face, "letter": r.letter, "mode": r.mode, "slider": r.slider,
                                  **r.smooth.to_dict()} for r in modes]}, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
