from pathlib import Path

import pytest
from fontTools.ttLib import TTFont

from modal_core.geometry.typefaces import default_font


@pytest.fixture(scope="session")
def tiny_pipeline(tmp_path_factory):
    """A tiny random text-to-video pipeline on disk, read back through the real loading code; written
    once per session for the backend's tests and the Blender extension's."""
    from sds_backend.priors import write_tiny_pipeline  # here: modal_core's tests also run without torch
    return write_tiny_pipeline(tmp_path_factory.mktemp("tiny-t2v"))


@pytest.fixture(scope="session")
def damaged_fonts(tmp_path_factory) -> dict[str, Path]:
    """DejaVu Sans cut in half, without its outline tables, and with K's glyph data overwritten."""
    folder = tmp_path_factory.mktemp("damaged-fonts")
    source = default_font()
    raw = source.read_bytes()
    fonts = {"truncated": folder / "truncated.ttf", "no_outlines": folder / "no_outlines.ttf",
             "bad_glyph": folder / "bad_K.ttf"}
    fonts["truncated"].write_bytes(raw[: len(raw) // 2])
    font = TTFont(str(source))
    del font["glyf"], font["loca"]
    font.save(str(fonts["no_outlines"]))
    font = TTFont(str(source))
    glyph = font.getGlyphOrder().index(font.getBestCmap()[ord("K")])
    start = font.reader.tables["glyf"].offset + font["loca"][glyph]
    end = font.reader.tables["glyf"].offset + font["loca"][glyph + 1]
    damaged = bytearray(raw)
    damaged[start + 10:end] = b"\xff" * (end - start - 10)
    fonts["bad_glyph"].write_bytes(bytes(damaged))
    return fonts
