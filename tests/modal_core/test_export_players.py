"""The exported Lottie and SVG in players nobody here wrote: rlottie, lottie-web in headless
Chromium, and Chromium's own SVG with its SMIL animation. Per frame, the player's ink against our
rasterization of the exact frames (before the writers merge segments and drop keys): IoU ≥ 0.98
for every frame of K, B (counters) and a three-letter title; the SVG also half-way between frames,
where browsers interpolate the keys' points (each key has the same commands)."""
import numpy as np
import pytest

from modal_core.drive.presets import preset_drive
from modal_core.export import GlyphFrames, Loop, frame_loop, write_lottie, write_svg
from modal_core.export.sources import curve_frames
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import default_font
from modal_core.modes.curve_modes import modal_curve
from tests.players.players import chromium_frames, ink_of, iou, lottie_schema_errors, reference_ink, rlottie_frames

FRAMES, FPS, SIZE = 16, 24.0, 400
MIN_IOU = 0.98
INK = (0.05, 0.1, 0.4)


def glyph(letter, preset, frames, fill=INK, offset=(0.0, 0.0), fill_rule=None):
    curve = modal_curve(load_glyph(default_font(), letter), letter)
    g = curve_frames(curve, preset_drive(preset, curve.basis.modes), frames, letter, fill, offset)
    return GlyphFrames(g.name, g.contours, g.fill, fill_rule or g.fill_rule)


def title(frames):
    """K B A side by side, one colour each, filled even-odd (as Blender exports its curves)."""
    colours = [(0.8, 0.1, 0.1), (0.1, 0.6, 0.2), (0.1, 0.2, 0.8)]
    return [glyph(c, p, frames, colour, (1500.0 * i, 0.0), "evenodd")
            for i, (c, p, colour) in enumerate(zip("KBA", ("wave", "flap", "jiggle"), colours))]


CASES = {"K": lambda n: [glyph("K", "wave", n)], "B": lambda n: [glyph("B", "flap", n)], "title": title}


@pytest.fixture(scope="module", params=sorted(CASES))
def exported(request, tmp_path_factory):
    """(fine, coarse, folder): the exact loop (`coarse`, written to loop.json and loop.svg) and the
    same with a frame half-way between each two, its control points interpolated linearly (what a
    player draws between keys)."""
    coarse = frame_loop(CASES[request.param](FRAMES), FPS, size=SIZE, y_up=True)
    fine = Loop([GlyphFrames(g.name, [halfway(c) for c in g.contours], g.fill, g.fill_rule) for g in coarse.glyphs],
                2 * FPS, coarse.width, coarse.height)
    folder = tmp_path_factory.mktemp(f"export-{request.param}")
    write_lottie(coarse, folder / "loop.json")
    write_svg(coarse, folder / "loop.svg")
    return fine, coarse, folder


def halfway(contour):
    """(2T, …): every frame of the loop followed by the mean of it and the next (the loop closes)."""
    return np.stack([contour, (contour + np.roll(contour, -1, axis=0)) / 2], axis=1).reshape(-1, *contour.shape[1:])


def check_every_frame(fine, pictures, fine_frames):
    scores = [iou(ink_of(p), reference_ink(fine, f)) for p, f in zip(pictures, fine_frames)]
    assert len(scores) == len(fine_frames)
    assert min(scores) >= MIN_IOU, f"worst frame {int(np.argmin(scores))}: IoU {min(scores):.4f}"
    return scores


def test_rlottie_plays_every_frame(exported):
    fine, coarse, folder = exported
    pictures = rlottie_frames(folder / "loop.json", range(FRAMES))
    assert pictures[0].shape == (coarse.height, coarse.width, 4)
    check_every_frame(fine, pictures, range(0, 2 * FRAMES, 2))


def test_lottie_web_in_chromium_plays_every_frame(exported, tmp_path):
    fine, coarse, folder = exported
    pictures = chromium_frames("lottie", folder / "loop.json", coarse, tmp_path, frames=[*range(FRAMES), FRAMES - 0.5])
    check_every_frame(fine, pictures[:-1], range(0, 2 * FRAMES, 2))
    # seamless: half-way from the last frame the player is half-way back to the first
    assert iou(ink_of(pictures[-1]), reference_ink(fine, 2 * FRAMES - 1)) >= MIN_IOU


def test_animated_svg_in_chromium_at_every_frame_and_between(exported, tmp_path):
    fine, coarse, folder = exported
    times = np.arange(2 * FRAMES) / (2 * FPS)  # every frame, and half-way to the next
    later = 3 / (2 * FPS)
    pictures = chromium_frames("svg", folder / "loop.svg", coarse, tmp_path, times=[*times, coarse.duration + later])
    check_every_frame(fine, pictures[:-1], range(2 * FRAMES))
    # a whole loop later it plays the same: it repeats
    assert iou(ink_of(pictures[-1]), reference_ink(fine, 3)) >= MIN_IOU


def test_each_glyph_keeps_its_colour(exported):
    fine, _, folder = exported
    picture = rlottie_frames(folder / "loop.json", [5])[0]
    for i, g in enumerate(fine.glyphs):
        own = reference_ink(fine, 10, glyph=i)
        inner = own & np.roll(own, 2, 0) & np.roll(own, -2, 0) & np.roll(own, 2, 1) & np.roll(own, -2, 1)
        # rlottie's buffer is premultiplied; fully covered pixels carry the colour itself
        median = np.median(picture[inner][:, :3], axis=0)
        np.testing.assert_allclose(median, 255 * np.asarray(g.fill), atol=2)


def test_the_lottie_file_passes_the_lottie_communitys_schema(exported):
    _, _, folder = exported
    assert lottie_schema_errors(folder / "loop.json") == []
