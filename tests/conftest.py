import os
import random
from pathlib import Path

import pytest
from fontTools.ttLib import TTFont

from modal_core.geometry.typefaces import default_font
from sds_backend.protocol import CHECKPOINT_S_ENV

# Every run the tests start (in-process, the backend Blender starts, a batch's, a Ray task's) checkpoints
# only every checkpoint_every steps, never by the clock: the steps a test expects checkpoints at hold
# on a slow machine too. test_stops.py sets its own.
os.environ[CHECKPOINT_S_ENV] = "inf"


def pytest_addoption(parser):
    parser.addoption("--shuffle", type=int, metavar="SEED",
                     help="run the test files in an order shuffled by SEED, each file's tests shuffled too "
                          "(a test that passes only after, or before, another fails in some order)")


def pytest_report_header(config):
    seed = config.getoption("--shuffle")
    return f"shuffled: --shuffle {seed}" if seed is not None else None


def pytest_collection_modifyitems(config, items):
    """Under --shuffle SEED the same seed gives the same order. Tests stay grouped by file, so that a
    file's module-scoped fixtures (a Ray head, a finished job) are still made once."""
    seed = config.getoption("--shuffle")
    if seed is None:
        return
    shuffle = random.Random(seed).shuffle
    files: dict[Path, list] = {}
    for item in items:
        files.setdefault(item.path, []).append(item)
    groups = list(files.values())
    shuffle(groups)
    for group in groups:
        shuffle(group)
    items[:] = [item for group in groups for item in group]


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


@pytest.fixture(scope="session")
def tiny_wan_pipeline(tmp_path_factory):
    """A tiny random Wan 2.1 pipeline on disk (`WanPipeline.save_pretrained`'s layout), read back
    through the same loader as the real weights."""
    from sds_backend.priors import wan
    return wan.write_tiny_pipeline(tmp_path_factory.mktemp("tiny-wan"))
