"""modal_core.title.solver_pool: glyphs solved in warm worker processes give what solving them here
gives, errors come back as themselves, a killed worker fails only the glyph it held, and no worker
outlives its parent."""
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import shapely

from modal_core.errors import OutlineError
from modal_core.geometry.glyph import load_glyph
from modal_core.geometry.outline import Outline, filled_region
from modal_core.geometry.typefaces import default_font
from modal_core.title.solver_pool import SolverLost, SolverPool
from modal_core.title.solving import GlyphSource, solve_glyph
from tests.waits import STALL_S  # a wait fails only after this long with nothing changed

REPO = Path(__file__).resolve().parents[2]


def source(letter: str) -> GlyphSource:
    outline = load_glyph(default_font(), letter)
    return GlyphSource(letter, repr(letter), outline, [triangles(filled_region(outline))])


def triangles(region) -> np.ndarray:
    """The region's triangles' corners (F, 3, 2), as Blender's fill gives them."""
    return np.array([np.asarray(t.exterior.coords)[:3] for t in shapely.delaunay_triangles(region).geoms
                     if region.contains(t.representative_point())])


def touching_squares() -> GlyphSource:
    """Two squares that meet at a corner: no fill rule can mesh them."""
    def square(x, y):
        return [(x, y), (x + 100, y), (x + 100, y + 100), (x, y + 100)]
    contours = []
    for corners in (square(0, 0), square(100, 100)):
        c = np.array(corners, float)
        ends = np.roll(c, -1, axis=0)
        contours.append(np.stack([c, c + (ends - c) / 3, c + 2 * (ends - c) / 3, ends], axis=1))
    outline = Outline(contours, "evenodd")
    return GlyphSource("X", "'X'", outline, [np.array([[(0, 0), (100, 0), (100, 100)], [(0, 0), (100, 100), (0, 100)],
                                                        [(100, 100), (200, 100), (200, 200)],
                                                        [(100, 100), (200, 200), (100, 200)]], float)])


@pytest.fixture
def pool():
    made = SolverPool(2)
    yield made
    made.close()


def _exited(pid: int) -> bool:
    """Whether the child `pid` has ended (left unreaped, for its Popen to reap)."""
    return os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None


def test_a_glyph_solved_in_a_worker_is_the_glyph_solved_here_with_its_warnings(pool):
    letters = ["K", "&", "A"]  # '&' has no part table entry: a warning comes back with it
    answers = [pool.submit(source(c)) for c in letters]
    for letter, answer in zip(letters, answers):
        there, here = answer.result(), solve_glyph(source(letter))
        assert there.warnings == here.warnings
        assert there.curve.basis.n_modes == here.curve.basis.n_modes
        for (a, b) in zip(there.curve.displacements, here.curve.displacements):
            assert all(np.allclose(x, y, atol=1e-9) for x, y in zip(a, b))
        assert np.allclose(there.curve.stroke_rates(), here.curve.stroke_rates())
    assert any("no entry in the part table" in w for w in answers[1].result().warnings)
    assert len(pool.pids()) == 2 and os.getpid() not in pool.pids()


def test_an_error_comes_back_as_itself_and_the_worker_goes_on(pool):
    with pytest.raises(OutlineError, match="touches itself"):
        pool.submit(touching_squares()).result()
    assert pool.submit(source("L")).result().curve.basis.n_modes > 0


def test_a_killed_worker_fails_the_glyph_it_held_by_name_and_the_next_glyph_gets_a_fresh_one():
    pool = SolverPool(1)
    try:
        pool.submit(source("I")).result()  # warm: its process is up and waiting
        [pid] = pool.pids()
        os.kill(pid, signal.SIGKILL)
        while not _exited(pid):
            time.sleep(0.05)
        with pytest.raises(SolverLost, match=r"the solver process for 'T' ended \(exit code -9"):
            pool.submit(source("T")).result()
        assert pool.submit(source("T")).result().curve.basis.n_modes > 0
        assert pool.pids() != [pid] and pool.unavailable is None
    finally:
        pool.close()


def test_no_solver_process_can_start_and_the_pool_says_why():
    pool = SolverPool(1, python="/nonexistent/python3")
    try:
        with pytest.raises(SolverLost, match="could not start"):
            pool.submit(source("I")).result()
        assert "/nonexistent/python3" in pool.unavailable
    finally:
        pool.close()


def test_close_cancels_waiting_glyphs_and_ends_every_worker():
    pool = SolverPool(1)
    pool.submit(source("I")).result()
    pids = pool.pids()
    waiting = [pool.submit(source(c)) for c in "MWB"]
    pool.close()
    assert all(a.done() for a in waiting) and any(a.cancelled() for a in waiting)
    assert all(not os.path.exists(f"/proc/{pid}") for pid in pids)


def test_the_workers_of_a_killed_parent_exit(tmp_path):
    script = textwrap.dedent("""
        import sys, time
        from modal_core.title.solver_pool import SolverPool
        pool = SolverPool(2)
        while len(pool.pids()) < 2:
            time.sleep(0.05)
        print(*pool.pids(), flush=True)
        time.sleep(3600)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                              cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)})
    pids = [int(p) for p in parent.stdout.readline().split()]
    assert len(pids) == 2
    parent.kill()
    parent.wait()
    alive, last_change = set(pids), time.monotonic()
    while alive:  # each reads the end of its stdin and exits
        gone = {pid for pid in alive if not os.path.exists(f"/proc/{pid}") or
                open(f"/proc/{pid}/stat").read().split(")")[1].split()[0] == "Z"}
        if gone:
            alive, last_change = alive - gone, time.monotonic()
        assert time.monotonic() - last_change < STALL_S, f"workers {sorted(alive)} outlived their parent"
        time.sleep(0.1)
