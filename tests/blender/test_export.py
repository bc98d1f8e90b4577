"""File → Export and the Modal tab's export buttons: the selected modal letters (a title: all of
them) as Lottie and SVG, played by rlottie and Chromium against our rasterization of the frames
Blender evaluates; a video (MP4 H.264 and transparent PNGs) read back; a still SVG re-imported by
Blender's own SVG importer; bad input refused with a message and no file."""
import json

import numpy as np
import pytest

from tests.blender import harness
from tests.blender.test_apply_result import finished_job  # noqa: F401 (a fixture: one real backend job for K)
from tests.blender.predict import evaluated_points
from tests.players.players import chromium_frames, ink_of, iou, lottie_schema_errors, reference_ink, rlottie_frames

LOOP = 12
MIN_IOU = 0.98


def modal_letters(bpy, text="KBA", preset='flap', spacing=0.9):
    """One driven modal letter per character, side by side, all selected, the first active."""
    letters = []
    for i, char in enumerate(text):
        obj = harness.text_object(char, name=f"Text {char}")
        obj.location.x = spacing * i
        assert bpy.ops.mkt.compute_modes() == {'FINISHED'}
        letter = bpy.context.active_object
        assert bpy.ops.mkt.apply_preset(preset=preset) == {'FINISHED'}
        letter.modal_letter.loop_frames = LOOP
        letters.append(letter)
    for obj in letters:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = letters[0]
    return letters


def exact(module, bpy, letters):
    """The loop as the exporter reads it from Blender, before any file merges segments or drops keys."""
    loop, _ = module.operators.export.letters_loop(bpy.context, letters, size=360)
    return loop


def test_a_title_exports_as_one_lottie_that_rlottie_plays_frame_by_frame(bpy, extension, tmp_path):
    letters = modal_letters(bpy)
    bpy.context.scene.render.fps = 30
    ink = bpy.data.materials.new("ink")
    ink.diffuse_color = (0.2, 0.05, 0.0, 1.0)  # linear; 4.5's new material has no nodes: this is its colour
    if ink.node_tree is not None:  # 5.0's has a Principled BSDF
        ink.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.2, 0.05, 0.0, 1.0)
    letters[2].data.materials.append(ink)
    target = tmp_path / "title.json"
    assert bpy.ops.mkt.export_lottie(filepath=str(target), size=360) == {'FINISHED'}
    doc = json.loads(target.read_text())
    assert [layer["nm"] for layer in doc["layers"]] == ["K", "B", "A"]  # named by their characters
    assert (doc["fr"], doc["op"]) == (30.0, LOOP)
    fills = [layer["shapes"][0]["it"][-2] for layer in doc["layers"]]
    assert {fill["r"] for fill in fills} == {2}  # even-odd, as Blender fills: B's counters stay holes
    assert fills[0]["c"]["k"] == [0.0, 0.0, 0.0, 1.0]  # no material: black
    np.testing.assert_allclose(fills[2]["c"]["k"], [0.4845, 0.2478, 0.0, 1.0], atol=1e-3)  # sRGB of the material
    loop = exact(extension, bpy, letters)
    pictures = rlottie_frames(target, range(LOOP))
    scores = [iou(ink_of(p), reference_ink(loop, f)) for f, p in enumerate(pictures)]
    assert min(scores) >= MIN_IOU, scores
    # the exporter's frames are Blender's own: one scale and offset map the evaluated points onto them
    start = letters[0].modal_letter.start_frame
    for frame in (start, start + 5):
        bpy.context.scene.frame_set(frame)
        evaluated = evaluated_points(letters[1], bpy.context.evaluated_depsgraph_get())
        co = evaluated[:len(evaluated) // 3, :2] + letters[1].location.xy[:]
        exported = np.concatenate([c[frame - start, :, 0] for c in loop.glyphs[1].contours])
        # x' = s x + a, y' = -s y + b (y flips into the picture)
        n = len(co)
        design = np.column_stack([np.r_[co[:, 0], -co[:, 1]], np.r_[np.ones(n), np.zeros(n)], np.r_[np.zeros(n), np.ones(n)]])
        _, residual, *_ = np.linalg.lstsq(design, np.r_[exported[:, 0], exported[:, 1]], rcond=None)
        assert np.sqrt(residual[0] / len(co)) < 1e-3  # px


def test_the_animated_svg_of_a_title_plays_in_chromium(bpy, extension, tmp_path):
    letters = modal_letters(bpy, "KB")
    target = tmp_path / "title.svg"
    assert bpy.ops.mkt.export_svg(filepath=str(target), size=360) == {'FINISHED'}
    loop = exact(extension, bpy, letters)
    times = np.arange(LOOP) / loop.fps
    pictures = chromium_frames("svg", target, loop, tmp_path / "shots", times=times)
    scores = [iou(ink_of(p), reference_ink(loop, f)) for f, p in enumerate(pictures)]
    assert min(scores) >= MIN_IOU, scores


def test_a_still_svg_of_frame_0_reimports_as_the_same_outline(bpy, extension, tmp_path):
    (letter,) = modal_letters(bpy, "B")
    loop = exact(extension, bpy, [letter])
    bpy.context.scene.frame_set(letter.modal_letter.start_frame)
    target = tmp_path / "b0.svg"
    assert bpy.ops.mkt.export_svg(filepath=str(target), frames='CURRENT', tolerance=0.0, size=360) == {'FINISHED'}
    before = set(bpy.data.objects)
    assert bpy.ops.import_curve.svg(filepath=str(target)) == {'FINISHED'}
    imported = [obj for obj in bpy.data.objects if obj not in before and obj.type == 'CURVE']
    points = [np.array([(obj.matrix_world @ p.co).xy[:] for s in obj.data.splines for p in s.bezier_points])
              for obj in imported]
    ours = np.concatenate([c[0, :, 0] for c in loop.glyphs[0].contours])
    theirs = np.concatenate(points)
    # the importer maps px to metres and flips y (its y scale 2e-4 off its x): fit scale and offset per
    # axis, then compare point by point
    assert len(theirs) == len(ours)
    a = np.column_stack([ours[:, 0], np.ones(len(ours))])
    sx, tx = np.linalg.lstsq(a, theirs[:, 0], rcond=None)[0]
    sy, ty = np.linalg.lstsq(np.column_stack([ours[:, 1], np.ones(len(ours))]), theirs[:, 1], rcond=None)[0]
    assert sx > 0 and sy == pytest.approx(-sx, rel=1e-3)
    error = np.hypot(sx * ours[:, 0] + tx - theirs[:, 0], sy * ours[:, 1] + ty - theirs[:, 1]) / sx
    assert error.max() < 0.01  # px of the picture: the file's 2 decimals
    # or a still SVG of every frame, named by scene frame
    assert bpy.ops.mkt.export_svg(filepath=str(tmp_path / "b.svg"), frames='EACH') == {'FINISHED'}
    start = letter.modal_letter.start_frame
    assert sorted(p.name for p in tmp_path.glob("b_*.svg")) == [f"b_{start + f:04d}.svg" for f in range(LOOP)]


def test_mp4_and_transparent_frames_of_one_loop(bpy, tmp_path):
    (letter,) = modal_letters(bpy, "K")
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 64, 48, 100
    assert bpy.ops.mkt.setup_render() == {'FINISHED'}
    scene.render.engine = 'CYCLES'
    scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = 'CPU', 1, False
    target = tmp_path / "k.mp4"
    assert bpy.ops.mkt.export_video(filepath=str(target), kind='MP4', look='SCENE') == {'FINISHED'}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.mp4"]  # no partial file beside it
    head = target.read_bytes()[:4096]
    assert head[4:8] == b"ftyp" and b"avc1" in target.read_bytes()  # an MP4 holding H.264
    clip = bpy.data.movieclips.load(str(target))
    assert clip.frame_duration == LOOP and tuple(clip.size) == (64, 48)
    assert scene.render.image_settings.file_format != 'FFMPEG'  # the scene's own output is given back
    assert bpy.ops.mkt.export_video(filepath=str(tmp_path / "alpha.mp4"), kind='PNG', look='SCENE') == {'FINISHED'}
    frames = sorted(tmp_path.glob("alpha_*.png"))
    assert len(frames) == LOOP
    image = bpy.data.images.load(str(frames[0]))
    rgba = np.array(image.pixels[:]).reshape(48, 64, 4)
    assert rgba[0, 0, 3] == 0.0 and rgba[..., 3].max() == 1.0  # paper is transparent, the ink opaque


def test_nothing_selected_is_greyed_out_and_says_why(bpy):
    (letter,) = modal_letters(bpy, "K")
    letter.select_set(False)
    for op in (bpy.ops.mkt.export_lottie, bpy.ops.mkt.export_svg, bpy.ops.mkt.export_video):
        assert not op.poll()
        with pytest.raises(RuntimeError, match="Select one or more modal letters"):
            op(filepath="/tmp/never.json")


def test_a_letter_without_a_drive_exports_as_a_still_and_says_so(bpy, extension, tmp_path):
    letters = modal_letters(bpy, "KB")
    assert bpy.ops.mkt.remove_drive() == {'FINISHED'}  # the active K
    target = tmp_path / "still.json"
    assert bpy.ops.mkt.export_lottie(filepath=str(target)) == {'FINISHED'}
    # the operator reports these notes as warnings
    assert exact(extension, bpy, letters).notes == [f"'{letters[0].name}' has no drive: exported as a still "
                                                    "(press a preset's ▶ or Apply Drive to move it)"]
    k, b = json.loads(target.read_text())["layers"]
    assert all(it["ks"]["a"] == 0 for it in k["shapes"][0]["it"] if it["ty"] == "sh")  # K holds still
    assert any(it["ks"]["a"] == 1 for it in b["shapes"][0]["it"] if it["ty"] == "sh")  # B moves


@pytest.mark.parametrize("name, message", [
    ("missing/k.json", "does not exist"),
    ("k.txt", "does not end in .json"),
])
def test_an_unwritable_path_is_refused_and_nothing_is_written(bpy, tmp_path, name, message):
    modal_letters(bpy, "K")
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.mkt.export_lottie(filepath=str(tmp_path / name), check_existing=False)
    with pytest.raises(RuntimeError, match="could not write"):
        bpy.ops.mkt.export_svg(filepath="/proc/k.svg")  # even root cannot create a file there
    assert list(tmp_path.iterdir()) == []


def test_letters_that_loop_differently_are_refused(bpy, tmp_path):
    letters = modal_letters(bpy, "KB")
    letters[1].modal_letter.loop_frames = LOOP + 4
    with pytest.raises(RuntimeError, match="loop differently"):
        bpy.ops.mkt.export_svg(filepath=str(tmp_path / "t.svg"))
    assert list(tmp_path.iterdir()) == []


def test_the_export_menu_lists_the_exporters(bpy):
    recorded = []

    class Layout:
        def operator(self, idname, text):
            recorded.append(idname)

    menu = next(f for f in bpy.types.TOPBAR_MT_file_export.draw._draw_funcs if f.__name__ == "menu_export")
    menu(type("Menu", (), {"layout": Layout()})(), bpy.context)
    assert recorded == ["mkt.export_lottie", "mkt.export_dotlottie", "mkt.export_tgs", "mkt.export_svg",
                        "mkt.export_video"]


def test_a_baked_letter_exports_as_its_drivers_play(bpy, tmp_path):
    modal_letters(bpy, "K")
    assert bpy.ops.mkt.export_lottie(filepath=str(tmp_path / "driven.json")) == {'FINISHED'}
    assert bpy.ops.mkt.bake_drive() == {'FINISHED'}
    assert bpy.ops.mkt.export_lottie(filepath=str(tmp_path / "baked.json")) == {'FINISHED'}
    driven, baked = (json.loads((tmp_path / f"{name}.json").read_text())["layers"][0] for name in ("driven", "baked"))
    keys = [[k["s"][0]["v"] for k in it["ks"]["k"]] for layer in (driven, baked)
            for it in layer["shapes"][0]["it"] if it["ty"] == "sh"]
    half = len(keys) // 2
    assert len(keys[0]) > 2  # it moves
    for a, b in zip(keys[:half], keys[half:]):
        np.testing.assert_allclose(np.array(a, float), np.array(b, float), atol=0.011)


# --- one framing, one ink, one time in every format (#24) ---------------------------------------

def decoded(bpy, movie, width, height, folder):
    """RGBA (height, width, 4) uint8 of every frame of `movie`, decoded by Blender's own FFmpeg (a
    movie strip in a scene of its own, rendered to PNGs with alpha)."""
    from PIL import Image
    scene = bpy.data.scenes.new("decode")
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = width, height, 100
    scene.view_settings.view_transform = 'Standard'  # the movie's colours as they are (a new scene's AgX would tone them)
    editor = scene.sequence_editor_create()
    strips = editor.strips if hasattr(editor, "strips") else editor.sequences  # Blender 5.0 renamed them
    strip = strips.new_movie("movie", str(movie), 1, 1)
    scene.frame_start, scene.frame_end = 1, strip.frame_final_duration
    image = scene.render.image_settings
    if hasattr(image, "media_type"):
        image.media_type = 'IMAGE'
    image.file_format, image.color_mode = 'PNG', 'RGBA'
    scene.render.film_transparent = True
    folder.mkdir(parents=True, exist_ok=True)
    scene.render.filepath, scene.render.use_file_extension = str(folder / "f_"), True
    try:
        with bpy.context.temp_override(scene=scene):
            bpy.ops.render.render(animation=True, scene=scene.name)
    finally:
        bpy.data.scenes.remove(scene)
    return [np.asarray(Image.open(p).convert("RGBA")) for p in sorted(folder.glob("f_*.png"))]


def nearer_ink(rgb, ink, paper):
    """Pixels whose colour is nearer the ink than the paper (an opaque picture's ink)."""
    rgb = rgb[..., :3].astype(float)
    return (np.abs(rgb - ink).sum(axis=-1)) < (np.abs(rgb - paper).sum(axis=-1))


def eroded(mask, px=2):
    out = mask.copy()
    for axis in (0, 1):
        for shift in range(1, px + 1):
            out &= np.roll(mask, shift, axis) & np.roll(mask, -shift, axis)
    return out


@pytest.fixture
def camera_scene(bpy):
    """A driven K framed by Set Up Render at 320 × 240, rendered flat by the video exporter."""
    (letter,) = modal_letters(bpy, "K", preset='wave')
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 320, 240, 100
    assert bpy.ops.mkt.setup_render() == {'FINISHED'}
    return letter


def test_camera_framed_lottie_svg_and_mp4_line_up_in_one_ink(bpy, extension, camera_scene, tmp_path):
    export = extension.operators.export
    scene = bpy.context.scene
    lottie, svg, mp4 = tmp_path / "k.json", tmp_path / "k.svg", tmp_path / "k.mp4"
    for op, target in ((bpy.ops.mkt.export_lottie, lottie), (bpy.ops.mkt.export_svg, svg)):
        assert op(filepath=str(target), framing='CAMERA', background='WORLD') == {'FINISHED'}
    assert bpy.ops.mkt.export_video(filepath=str(mp4), kind='MP4', look='FLAT') == {'FINISHED'}
    doc = json.loads(lottie.read_text())
    assert (doc["w"], doc["h"]) == (320, 240)
    ink = 255 * np.asarray(export.fill_colour(camera_scene))
    paper = 255 * np.asarray(export.world_colour(scene))
    frames = [0, 4, 8]
    movie = decoded(bpy, mp4, 320, 240, tmp_path / "mp4")
    assert len(movie) == LOOP
    loop, _ = export.letters_loop(bpy.context, [camera_scene], camera=True, background=True)
    pictures = {"lottie": rlottie_frames(lottie, frames),
                "svg": chromium_frames("svg", svg, loop, tmp_path / "svg", times=[f / loop.fps for f in frames])}
    for f, i in zip(frames, range(len(frames))):
        video_ink = nearer_ink(movie[f], ink, paper)
        assert 500 < video_ink.sum() < 0.5 * video_ink.size
        for name, shots in pictures.items():
            assert iou(nearer_ink(shots[i], ink, paper), video_ink) >= 0.97, (name, f)
        # one ink: the video's flat ink is the material's base colour (the files' fill), within 2 %
        inner = eroded(video_ink)
        assert np.abs(np.median(movie[f][inner][:, :3], axis=0) - ink).max() <= 0.02 * 255
        assert np.abs(np.median(movie[f][~nearer_ink(movie[f], ink, paper) & eroded(~video_ink, 3)][:, :3], axis=0)
                      - paper).max() <= 0.02 * 255
    assert lottie_schema_errors(lottie) == []


def test_the_mp4_does_not_pulse_at_its_keyframes(bpy, extension, camera_scene, tmp_path):
    camera_scene.modal_letter.loop_frames = 48
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 160, 120
    assert bpy.ops.mkt.setup_render() == {'FINISHED'}
    gop = scene.render.ffmpeg.gopsize
    assert bpy.ops.mkt.export_video(filepath=str(tmp_path / "k.mp4"), kind='MP4') == {'FINISHED'}
    assert scene.render.ffmpeg.gopsize == gop  # the scene's own setting is given back
    interval = extension.operators.export.KEYFRAME_INTERVAL
    assert 48 % interval == 0  # all-intra: every frame a keyframe
    movie = [f[..., :3].astype(float) for f in decoded(bpy, tmp_path / "k.mp4", 160, 120, tmp_path / "frames")]
    change = [np.abs(movie[k] - movie[k - 1]).mean() for k in range(48)]  # change[0]: the wrap, 47 → 0
    for key in range(0, 48, interval):
        around = (change[key - 1] + change[(key + 1) % 48]) / 2
        assert change[key] <= 1.2 * around, (key, change[key], around)


@pytest.mark.parametrize("kind, suffix", [('PRORES', ".mov"), ('WEBM', ".webm")])
def test_alpha_videos_read_back_transparent_off_the_ink(bpy, extension, camera_scene, tmp_path, kind, suffix):
    from PIL import Image
    target = tmp_path / f"k{suffix}"
    assert bpy.ops.mkt.export_video(filepath=str(target), kind=kind, background='TRANSPARENT') == {'FINISHED'}
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]
    movie = decoded(bpy, target, 320, 240, tmp_path / "frames")
    assert len(movie) == LOOP
    # Blender's own render of the same frames, as PNGs with alpha
    (tmp_path / "png").mkdir()
    assert bpy.ops.mkt.export_video(filepath=str(tmp_path / "png" / "k.png"), kind='PNG') == {'FINISHED'}
    rendered = [np.asarray(Image.open(p).convert("RGBA"))[..., 3] for p in sorted((tmp_path / "png").glob("k_*.png"))]
    loop, _ = extension.operators.export.letters_loop(bpy.context, [camera_scene], camera=True)
    for f in (0, 6):
        ink = reference_ink(loop, f)
        alpha, off = movie[f][..., 3], eroded(~ink, 3)  # 3 px clear of the exact ink's antialiased edge
        # transparent there, but for the few pixels where Blender itself draws ink (slivers of its
        # tessellated fill at K's joins: alpha up to 44 in its own PNG render, 3 pixels)
        assert (alpha[off & (rendered[f] == 0)] == 0).all()
        assert (off & (rendered[f] > 0)).sum() <= 3
        assert np.median(alpha[eroded(ink, 2)]) >= 250 and iou(alpha >= 128, ink) >= 0.98


def test_an_odd_resolution_is_refused_before_rendering_with_the_fix(bpy, camera_scene, tmp_path):
    scene = bpy.context.scene
    scene.render.resolution_x = 321
    with pytest.raises(RuntimeError, match="need even sizes: make it 322 × 240"):
        bpy.ops.mkt.export_video(filepath=str(tmp_path / "k.mp4"), kind='MP4')
    with pytest.raises(RuntimeError, match="need even sizes: make it 322 × 240"):
        bpy.ops.mkt.export_lottie(filepath=str(tmp_path / "k.json"), framing='CAMERA')
    assert list(tmp_path.iterdir()) == []


def test_a_loop_too_long_to_export_is_refused_at_once(bpy, tmp_path):
    (letter,) = modal_letters(bpy, "K")
    letter.modal_letter.loop_frames = 100_000
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    assert bpy.ops.mkt.setup_render() == {'FINISHED'}
    for op, name in ((bpy.ops.mkt.export_lottie, "k.json"), (bpy.ops.mkt.export_dotlottie, "k.lottie"),
                     (bpy.ops.mkt.export_tgs, "k.tgs"), (bpy.ops.mkt.export_svg, "k.svg"),
                     (bpy.ops.mkt.export_video, "k.mp4")):
        with pytest.raises(RuntimeError, match="100000 frames long; an export plays at most 4800"):
            op(filepath=str(tmp_path / name))
    assert list(tmp_path.iterdir()) == []


def test_a_title_exports_as_a_telegram_sticker_and_a_dotlottie(bpy, tmp_path):
    import gzip
    import zipfile
    from tests.players.tgs_rules import tgs_problems
    modal_letters(bpy, "KB")
    assert bpy.ops.mkt.export_tgs(filepath=str(tmp_path / "kb.tgs")) == {'FINISHED'}
    assert tgs_problems(tmp_path / "kb.tgs") == []
    doc = json.loads(gzip.decompress((tmp_path / "kb.tgs").read_bytes()))
    assert (doc["fr"], doc["op"]) == (60.0, LOOP * 60 // 24)  # the same half-second at 60 fps
    assert bpy.ops.mkt.export_dotlottie(filepath=str(tmp_path / "kb.lottie")) == {'FINISHED'}
    with zipfile.ZipFile(tmp_path / "kb.lottie") as archive:
        assert json.loads(archive.read("manifest.json"))["animations"] == [{"id": "kb"}]
        assert [layer["nm"] for layer in json.loads(archive.read("a/kb.json"))["layers"]] == ["K", "B"]


def test_the_headless_export_of_a_job_plays_as_long_and_as_fast_as_blender_plays_it(bpy, extension, finished_job,
                                                                                   tmp_path):
    import shutil
    import subprocess
    import sys
    from pathlib import Path
    from tests.blender.test_prompt import modal_letter
    sources = extension.modal_core.export.sources
    folder = tmp_path / "job"
    shutil.copytree(finished_job, folder)
    obj = modal_letter(bpy)
    # a new letter's Loop and a new scene's frame rate: what Apply Result leaves the result to play over
    obj.modal_letter.loop_frames = type(obj.modal_letter).bl_rna.properties["loop_frames"].default
    assert obj.modal_letter.loop_frames == sources.BLENDER_LOOP_FRAMES
    scene = bpy.context.scene
    assert scene.render.fps / scene.render.fps_base == sources.BLENDER_FPS
    obj.modal_letter.prompt.job_dir = str(folder)
    assert bpy.ops.mkt.apply_prompt_result() == {'FINISHED'}
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.mkt.export_lottie(filepath=str(tmp_path / "blender.json")) == {'FINISHED'}
    blender = json.loads((tmp_path / "blender.json").read_text())
    seconds = obj.modal_letter.loop_frames / (scene.render.fps / scene.render.fps_base)  # Blender's playback
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-m", "modal_core", "export", str(folder / "result.json"),
                          "--lottie", str(tmp_path / "headless.json")], cwd=root, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    headless = json.loads((tmp_path / "headless.json").read_text())
    assert (headless["fr"], headless["op"]) == (blender["fr"], blender["op"]) == (24.0, 48)
    assert headless["op"] / headless["fr"] == blender["op"] / blender["fr"] == seconds == 2.0
    assert "plays 48 frames at 24 fps: 2 s per loop" in out.stdout


def test_one_letter_under_every_drive_exports_at_one_scale_and_baseline(bpy, extension, tmp_path):
    """Framing: Text — the scale is the rest letter's, the canvas padded for each motion; the
    letter's rest box sits at one place about the canvas centre whatever the drive."""
    (letter,) = modal_letters(bpy, "K", preset='sway')
    measured = {}
    for name, preset, strength in (("still", None, 0), ("sway", 'sway', 1.0), ("wave", 'wave', 1.0),
                                   ("wave x2", 'wave', 2.0)):
        if preset is None:
            assert bpy.ops.mkt.remove_drive() == {'FINISHED'}
        else:
            assert bpy.ops.mkt.apply_preset(preset=preset, strength=strength) == {'FINISHED'}
        target = tmp_path / f"{name}.json"
        assert bpy.ops.mkt.export_lottie(filepath=str(target), size=512) == {'FINISHED'}
        doc = json.loads(target.read_text())
        loop, _ = extension.operators.export.letters_loop(bpy.context, [letter], size=512)
        box = loop.glyphs[0].rest_box
        assert (doc["w"], doc["h"]) == (loop.width, loop.height) and doc["w"] % 2 == 0 and doc["h"] % 2 == 0
        anchor = doc["layers"][0]["ks"]["a"]["k"]
        # about the canvas centre: the layer's pivot, the rest letter's baseline (its bottom) and height
        measured[name] = (anchor[0] - doc["w"] / 2, anchor[1] - doc["h"] / 2, box[1, 1] - doc["h"] / 2, np.ptp(box[:, 1]))
    spread = np.ptp(np.array(list(measured.values())), axis=0)
    assert (spread <= 0.5).all(), measured
    assert measured["still"][3] == pytest.approx(512 * (1 - 2 * 0.04), abs=0.5)  # K's rest 512 px with its margin
