"""The letter side of the metrics: the matcher on clean glyphs, the stroke-width bar, the CLI."""
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from modal_core.drive.periodic import Drive, phase_groups
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import typeface
from modal_core.metrics.__main__ import main as metrics_main
from modal_core.metrics.bank import BankError
from modal_core.metrics.clip import Clip, load_clip
from modal_core.metrics.evaluate import evaluate_clip
from modal_core.metrics.matcher import PIECES_PER_SEGMENT, bank_accuracy, ink_mask, reads_as_letter, templates
from modal_core.metrics.report import driven_clip
from modal_core.metrics.stroke import letter_stroke_widths, moves_bar

ROOT = Path(__file__).resolve().parents[2]
TIMES = np.arange(16) / 16
MEASURED_ACCURACY = 322 / 364  # held-out accuracy on clean glyphs when this was written (paper: 88 %)


def still_clip(outline, frames=4, **meta):
    return Clip.from_outlines([outline] * frames, PIECES_PER_SEGMENT, **meta)


def test_clean_glyphs_read_as_their_letter_with_their_family_held_out():
    faces = bank_accuracy()
    assert len(faces) == 14
    overall = np.mean([f.accuracy for f in faces])
    assert overall >= 0.88 and overall >= MEASURED_ACCURACY - 1e-9
    by_slug = {f.slug: f for f in faces}
    for slug in ("dejavu_sans", "liberation_serif", "open_sans_light"):  # plain text faces: every letter
        assert by_slug[slug].accuracy == 1.0, by_slug[slug].misses


def test_a_still_clip_renders_exactly_its_template_and_is_read_without_its_own_family():
    bank = templates()
    canvas = load_glyph(typeface("roboto_slab").path, "K")
    canvas = canvas.transformed(canvas.canvas_transform())
    clip = still_clip(canvas)
    own = (bank.slugs == "roboto_slab") & (bank.letters == "K")
    np.testing.assert_array_equal(ink_mask(clip.frame_contours(0)), bank.masks[own][0] > 0)
    reading = reads_as_letter(clip, "K", "roboto slab")  # family names are matched in any case
    assert reading.held_out_family == "Roboto Slab" and reading.share == 1.0 and reading.legible


def test_font_units_with_y_up_read_the_same_as_the_canvas():
    outline = load_glyph(typeface("dejavu_sans").path, "F")
    assert reads_as_letter(still_clip(outline, y_up=True), "F", "DejaVu Sans").share == 1.0
    assert reads_as_letter(still_clip(outline, y_up=False), "F", "DejaVu Sans").share < 1.0  # upside down


def test_a_collapsed_or_scribbled_clip_does_not_read_as_its_letter():
    rng = np.random.default_rng(0)
    scribble = Clip(rng.normal(size=(4, 60, 2)) * 50 + 160, np.zeros(60, int))
    assert reads_as_letter(scribble, "K").share < 0.5
    collapsed = Clip(np.full((4, 60, 2), 3.0), np.zeros(60, int))
    assert reads_as_letter(collapsed, "K").frames == [""] * 4  # no ink at all


def backend_result(outline, letter, frames=16):
    """A result.json as the backend writes it: per frame, contours of cubic control points, three
    per segment (on-curve point, outgoing handle, next incoming handle), canvas px."""
    canvas = outline.transformed(outline.canvas_transform())
    contours = [c[:, :3].reshape(-1, 2) for c in canvas.contours]
    lean = 0.04 * np.sin(2 * np.pi * np.arange(frames) / frames + 0.3)  # a shear: the top sways, the foot stays
    return {"protocol": 1, "letter": letter, "caption": "a letter swaying", "amplitudes": [[0.0] * 3],
            "frames": [[(c + np.outer(c[:, 1] - 256, [a, 0])).tolist() for c in contours] for a in lean]}


def test_the_backends_result_json_is_read_as_cubic_control_points(tmp_path):
    outline = load_glyph(typeface("dejavu_sans").path, "R")
    (tmp_path / "result.json").write_text(json.dumps(backend_result(outline, "R")))
    clip = load_clip(tmp_path / "result.json")
    assert clip.cubic and clip.letter == "R" and clip.n_frames == 16
    assert len(clip.frame_contours(0)[0]) == 8 * len(outline.contours[0])  # drawn along the curves
    evaluation = evaluate_clip(clip, family="DejaVu Sans")
    assert evaluation.reading.share == 1.0 and evaluation.motion.articulated > 1.0


def test_a_family_outside_the_bank_holds_nothing_out_only_when_the_clip_carries_it(k_basis):
    clip = replace(driven_clip(k_basis, np.zeros((4, k_basis.n_modes))), family="My Own Sans")
    assert evaluate_clip(clip).reading.held_out_family is None
    assert evaluate_clip(clip, family="inter").reading.held_out_family == "Inter"
    with pytest.raises(BankError, match="no family 'My Own Sans'"):
        evaluate_clip(clip, family="My Own Sans")


def test_a_clip_of_a_letter_outside_the_matcher_still_gets_its_motion(tmp_path):
    outline = load_glyph(typeface("dejavu_sans").path, "g")
    (tmp_path / "result.json").write_text(json.dumps(backend_result(outline, "g")))
    evaluation = evaluate_clip(load_clip(tmp_path / "result.json"))
    assert evaluation.reading is None and evaluation.motion.articulated > 1.0
    rows = {r.name: r for r in evaluation.rows()}
    assert rows["Reads as letter"].value is None and "'g' is not one of the uppercase" in rows["Reads as letter"].note


def test_stroke_width_is_measured_from_the_bank():
    measures = letter_stroke_widths("H")
    assert len(measures) == 14
    dejavu = measures[0]  # DejaVu Sans, the bank's first face: stems about 13 % of cap height
    assert 0.11 < dejavu.in_heights < 0.15
    assert 10 < moves_bar("H") < 25  # % of radius: half a median stroke
    with pytest.raises(BankError, match="uppercase"):
        moves_bar("h")


def test_moves_and_legible_needs_both_motion_and_the_letter(k_basis):
    still = evaluate_clip(driven_clip(k_basis, np.zeros((16, k_basis.n_modes))), "K", "DejaVu Sans")
    assert still.reading.legible and not still.moves_and_legible
    group, names = phase_groups(k_basis.modes)
    rng = np.random.default_rng(0)
    drive = Drive(rng.normal(0, 5.0, (k_basis.n_modes, 3)), rng.uniform(0, 2 * np.pi, len(names)), group)
    moving = evaluate_clip(driven_clip(k_basis, drive.coefficients(TIMES)), "K", "DejaVu Sans")
    assert moving.motion.articulated >= moving.bar and moving.reading.legible and moving.moves_and_legible
    torn = evaluate_clip(driven_clip(k_basis, 8 * drive.coefficients(TIMES)), "K", "DejaVu Sans")
    assert not torn.reading.legible and not torn.moves_and_legible


@pytest.mark.parametrize("letter,family,match", [
    ("k", None, "uppercase letters A-Z"), ("KK", None, "uppercase"), ("7", None, "uppercase"),
    ("K", "Helvetica", "no family 'Helvetica' in the typeface bank"),
])
def test_unknown_letters_and_families_are_clear_errors(k_basis, letter, family, match):
    clip = driven_clip(k_basis, np.zeros((4, k_basis.n_modes)))
    with pytest.raises(BankError, match=match):
        evaluate_clip(clip, letter, family)


def test_cli_prints_one_row_per_metric(tmp_path, k_basis, capsys):
    path = tmp_path / "result.json"
    replace(driven_clip(k_basis, np.zeros((16, k_basis.n_modes))), family="DejaVu Sans").save(path)
    assert metrics_main([str(path)]) == 0
    out = capsys.readouterr().out
    for name in ("Global", "Articulated", "Jerk", "Dead time", "Stretch", "Concentration", "Harmonic power k>3",
                 "Reads as letter", "Moves & legible", "Temporal consistency", "Concept"):
        assert name in out
    assert "DejaVu Sans held out" in out and "skipped" in out


def test_cli_json_is_strict_json_and_errors_name_the_fix(tmp_path, k_basis, capsys):
    still = driven_clip(k_basis, np.zeros((4, k_basis.n_modes)))
    path = tmp_path / "still.npz"
    still.save(path)
    assert metrics_main([str(path), "--letter", "K", "--json"]) == 0
    result = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert result["motion"]["concentration"] is None  # nothing moves: a share of nothing
    assert result["reading"]["share"] == 1.0 and result["moves_and_legible"] is False
    assert metrics_main([str(path), "--letter", "k"]) == 2
    assert "error:" in capsys.readouterr().err


def test_the_module_runs_as_a_command(tmp_path):
    bad = tmp_path / "clip.json"
    bad.write_text(json.dumps({"frames": [[[0, 0], [1, 0], [0, 1]]] * 2, "contour_ids": [0, 0, 0]}))
    out = subprocess.run([sys.executable, "-m", "modal_core.metrics", str(bad)], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "2 frame(s)" in out.stderr and "at least 4" in out.stderr


def test_image_model_scores_are_skipped_with_a_note_never_downloaded(tmp_path, monkeypatch):
    from modal_core.metrics.concept import optional_scores
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hub"))
    monkeypatch.delenv("MODAL_CLIP_WEIGHTS", raising=False)
    weights = tmp_path / "xclip"
    weights.mkdir()
    (weights / "config.json").write_text("{}")
    monkeypatch.setenv("MODAL_XCLIP_WEIGHTS", str(weights))
    temporal, concept = optional_scores()
    assert temporal.value is None and "no local weights for openai/clip-vit-base-patch32" in temporal.note
    assert str(tmp_path / "hub") in temporal.note and "nothing is downloaded" in temporal.note
    assert concept.value is None and f"weights found at {weights}" in concept.note
