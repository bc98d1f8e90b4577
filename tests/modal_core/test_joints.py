import warnings

import numpy as np
import pytest

from modal_core.blender_side.stored import StoredBasis
from modal_core.drive.presets import PRESETS, preset_drive
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.typefaces import default_font
from modal_core.modes.basis import compute_basis


@pytest.fixture(scope="module")
def bases():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {c: compute_basis(load_glyph(default_font(), c), c) for c in "WRA"}


def _named(basis, joints):
    return [tuple(basis.partition.names[i] for i in pq) for pq in joints.parts]


def test_joints_are_where_parts_meet(bases):
    w = bases["W"]
    assert _named(w, w.joints()) == [("outer_left", "inner_left"), ("inner_left", "inner_right"),
                                     ("inner_right", "outer_right")]  # a chain, outer parts never meet
    r = bases["R"]
    joints = r.joints()
    stem_bowl = [h for pq, h in zip(_named(r, joints), joints.points) if pq == ("stem", "bowl")]
    assert len(stem_bowl) == 2 and abs(stem_bowl[0][1] - stem_bowl[1][1]) > 60  # the bowl's top and its waist
    # the leg leaves the waist where bowl and stem meet: one hinge for all three parts there
    waist = [h for pq, h in zip(_named(r, joints), joints.points) if "leg" in pq]
    assert len(waist) == 2 and np.allclose(waist[0], waist[1])
    assert min(np.linalg.norm(waist[0] - h) for h in stem_bowl) < 1e-9


def _raw(drive, t):
    """What each mode plays before the drive's tanh: Σ_k a_mk sin(2πkt + φ_m), (len(t), n_modes)."""
    k = np.arange(1, drive.harmonics + 1)
    angle = 2 * np.pi * k[None, None] * t[:, None, None] + drive.phases[drive.phase_group][None, :, None]
    return (drive.amplitudes[None] * np.sin(angle)).sum(axis=2)


@pytest.mark.parametrize("letter", "WRA")
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_kept_presets_move_no_joint_apart_at_any_time(bases, letter, name):
    basis = bases[letter]
    joints = basis.joints()
    free, kept = preset_drive(name, basis.modes), preset_drive(name, basis.modes, joints=joints)
    t = np.linspace(0, 1, 61)
    apart = np.abs(_raw(free, t) @ joints.separation.T).max()
    assert np.abs(_raw(kept, t) @ joints.separation.T).max() <= 1e-9 * max(apart, 1.0)
    rigid = np.array([m.layer == "rigid" for m in basis.modes])
    np.testing.assert_array_equal(kept.amplitudes[~rigid], free.amplitudes[~rigid])  # bends play as designed
    np.testing.assert_array_equal(kept.phases, free.phases)
    if name in ("sway", "flap", "wave", "gait"):  # these turn or shift parts, and some part came apart
        assert apart > 0.1


def test_a_part_joined_once_still_swings_about_its_joint(bases):
    w = bases["W"]
    kept = preset_drive("flap", w.modes, joints=w.joints())
    names = w.mode_names
    for part in ("outer_left", "outer_right"):
        assert abs(kept.amplitudes[names.index(f"{part}.rotate"), 0]) > 1.0  # px of α: a visible swing
    # the flap's size is given back to what the joints allow, up to twice what is left
    free = preset_drive("flap", w.modes)
    assert 0.5 < np.linalg.norm(kept.amplitudes) / np.linalg.norm(free.amplitudes) <= 1.0 + 1e-9


def test_a_stored_basis_finds_the_same_joints(bases):
    basis = bases["R"]
    record = StoredBasis.from_basis(basis, np.zeros((0, 2)), np.ones(basis.n_modes)).to_record()
    stored, direct = StoredBasis.from_record(record).joints(), basis.joints()
    np.testing.assert_array_equal(stored.parts, direct.parts)
    np.testing.assert_allclose(stored.points, direct.points)
    np.testing.assert_allclose(stored.separation, direct.separation, atol=1e-12)
