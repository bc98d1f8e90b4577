"""Command line: `python -m modal_core basis|gallery|parts ...`."""
from __future__ import annotations

import argparse
import json
import string
import sys
import warnings
from pathlib import Path

from .basis import BasisOptions, compute_basis
from .errors import ModalCoreError
from .glyph import load_glyph
from .typefaces import default_font


def _add_glyph_arguments(p: argparse.ArgumentParser):
    p.add_argument("--letter", required=True, help="one character, e.g. K")
    p.add_argument("--font", default=None, help="a .ttf/.otf file (default: the bundled DejaVu Sans)")
    p.add_argument("--no-orthogonalize", action="store_true", help="ablation: the optimizer learns the modes' own amplitudes (amplitude map = identity)")
    p.add_argument("--global-only", action="store_true", help="ablation: whole-letter eigenmodes only")
    p.add_argument("--eigenmodes-per-part", type=int, default=2, help="2 (paper) or 4 (ablation)")


def _options(args) -> BasisOptions:
    return BasisOptions(orthogonalize=not args.no_orthogonalize, global_only=args.global_only,
                        eigenmodes_per_part=args.eigenmodes_per_part)


def _basis(args):
    return compute_basis(load_glyph(args.font or default_font(), args.letter), args.letter, _options(args))


def _png_path(path: str) -> str:
    """A PNG file to write: not a folder, in a folder that exists."""
    target = Path(path)
    if target.is_dir():
        raise argparse.ArgumentTypeError(f"{path!r} is a folder; give a file name in it, e.g. {str(target / 'out.png')!r}")
    if not target.parent.is_dir():
        raise argparse.ArgumentTypeError(f"the folder {str(target.parent)!r} does not exist; create it first")
    if target.suffix.lower() != ".png":
        raise argparse.ArgumentTypeError(f"{path!r} does not end in .png; the picture is a PNG")
    return path


def _letters(text: str) -> str:
    if not text:
        raise argparse.ArgumentTypeError("no letters given; list the letters to draw, e.g. --letters ABC")
    return text


def _print_summary(summary: dict):
    print(f"letter {summary['letter']}  font {summary['font']}")
    print(f"parts  {', '.join(summary['parts'])}{'  (automatic)' if summary['automatic_parts'] else ''}")
    mesh = summary["mesh"]
    print(f"mesh   {mesh['vertices']} vertices, {mesh['triangles']} triangles, {mesh['boundary_points']} boundary points")
    print(f"modes  {summary['n_modes']}")
    for m in summary["modes"]:
        lam = "closed form" if m["eigenvalue"] is None else f"λ = {m['eigenvalue']:.4g}"
        print(f"  {m['name']:<24} {m['layer']:<6} {lam:<16} retained {m['retained']:.3f}")
    print(f"redundancy without orthogonalization: {summary['redundancy']:.3f}")
    print("time   " + "  ".join(f"{k} {v:.1f} ms" for k, v in summary["timings_ms"].items()))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m modal_core", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("basis", help="compute a letter's mode basis and print a summary")
    _add_glyph_arguments(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p = sub.add_parser("gallery", help="draw the parts and every mode's slider at ±1")
    _add_glyph_arguments(p)
    p.add_argument("--out", required=True, type=_png_path, help="PNG path")
    p = sub.add_parser("parts", help="draw the partition of many letters of one face")
    p.add_argument("--font", default=None)
    p.add_argument("--letters", default=string.ascii_uppercase, type=_letters)
    p.add_argument("--out", required=True, type=_png_path, help="PNG path")
    args = parser.parse_args(argv)

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if args.command == "basis":
                summary = _basis(args).summary()
                if args.json:
                    print(json.dumps(summary, indent=1))
                else:
                    _print_summary(summary)
            elif args.command == "gallery":
                from .curve_modes import modal_curve
                from .gallery import mode_gallery
                outline = load_glyph(args.font or default_font(), args.letter)
                mode_gallery(modal_curve(outline, args.letter, options=_options(args)), args.out)
                print(f"wrote {args.out}")
            else:
                from .gallery import parts_sheet
                font = args.font or default_font()
                parts_sheet([compute_basis(load_glyph(font, c), c) for c in args.letters], args.out)
                print(f"wrote {args.out}")
        for w in caught:
            print(f"warning: {w.message}", file=sys.stderr)
    except (ModalCoreError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
