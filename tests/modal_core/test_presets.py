import warnings

import numpy as np
import pytest

from modal_core.blender_side.stored import StoredBasis
from modal_core.drive.periodic import A_MAX, phase_groups
from modal_core.drive.presets import MAX_BOOST, PRESETS, WIDTH_BAR, amplitude_for_peak, preset_drive
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import default_font, typeface
from modal_core.metrics.smoothness import StrokeCheck, smoothness, stroke_width_rates
from modal_core.modes.curve_modes import modal_curve


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_is_a_seamless_bounded_loop(k_basis, name):
    drive = preset_drive(name, k_basis.modes)
    assert drive.amplitudes.shape == (k_basis.n_modes, 3)
    assert np.abs(drive.amplitudes).max() > 0
    alpha = drive.coefficients(np.linspace(0, 1, 97))
    np.testing.assert_allclose(alpha[0], alpha[-1], atol=1e-9)
    assert np.abs(alpha).max() < A_MAX
    group, names = phase_groups(k_basis.modes)
    np.testing.assert_array_equal(drive.phase_group, group)
    assert len(drive.phases) == len(names)


def test_peak_share_inverts_the_tanh():
    a = amplitude_for_peak(0.5, 20.7, 3)
    from modal_core.drive.periodic import Drive
    d = Drive([[a, 0, 0]], [0.0], [0])
    assert d.coefficients(np.linspace(0, 1, 401)).max() == pytest.approx(0.5 * 20.7, rel=1e-4)
    with pytest.raises(ValueError):
        amplitude_for_peak(1.0, 20.7, 3)


def test_presets_move_what_they_say(k_basis):
    modes = k_basis.modes
    kinds = np.array([m.kind for m in modes])
    flap = preset_drive("flap", modes)
    assert np.all(flap.amplitudes[kinds != "rotate"] == 0) and np.all(flap.amplitudes[kinds == "rotate", 0] > 0)
    parts = k_basis.partition.names
    group, names = phase_groups(modes)
    flap_phases = [flap.phases[names.index(p)] for p in parts]
    assert flap_phases[:2] == [0.0, np.pi]
    wave = preset_drive("wave", modes)
    wave_phases = [wave.phases[names.index(p)] for p in parts]
    assert np.all(np.diff(wave_phases) < 0)  # one part after another
    jiggle = preset_drive("jiggle", modes)
    assert np.all(jiggle.amplitudes[:, 0] == 0) and np.abs(jiggle.amplitudes[:, 1:]).sum() > 0


def test_gait_is_seeded(k_basis):
    a, b, c = (preset_drive("gait", k_basis.modes, seed=s) for s in (3, 3, 4))
    np.testing.assert_array_equal(a.amplitudes, b.amplitudes)
    np.testing.assert_array_equal(a.phases, b.phases)
    assert not np.allclose(a.amplitudes, c.amplitudes)
    assert np.abs(a.amplitudes[:, 0]).mean() > np.abs(a.amplitudes[:, 2]).mean()  # harmonics fall off


def test_unknown_preset_names_the_choices(k_basis):
    with pytest.raises(ValueError, match="sway"):
        preset_drive("dance", k_basis.modes)


@pytest.fixture(scope="module")
def a_curve():
    """DejaVu Sans A: breathe thickens a leg where the crossbar meets it by over 20 % unbudgeted."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return modal_curve(load_glyph(default_font(), "A"), "A")


def _widest_change(curve, drive):
    return smoothness(curve.drawn_rest(), curve.drawn(drive.coefficients(drive.loop_times()))).stroke_width_change


def test_the_stroke_budget_keeps_every_width_and_gives_back_the_motion(a_curve):
    basis = a_curve.basis
    joints, rates = basis.joints(), stroke_width_rates(a_curve)
    free = preset_drive("breathe", basis.modes, joints=joints)
    kept = preset_drive("breathe", basis.modes, joints=joints, strokes=rates)
    assert _widest_change(a_curve, free) > 0.2 >= _widest_change(a_curve, kept)
    factor = np.linalg.norm(kept.amplitudes, axis=1) / np.maximum(np.linalg.norm(free.amplitudes, axis=1), 1e-300)
    moving = np.abs(free.amplitudes).sum(axis=1) > 0
    assert factor[moving].min() < 0.9  # an offending mode plays smaller,
    assert factor[moving].max() > 1.1 and factor.max() <= MAX_BOOST + 1e-9  # one that strains little larger,
    # and the modes move as much as before in all (breathe turns no part: each mode is its own factor)
    size = [np.sqrt((d.coefficients(d.loop_times(64)) ** 2).mean(axis=0)).sum() for d in (free, kept)]
    assert 0.9 * size[0] < size[1] <= size[0] * (1 + 1e-6)
    np.testing.assert_array_equal(kept.phases, free.phases)


def test_the_budget_scales_the_rigid_modes_together_and_leaves_a_drive_within_it_alone(a_curve):
    basis = a_curve.basis
    joints, rates = basis.joints(), stroke_width_rates(a_curve)
    rigid = np.array([m.layer == "rigid" for m in basis.modes])
    for name in PRESETS:
        free = preset_drive(name, basis.modes, joints=joints)
        kept = preset_drive(name, basis.modes, joints=joints, strokes=rates)
        moved = np.abs(free.amplitudes[rigid]) > 0
        ratio = kept.amplitudes[rigid][moved] / free.amplitudes[rigid][moved]
        np.testing.assert_allclose(ratio, ratio[0] if len(ratio) else 1.0, rtol=1e-9)  # joints stay together
    calm = preset_drive("sway", basis.modes, joints=joints, strength=0.2)
    budgeted = preset_drive("sway", basis.modes, joints=joints, strength=0.2, strokes=rates)
    np.testing.assert_array_equal(budgeted.amplitudes, calm.amplitudes)


def test_a_stored_basis_keeps_the_rates_blender_plays(a_curve):
    basis = a_curve.basis
    record = StoredBasis.from_basis(basis, np.zeros((0, 2)), a_curve.key_units).to_record()
    np.testing.assert_allclose(StoredBasis.from_record(record).stroke_rates, stroke_width_rates(a_curve), atol=1e-12)
    del record["stroke_rates"]  # a record written before the rates: presets play without the budget
    assert StoredBasis.from_record(record).stroke_rates is None


@pytest.fixture(scope="module")
def mono_a():
    """JetBrains Mono A: jiggle within the budget as summed (12 %), 20.9 % as drawn."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return modal_curve(load_glyph(typeface("jetbrains_mono").path, "A"), "A")


def test_the_check_reads_the_reports_width_and_holds_the_drawn_strokes_to_the_bar(mono_a):
    basis = mono_a.basis
    check = StrokeCheck.of_curve(mono_a)
    settings = {"joints": basis.joints(), "strokes": mono_a.stroke_rates()}
    budgeted = preset_drive("jiggle", basis.modes, **settings)
    alphas = budgeted.coefficients(budgeted.loop_times())
    assert check.width_change(alphas) == pytest.approx(_widest_change(mono_a, budgeted), abs=1e-9)
    assert _widest_change(mono_a, budgeted) > 0.2  # the linear budget misjudges this one
    checked = preset_drive("jiggle", basis.modes, check=check, **settings)
    assert WIDTH_BAR - 0.02 < _widest_change(mono_a, checked) <= WIDTH_BAR
    ratio = checked.amplitudes[budgeted.amplitudes != 0] / budgeted.amplitudes[budgeted.amplitudes != 0]
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)  # one factor: joints and the motion's shape kept
    assert 0.5 < ratio[0] < 1
    # a drive already within the bar plays as it was
    calm = preset_drive("sway", basis.modes, **settings)
    np.testing.assert_array_equal(preset_drive("sway", basis.modes, check=check, **settings).amplitudes,
                                  calm.amplitudes)
