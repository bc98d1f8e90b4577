"""Benchmark: per-stage time of the full basis for all 26 letters of two faces.

`python -m modal_core.tools.bench [--faces dejavu_sans,liberation_serif] [--repeat 5] [--json]`
Each letter is solved `repeat` times and the median per stage is reported (shared machines are
noisy). Goals (2-core CPU): median 4-part letter under 50 ms, a face's whole alphabet under 2 s.
"""
from __future__ import annotations

import argparse
import json
import string
import time

import numpy as np

from ..geometry.glyph import load_glyph
from ..geometry.typefaces import typeface
from ..modes.basis import compute_basis

STAGES = ("outline", "mesh", "fem", "parts", "whole_eigen", "part_eigen", "orthogonalize")
COLUMNS = ("font", *STAGES, "total")  # total = the basis from a loaded outline (font reading apart)


def bench_face(slug: str, repeat: int) -> list[dict]:
    face = typeface(slug)
    rows = []
    for letter in string.ascii_uppercase:
        runs = []
        for _ in range(repeat):
            start = time.perf_counter()
            outline = load_glyph(face.path, letter)
            loaded = time.perf_counter()
            basis = compute_basis(outline, letter)
            runs.append({"font": loaded - start, **basis.timings, "total": time.perf_counter() - loaded})
        row = {k: float(np.median([r[k] for r in runs])) * 1e3 for k in COLUMNS}
        rows.append({"face": slug, "letter": letter, "n_parts": basis.partition.n_parts,
                     "vertices": basis.mesh.n_vertices, **row})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m modal_core.tools.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", default="dejavu_sans,liberation_serif")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    compute_basis(load_glyph(typeface("dejavu_sans").path, "A"), "A")  # warm imports and caches
    rows = [r for slug in args.faces.split(",") for r in bench_face(slug, args.repeat)]
    header = f"{'face':<18}{'ltr':>4}{'P':>3}{'N':>5}" + "".join(f"{s[:9]:>10}" for s in COLUMNS)
    print(header + "\n" + "-" * len(header))
    for r in rows:
        print(f"{r['face']:<18}{r['letter']:>4}{r['n_parts']:>3}{r['vertices']:>5}"
              + "".join(f"{r[s]:>10.2f}" for s in COLUMNS))
    summary = {}
    for slug in args.faces.split(","):
        face_rows = [r for r in rows if r["face"] == slug]
        four = [r["total"] for r in face_rows if r["n_parts"] == 4]
        summary[slug] = {"alphabet_s": sum(r["total"] for r in face_rows) / 1e3,
                         "median_ms": float(np.median([r["total"] for r in face_rows])),
                         "median_4part_ms": float(np.median(four)) if four else None}
    print("\n(milliseconds, median of %d runs)" % args.repeat)
    for slug, s in summary.items():
        print(f"{slug}: whole alphabet {s['alphabet_s']:.2f} s, median letter {s['median_ms']:.1f} ms, "
              f"median 4-part letter {s['median_4part_ms']:.1f} ms")
    if args.json:
        print(json.dumps({"rows": rows, "summary": summary}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
