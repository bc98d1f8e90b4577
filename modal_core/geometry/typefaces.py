"""The bundled typeface bank (modal_core/fonts): openly licensed families of different construction."""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path


@dataclass(frozen=True)
class Typeface:
    family: str
    slug: str
    path: Path
    construction: str
    outlines: str  # "quadratic" (TrueType) or "cubic" (CFF)
    licence: str


@lru_cache(maxsize=1)
def typeface_bank() -> tuple[Typeface, ...]:
    fonts = Path(str(resources.files(__package__.rpartition(".")[0]).joinpath("fonts")))
    entries = json.loads((fonts / "bank.json").read_text())
    return tuple(Typeface(e["family"], e["slug"], fonts / e["file"], e["construction"], e["outlines"], e["licence"])
                 for e in entries)


def default_font() -> Path:
    """DejaVu Sans, the bank's first entry."""
    return typeface_bank()[0].path


def typeface(slug: str) -> Typeface:
    for face in typeface_bank():
        if face.slug == slug:
            return face
    raise KeyError(f"no bundled typeface {slug!r}; bundled: {', '.join(f.slug for f in typeface_bank())}")
