import numpy as np
import pytest

from modal_core.drive import A_MAX, phase_groups
from modal_core.presets import PRESETS, amplitude_for_peak, preset_drive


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
    from modal_core.drive import Drive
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
