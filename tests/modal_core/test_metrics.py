"""Motion metrics on synthetic clips with known answers, the clip table and its files, bad input."""
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modal_core.drive.periodic import Drive, phase_groups
from modal_core.metrics.clip import Clip, ClipError, load_clip
from modal_core.metrics.motion import motion_metrics
from modal_core.metrics.report import driven_clip, free_coefficients
from tests import waits

FRAMES = 16
TIMES = np.arange(FRAMES) / FRAMES


def bar_outline(n=40, width=4.0, height=1.0):
    """Evenly spaced points around a width × height rectangle centred on the origin, anticlockwise
    (with n = 40 every corner is a point and the points are symmetric about both axes)."""
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * [width / 2, height / 2]
    edge = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    s = np.linspace(0, edge.sum(), n, endpoint=False)
    along = np.concatenate([[0], np.cumsum(edge)])
    return np.column_stack([np.interp(s, along, corners[:, d]) for d in range(2)])


def clip_of(frames, contour_ids=None):
    frames = np.asarray(frames, float)
    return Clip(frames, np.zeros(frames.shape[1], int) if contour_ids is None else contour_ids)


def rotation(angles):
    c, s = np.cos(angles), np.sin(angles)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


REST = bar_outline()


def test_rigid_translation_has_no_articulation():
    path = np.column_stack([0.8 * np.sin(2 * np.pi * TIMES), 0.3 * np.cos(4 * np.pi * TIMES)])
    m = motion_metrics(clip_of(REST + path[:, None, :]))
    assert m.articulated < 1e-9
    assert m.global_motion > 10  # % of radius
    assert m.stretch == pytest.approx(1.0) and m.concentration == pytest.approx(0.25)


def test_rigid_rotation_has_almost_no_articulation():
    # the frame-mean rest shape of a rocking letter is a hair smaller than the letter (cos θ < 1);
    # that shrink is the only thing no rigid fit can explain
    frames = np.einsum("tij,nj->tni", rotation(0.1 * np.sin(2 * np.pi * TIMES + 0.3)), REST) + [2.0, -1.0]
    m = motion_metrics(clip_of(frames))
    assert m.articulated < 0.05 * m.global_motion
    assert m.articulated < 0.5


def test_pure_bend_has_no_global_motion():
    # an even bend of a bar symmetric about x = 0, with no net shift: the best rigid fit is the identity
    bend = REST[:, 0] ** 2 - np.mean(REST[:, 0] ** 2)
    frames = REST + (0.2 * np.sin(2 * np.pi * TIMES + 0.3))[:, None, None] * np.column_stack([0 * bend, bend])
    m = motion_metrics(clip_of(frames))
    assert m.global_motion < 1e-9
    assert m.articulated > 5


def test_still_clip_has_no_motion_and_divides_by_nothing():
    with np.errstate(all="raise"):
        m = motion_metrics(clip_of(np.repeat(REST[None], FRAMES, axis=0)))
    assert m.global_motion == 0 and m.articulated == 0 and m.jerk == 0
    assert m.dead_time == pytest.approx(1.0) and m.stretch == pytest.approx(1.0)
    assert np.isnan(m.concentration) and np.all(np.isnan(m.harmonic_power))  # shares of nothing


def test_constant_velocity_is_all_dead_time_and_a_sinusoid_almost_none():
    coasting = motion_metrics(clip_of(REST + (3.0 * TIMES)[:, None, None] * [1.0, 0.5]))
    assert coasting.dead_time == pytest.approx(1.0) and coasting.jerk < 1e-9
    swaying = motion_metrics(clip_of(REST + np.sin(2 * np.pi * TIMES + 0.3)[:, None, None] * [1.0, 0.5]))
    assert swaying.dead_time < 0.05


def test_every_point_swinging_on_an_ellipse_is_never_dead():
    orbit = np.column_stack([np.cos(2 * np.pi * TIMES), 0.5 * np.sin(2 * np.pi * TIMES)])
    assert motion_metrics(clip_of(REST + orbit[:, None, :])).dead_time == 0.0


def test_sum_of_three_harmonics_has_no_power_above_the_third():
    rng = np.random.default_rng(1)
    wave = sum(rng.normal(size=(1, len(REST), 2)) * np.sin(2 * np.pi * k * TIMES + rng.uniform(0, 6))[:, None, None]
               for k in (1, 2, 3))
    shares = motion_metrics(clip_of(REST + 0.05 * wave)).harmonic_power
    assert shares[3] < 1e-20
    assert sum(shares) == pytest.approx(1.0)


def test_harmonic_drive_of_the_basis_keeps_power_below_the_fourth_harmonic_a_free_drive_does_not(k_basis):
    group, names = phase_groups(k_basis.modes)
    rng = np.random.default_rng(0)
    drive = Drive(rng.normal(0, 5.0, (k_basis.n_modes, 3)), rng.uniform(0, 2 * np.pi, len(names)), group)
    coefficients = drive.coefficients(TIMES)
    harmonic = motion_metrics(driven_clip(k_basis, coefficients))
    free = motion_metrics(driven_clip(k_basis, free_coefficients(coefficients, rng)))
    assert harmonic.harmonic_power[3] < 1e-3  # only tanh's soft clamp reaches past k = 3
    assert free.harmonic_power[3] > 0.3
    assert free.jerk > 2 * harmonic.jerk  # the paper: jerk more than triples


def test_jerk_and_the_motion_split_are_free_of_scale():
    shear_and_bend = np.column_stack([REST[:, 1], REST[:, 0] ** 2])
    frames = REST + 0.3 * np.sin(2 * np.pi * TIMES + 0.3)[:, None, None] * shear_and_bend
    small, large = motion_metrics(clip_of(frames)), motion_metrics(clip_of(100.0 * frames))
    for a, b in [(small.jerk, large.jerk), (small.articulated, large.articulated),
                 (small.global_motion, large.global_motion), (small.dead_time, large.dead_time)]:
        assert a == pytest.approx(b, rel=1e-9)
    assert large.radius == pytest.approx(100 * small.radius)


def test_stretch_is_the_largest_edge_ratio_and_never_spans_two_contours():
    left, right = bar_outline(24) - [3, 0], bar_outline(24) + [3, 0]
    ids = np.repeat([0, 1], 24)
    apart = np.array([np.vstack([left - [s, 0], right + [s, 0]]) for s in np.sin(2 * np.pi * TIMES)])
    assert motion_metrics(clip_of(apart, ids)).stretch == pytest.approx(1.0)  # contours drift apart, nothing tears
    scale = 1 + 0.5 * np.sin(2 * np.pi * TIMES)
    assert motion_metrics(clip_of(scale[:, None, None] * REST)).stretch == pytest.approx(1.5, rel=1e-2)


def test_stretch_leaves_out_edges_far_shorter_than_the_median():
    rest = np.insert(REST, 1, REST[0] + [1e-3, 0], axis=0)  # a tiny edge next to the first point
    frames = np.repeat(rest[None], FRAMES, axis=0)
    frames[:, 1, 0] += 0.05 * np.sin(2 * np.pi * TIMES)  # stretch that edge fifty-fold and pinch it
    assert motion_metrics(clip_of(frames)).stretch < 1.3  # only its long neighbour counts


def tip_concentration(rest):
    tip = np.clip(rest[:, 0] - 1.0, 0, None)  # only the right end moves, more the further out
    sway = np.sin(2 * np.pi * TIMES + 0.3)[:, None, None] * np.column_stack([0 * tip, tip])
    return motion_metrics(clip_of(rest + sway)).concentration


def test_concentration_counts_outline_length_not_how_densely_it_is_sampled():
    fine = bar_outline(480)
    even = fine[::4]
    uneven = fine[(fine[:, 0] < 0) | (np.arange(480) % 4 == 0)]  # the still left half sampled 4× as densely
    assert tip_concentration(even) > 0.9
    assert tip_concentration(uneven) == pytest.approx(tip_concentration(even), abs=0.02)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), frames=st.integers(4, 24), size=st.sampled_from([1e-3, 1.0, 300.0]),
       angle=st.floats(-np.pi, np.pi), shift=st.floats(-50, 50))
def test_any_clip_measures_in_range_and_the_same_when_placed_elsewhere(seed, frames, size, angle, shift):
    rng = np.random.default_rng(seed)
    rest = bar_outline(40)
    points = rest + rng.normal(0, rng.uniform(0.01, 0.5), (frames, 40, 2)) * rng.uniform(0, 1, (1, 40, 1))
    m = motion_metrics(clip_of(points))
    values = [m.global_motion, m.articulated, m.jerk, m.dead_time, m.stretch]
    assert np.all(np.isfinite(values)) and min(values) >= 0 and 0 <= m.dead_time <= 1 + 1e-12
    if np.isfinite(m.concentration):
        assert 0.25 - 1e-9 <= m.concentration <= 1 + 1e-9 and sum(m.harmonic_power) == pytest.approx(1.0)
    placed = motion_metrics(clip_of(size * points @ rotation(angle).T + shift))
    for a, b in zip(values + [m.concentration], [placed.global_motion, placed.articulated, placed.jerk,
                                                 placed.dead_time, placed.stretch, placed.concentration]):
        assert b == pytest.approx(a, rel=1e-6, abs=1e-6, nan_ok=True)


# -- the table and its files -------------------------------------------------------------------

def test_clip_round_trips_through_npz_and_json(tmp_path):
    clip = Clip(np.random.default_rng(0).normal(size=(5, 7, 2)), [0, 0, 0, 1, 1, 1, 1], letter="K",
                family="Inter", y_up=True)
    for name in ("clip.npz", "clip.json"):
        clip.save(tmp_path / name)
        back = load_clip(tmp_path / name)
        np.testing.assert_array_equal(back.points, clip.points)
        assert back.contour_ids.tolist() == clip.contour_ids.tolist()
        assert (back.letter, back.family, back.y_up, back.fill_rule) == ("K", "Inter", True, "nonzero")


def test_nested_json_gives_each_frame_as_its_contours(tmp_path):
    frames = np.random.default_rng(0).normal(size=(4, 9, 2))
    nested = [[f[:5].tolist(), f[5:].tolist()] for f in frames]
    (tmp_path / "clip.json").write_text(json.dumps({"frames": nested, "letter": "A"}))
    clip = load_clip(tmp_path / "clip.json")
    np.testing.assert_array_equal(clip.points, frames)
    assert clip.contour_ids.tolist() == [0] * 5 + [1] * 4 and clip.letter == "A" and not clip.cubic
    assert clip.edges()[4].tolist() == [4, 0] and clip.edges()[8].tolist() == [8, 5]  # each contour closes on itself


def frames_json(frames, **extra):
    return json.dumps({"frames": frames, **extra})


GOOD = np.random.default_rng(0).normal(size=(4, 6, 2))
IDS = [0] * 6


@pytest.mark.parametrize("text,match", [
    (frames_json(np.where(np.arange(4)[:, None, None] == 1, np.nan, GOOD).tolist(), contour_ids=IDS),
     r"frame\(s\) \[1\] hold NaN"),
    (frames_json(GOOD[:3].tolist(), contour_ids=IDS), "at least 4"),
    (frames_json([GOOD[0].tolist(), GOOD[1, :5].tolist(), GOOD[2].tolist(), GOOD[3].tolist()], contour_ids=IDS),
     "frame 1 has 5 points but frame 0 has 6"),
    (frames_json([[f[:3].tolist(), f[3:].tolist()] for f in GOOD[:3]] + [[GOOD[3].tolist()]]),
     "frame 3 has contours of \\[6\\] points, frame 0 of \\[3, 3\\]"),
    (frames_json(GOOD.tolist(), contour_ids=[0, 0, 0, 0, 0]), "6 integers"),
    (frames_json(GOOD.tolist(), contour_ids=[0, 0, 1, 1, 0, 0]), "not consecutive"),
    (frames_json(GOOD.tolist(), contour_ids=[0, 0, 0, 0, 1, 1]), "at least 3"),
    (frames_json(GOOD[:, :4].tolist(), contour_ids=[0] * 4, protocol=1), "cannot be closed cubics"),
    (frames_json(GOOD.tolist()), "contour_ids"),
    (frames_json([[["x", 1]] * 6] * 4, contour_ids=IDS), "pair of numbers"),
    (json.dumps({"points": GOOD.tolist()}), "no 'frames'"),
    ("{not json", "not valid JSON"),
    ("[" * 100_000 + "]" * 100_000, "not valid JSON .nested too deeply"),
    (frames_json((GOOD * 1e300).tolist(), contour_ids=IDS), "coordinates reach .*e\\+300, beyond 1e\\+09"),
    (frames_json(GOOD.tolist(), contour_ids=IDS, letter=5), "'letter' must be a str, got 5"),
    (frames_json(GOOD.tolist(), contour_ids=IDS, y_up="no"), "'y_up' must be a bool, got 'no'"),
])
def test_bad_clip_files_are_clear_errors(tmp_path, text, match):
    path = tmp_path / "clip.json"
    path.write_text(text)
    with pytest.raises(ClipError, match=match):
        load_clip(path)


def test_bad_tables_are_clear_errors(tmp_path):
    with pytest.raises(ClipError, match=r"\[frames, points, 2\]"):
        Clip(np.zeros((5, 6, 3)), np.zeros(6, int))
    points = np.zeros((5, 6, 2))
    points[2, 3, 1] = np.inf
    with pytest.raises(ClipError, match=r"frame\(s\) \[2\]"):
        Clip(points, np.zeros(6, int))
    with pytest.raises(ClipError, match="does not exist"):
        load_clip(tmp_path / "missing.npz")
    with pytest.raises(ClipError, match="no 'contour_ids' array"):
        np.savez(tmp_path / "bad.npz", points=GOOD)
        load_clip(tmp_path / "bad.npz")
    with pytest.raises(ClipError, match="no length"):
        motion_metrics(Clip(np.ones((4, 6, 2)), np.zeros(6, int)))


@pytest.mark.parametrize("member", ["points", "contour_ids"])
def test_an_npz_with_a_raw_pickle_member_is_not_readable_and_is_not_run(tmp_path, member):
    import pickle
    import zipfile
    path = tmp_path / "pickled.npz"
    np.savez(path, points=np.zeros((5, 6, 2)), contour_ids=np.zeros(6, int))
    with zipfile.ZipFile(path) as source:
        kept = {name: source.read(name) for name in source.namelist() if not name.startswith(member)}
    with zipfile.ZipFile(path, "w") as target:
        for name, data in kept.items():
            target.writestr(name, data)
        target.writestr(member, pickle.dumps(["not", "an", "array"]))  # no .npy: np.load returns bytes
    with pytest.raises(ClipError, match=f"not a readable .npz \\(its '{member}' member"):
        load_clip(path)
    with pytest.raises(ClipError, match="every frame must log the same points"):
        Clip.from_frames([[REST[:10]], [REST[:10], REST[10:]]])


@pytest.mark.parametrize("content,match", [
    (b"", "'bad.npz' is not a readable .npz .No data left"),
    (b"PK\x03\x04" + bytes(range(256)) * 4, "'bad.npz' is not a readable .npz"),
    ({"letter": np.array(["K", "A"])}, "'letter' must be one value, got an array of shape .2,."),
    ({"fill_rule": np.array(5)}, "'fill_rule' must be a str, got 5"),
])
def test_bad_npz_files_are_clear_errors(tmp_path, content, match):
    path = tmp_path / "bad.npz"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        np.savez(path, points=GOOD, contour_ids=np.array(IDS), **content)
    with pytest.raises(ClipError, match=match):
        load_clip(path)


def test_a_clip_too_big_for_memory_is_named(tmp_path, monkeypatch):
    Clip(GOOD, IDS).save(tmp_path / "clip.npz")

    def out_of_memory(*args, **kwargs):  # what np.load raises for a 2.4 GB member under a memory limit
        raise MemoryError
    monkeypatch.setattr(np, "load", out_of_memory)
    with pytest.raises(ClipError, match="'clip.npz' .* does not fit in memory; measure a shorter clip"):
        load_clip(tmp_path / "clip.npz")


def test_a_clip_whose_working_copies_do_not_fit_is_refused_before_any_is_made():
    from modal_core.metrics.motion import WORKING_COPIES, check_fits
    clip = Clip(GOOD, IDS)
    need = WORKING_COPIES * clip.points.nbytes
    check_fits(clip, free=need)
    with pytest.raises(ClipError, match=r"needs about .* GB \(8 working copies of the clip\).* is free; "
                                        r"measure fewer frames"):
        check_fits(clip, free=need - 1)


# the metrics CLI under an address-space limit that leaves room to load the clip (a few copies of
# it) but not to take its spectra: a real MemoryError from numpy, not a stand-in
UNDER_A_LIMIT = """
import os, resource, sys
import numpy as np
from modal_core.metrics.__main__ import main
clip_bytes = int(sys.argv[2])
used = int(open("/proc/self/statm").read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
resource.setrlimit(resource.RLIMIT_AS, (used + 4 * clip_bytes, resource.RLIM_INFINITY))
sys.exit(main([sys.argv[1]]))
"""


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="reads the address space from /proc (Linux)")
def test_a_clip_that_loads_but_whose_fft_does_not_fit_is_refused_not_a_traceback(tmp_path):
    n_frames, n_points = 200, 40000  # 128 MB of points
    angle = np.linspace(0, 2 * np.pi, n_points, endpoint=False)
    ring = np.column_stack([np.cos(angle), np.sin(angle)]) * 100
    points = ring[None] * (1 + 0.05 * np.sin(2 * np.pi * np.arange(n_frames) / n_frames))[:, None, None]
    Clip(points, np.zeros(n_points, int)).save(tmp_path / "big.npz")
    done = waits.run([sys.executable, "-c", UNDER_A_LIMIT, str(tmp_path / "big.npz"), str(points.nbytes)],
                     text=True, cwd=Path(__file__).parents[2])
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert re.search(r"error: measuring 200 frames of 40000 points needs about 1\.02 GB .* is free; measure "
                     r"fewer frames", done.stderr), done.stderr
