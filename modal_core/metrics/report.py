"""The "must show" figures of the metrics issue, reproduced from the bundled bank.

`python -m modal_core.metrics.report [--faces SLUG,...] [--seeds 4] [--json PATH]`

1. The matcher on clean glyphs: every face's 26 letters read with that face's family held out
   (the paper's matcher: 88 %).
2. The stroke width the moves & legible bar is set from (the paper: 14.7 % of glyph size).
3. The paper's basis claims that need no video model, per letter and face: the share of a part
   eigenmode's energy that repeats earlier modes when nothing is orthogonalized (the paper: over
   80 %); Concentration of hand-driven random drives (seeded, no prior) with the full basis
   against global modes only (the paper, optimized drives: 0.39 against 0.48); and the power the
   same harmonic drive puts above the third harmonic against a free per-frame drive of the same
   size (the paper: 0.0004 against 0.186).

About a minute of CPU for all 14 faces on 2 cores, most of it the two bases of 364 glyphs.
"""
from __future__ import annotations

import argparse
import json
import warnings
from dataclasses import dataclass

import numpy as np

from ..drive.periodic import A_MAX, HARMONICS, Drive, phase_groups
from ..geometry.typefaces import typeface_bank
from ..modes.basis import BasisOptions, ModalBasis, compute_basis
from .bank import ALPHABET, bank_glyphs
from .clip import Clip
from .matcher import bank_accuracy
from .motion import harmonic_power, motion_metrics
from .stroke import letter_stroke_widths, moves_bar

DRIVE_AMPLITUDE = A_MAX / 4  # px, the spread of a hand drive's amplitudes: well inside tanh's linear range
PIECES_PER_SEGMENT = 8


def random_drive(basis: ModalBasis, rng: np.random.Generator) -> Drive:
    """Amplitudes and per-part phases drawn at random: the basis driven by hand, no prior."""
    group, names = phase_groups(basis.modes)
    return Drive(rng.normal(0.0, DRIVE_AMPLITUDE, (basis.n_modes, HARMONICS)),
                 rng.uniform(0.0, 2 * np.pi, len(names)), group)


def free_coefficients(coefficients: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The free per-frame drive: every frame's coefficient drawn on its own, each mode as large (RMS)
    as in `coefficients`."""
    free = rng.normal(size=coefficients.shape)
    return free * np.sqrt((coefficients ** 2).mean(axis=0) / (free ** 2).mean(axis=0))


def outline_modes(basis: ModalBasis):
    """The basis's flattened outline (canvas px), its modes there (Q, 2, n_modes), its contour ids."""
    contours = basis.outline.flatten(PIECES_PER_SEGMENT)
    rest = np.vstack(contours)
    return rest, basis.at_points(rest), np.repeat(np.arange(len(contours)), [len(c) for c in contours])


def driven_clip(basis: ModalBasis, coefficients: np.ndarray, modes=None) -> Clip:
    """The basis's outline displaced by coefficients (T, n_modes), one frame per row; `modes` is
    `outline_modes(basis)` when the caller drives one basis many times."""
    rest, displacement, ids = modes or outline_modes(basis)
    return Clip(rest + np.einsum("qdm,tm->tqd", displacement, coefficients), ids, letter=basis.letter)


@dataclass(frozen=True)
class GlyphClaims:
    slug: str
    letter: str
    redundancy: float  # mean share of a part eigenmode's energy in the span of earlier modes
    concentration_full: list[float]  # one per seed
    concentration_global_only: list[float]
    above_third_harmonic: list[float]  # power share above k = 3, harmonic drive on the full basis
    above_third_free: list[float]  # the same with a free per-frame drive


def glyph_claims(slug: str, letter: str, outline, seeds: int) -> GlyphClaims:
    full = compute_basis(outline, letter)
    global_only = compute_basis(outline, letter, BasisOptions(global_only=True))
    full_modes, global_modes = outline_modes(full), outline_modes(global_only)
    conc_full, conc_global, harmonic, free = [], [], [], []
    for seed in range(seeds):
        drive = random_drive(full, np.random.default_rng(seed))
        coefficients = drive.coefficients(drive.loop_times())
        metrics = motion_metrics(driven_clip(full, coefficients, full_modes))
        conc_full.append(metrics.concentration)
        harmonic.append(float(metrics.harmonic_power[3]))
        free_clip = driven_clip(full, free_coefficients(coefficients, np.random.default_rng(seed)), full_modes)
        free.append(_above_third(free_clip))
        drive = random_drive(global_only, np.random.default_rng(seed))
        conc_global.append(motion_metrics(driven_clip(global_only, drive.coefficients(drive.loop_times()),
                                                      global_modes)).concentration)
    return GlyphClaims(slug, letter, full.redundancy, conc_full, conc_global, harmonic, free)


def _above_third(clip: Clip) -> float:
    power = harmonic_power(clip.points - clip.rest_shape(), clip.outline_weights())
    return float(power[4:].sum() / power[1:].sum())


def basis_claims(slugs: list[str], seeds: int) -> list[GlyphClaims]:
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every table letter has its parts; a fallback would be a bug
        for glyph in bank_glyphs():
            if glyph.slug in slugs:
                rows.append(glyph_claims(glyph.slug, glyph.letter, glyph.outline, seeds))
    return rows


def _print_matcher():
    faces = bank_accuracy()
    print("1. Reads as letter on clean glyphs, each face's family held out (paper: 88 %)")
    print(f"   {'face':<18}{'family':<18}{'accuracy':>9}  misses (letter→read as)")
    for f in faces:
        misses = " ".join(f"{c}→{r or '∅'}" for c, r in f.misses.items())
        print(f"   {f.slug:<18}{f.family:<18}{100 * f.accuracy:>8.1f}%  {misses}")
    correct = sum(len(ALPHABET) - len(f.misses) for f in faces)
    total = len(ALPHABET) * len(faces)
    print(f"   {'overall':<36}{100 * correct / total:>8.1f}%  ({correct}/{total})\n")
    return {"faces": [{"slug": f.slug, "family": f.family, "accuracy": f.accuracy, "misses": f.misses}
                      for f in faces], "overall": correct / total}


def _print_stroke():
    measures = [s for c in ALPHABET for s in letter_stroke_widths(c)]
    in_radii = 100 * np.median([s.in_radii for s in measures])
    in_heights = 100 * np.median([s.in_heights for s in measures])
    bars = {c: moves_bar(c) for c in ALPHABET}
    low, high = min(bars, key=bars.get), max(bars, key=bars.get)
    print("2. Stroke width of the bank (2 × median medial-axis radius), median over all glyphs")
    print(f"   {in_radii:.1f} % of the letter's radius, {in_heights:.1f} % of its height "
          "(paper: 14.7 % of glyph size)")
    print(f"   moves & legible bar, half the letter's median stroke, in % of radius: "
          f"{bars[low]:.1f} ({low}) to {bars[high]:.1f} ({high})\n")
    return {"median_in_radii": in_radii / 100, "median_in_heights": in_heights / 100, "bars": bars}


def _print_claims(rows: list[GlyphClaims], seeds: int):
    redundancy = np.array([r.redundancy for r in rows])
    per_letter = {c: float(np.mean([r.redundancy for r in rows if r.letter == c])) for c in ALPHABET}
    low, high = min(per_letter, key=per_letter.get), max(per_letter, key=per_letter.get)
    full = np.array([r.concentration_full for r in rows])
    global_only = np.array([r.concentration_global_only for r in rows])
    harmonic = np.array([r.above_third_harmonic for r in rows])
    free = np.array([r.above_third_free for r in rows])
    n_faces = len({r.slug for r in rows})
    print(f"3. Basis claims over {len(rows)} glyphs ({n_faces} faces × 26 letters), drives seeded 0..{seeds - 1}")
    print(f"   redundancy without orthogonalization (paper: > 80 %): mean {100 * redundancy.mean():.1f} %, "
          f"glyphs {100 * redundancy.min():.1f}-{100 * redundancy.max():.1f} %, "
          f"per-letter means {100 * per_letter[low]:.1f} % ({low}) to {100 * per_letter[high]:.1f} % ({high})")
    print("   per letter: " + " ".join(f"{c} {100 * v:.0f}" for c, v in per_letter.items()))
    print(f"   Concentration, random hand drives (paper, optimized: 0.39 full vs 0.48 global-only): "
          f"median {np.median(full):.3f} full vs {np.median(global_only):.3f} global-only; "
          f"full lower in {int((full < global_only).sum())} of {full.size} drives, "
          f"in {int((full.mean(1) < global_only.mean(1)).sum())} of {len(rows)} glyphs on average")
    print(f"   power above k = 3 (paper: 0.0004 harmonic vs 0.186 free): median {np.median(harmonic):.5f} "
          f"harmonic vs {np.median(free):.3f} free, harmonic lower in {int((harmonic < free).sum())} of {free.size}")
    return {"redundancy_mean": float(redundancy.mean()), "redundancy_per_letter": per_letter,
            "concentration_full_median": float(np.median(full)),
            "concentration_global_only_median": float(np.median(global_only)),
            "full_lower_drives": int((full < global_only).sum()), "drives": int(full.size),
            "above_third_harmonic_median": float(np.median(harmonic)),
            "above_third_free_median": float(np.median(free)),
            "glyphs": [vars(r) for r in rows]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m modal_core.metrics.report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", default=",".join(f.slug for f in typeface_bank()),
                        help="face slugs for the basis claims (default: all bundled)")
    parser.add_argument("--seeds", type=int, default=4, help="random drives per glyph and basis")
    parser.add_argument("--json", metavar="PATH", help="also write every number to this JSON file")
    args = parser.parse_args(argv)
    out = {"matcher": _print_matcher(), "stroke": _print_stroke(),
           "basis": _print_claims(basis_claims(args.faces.split(","), args.seeds), args.seeds)}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
