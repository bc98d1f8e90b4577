"""Blender as a Python module with this extension installed the way a designer installs it.

`make extension` builds the zips with Blender's own tool; `start()` points Blender's user
resources at a fresh folder (nothing in ~/.config is read or written), installs the linux-x64 zip
with `extensions.package_install_files` and enables it. Shared by the tests, `make demo` and the
benchmarks. Blender reads BLENDER_USER_RESOURCES once, when bpy is first imported.

bpy as a module has no event loop: `run_until` ticks the extension's queue as its timer would,
waiting on the jobs' progress rather than on a clock, and `reset` empties the queue between tests.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from sds_backend import protocol
from tests import waits
from tests.waits import STALL_S  # a job's wait, as a child's, fails after this long with nothing moved

REPO = Path(__file__).resolve().parents[2]
MANIFEST = tomllib.loads((REPO / "blender_manifest.toml").read_text())
PACKAGE = f"bl_ext.user_default.{MANIFEST['id']}"


def zip_path(platform: str = "linux-x64") -> Path:
    return REPO / "build" / f"{MANIFEST['id']}-{MANIFEST['version']}-{platform.replace('-', '_')}.zip"


def build_extension() -> subprocess.CompletedProcess:
    """`make extension`: fetch the wheels (once), validate the manifest, build every platform's zip."""
    return subprocess.run(["make", "--no-print-directory", "-C", str(REPO), "extension"],
                          capture_output=True, text=True, check=True)


def start(user_resources: str | None = None):
    """Import bpy with its own user folder, install and enable the built extension; its module."""
    if "bpy" in sys.modules:
        raise RuntimeError("bpy was imported before the harness could give Blender its own user folder")
    os.environ["BLENDER_USER_RESOURCES"] = user_resources or tempfile.mkdtemp(prefix="mkt-blender-")
    import bpy
    result = bpy.ops.extensions.package_install_files(filepath=str(zip_path()), repo="user_default",
                                                      enable_on_install=True)
    if result != {'FINISHED'} or PACKAGE not in bpy.context.preferences.addons:
        raise RuntimeError(f"installing {zip_path().name} failed: {result}")
    return sys.modules[PACKAGE]


def text_object(body: str = "K", font=None, name: str = "Text"):
    """A text object in the active scene (the built-in font unless a path is given)."""
    import bpy
    curve = bpy.data.curves.new(name, 'FONT')
    curve.body = body
    if font is not None:
        curve.font = bpy.data.fonts.load(str(font), check_existing=True)
    obj = bpy.data.objects.new(name, curve)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj


def run_until(tasks, done, stall_s=STALL_S) -> list[float]:
    """Tick the extension's timer as Blender would (bpy as a module has no event loop) until
    `done()`; how long each tick held the interface (ms). A slow machine only makes the wait longer:
    it fails when nothing progressed for `stall_s` (see `progress`), with what the jobs last said."""
    ticks, seen, since = [], progress(tasks), time.monotonic()
    while not done():
        now = progress(tasks)
        if now != seen:
            seen, since = now, time.monotonic()
        elif time.monotonic() - since > stall_s:
            raise TimeoutError(f"no progress for {stall_s:.0f} s; {last_words(tasks)}")
        start = time.perf_counter()
        tasks.tick()
        ticks.append(1e3 * (time.perf_counter() - start))
        time.sleep(tasks.TICK)
    return ticks


def _events_file(job) -> Path:
    return Path(job.job_dir) / protocol.EVENTS_FILE


def progress(tasks) -> tuple:
    """What moves while the extension's work goes on: each job's status and how much of its event log
    the backend has written, each title's status, the setup's latest line."""
    def written(job):
        try:
            return _events_file(job).stat().st_size
        except OSError:  # not started yet
            return 0

    setup = tasks.SETUP
    return ([(job.status, written(job)) for job in tasks.JOBS.values()], [t.status for t in tasks.TITLES.values()],
            (setup.live, setup.message) if setup is not None else None)


def _tail(path: Path, lines: int) -> list[str]:
    try:
        return path.read_text(errors="replace").splitlines()[-lines:]
    except OSError:
        return []


def last_words(tasks, lines: int = 6) -> str:
    """Each job's state with the last lines of its events and of its log, and the setup's."""
    said = [f"'{job.name}' {job.status}: {job.message}; last events {_tail(_events_file(job), lines)}; "
            f"log {_tail(job.log, lines)}" for job in tasks.JOBS.values()]
    if tasks.SETUP is not None:
        said.append(f"Set Up Backend: {tasks.SETUP.message}; log {_tail(tasks.SETUP.log, lines)}")
    return "\n".join(said) or "no job and no setup"


def release(job) -> None:
    """Let a backend held at its step (protocol.HOLD_ENV) go on; before it holds, it then never does."""
    (Path(job.job_dir) / protocol.RELEASE_FILE).touch()


def live_work(tasks) -> list[str]:
    """Whatever is queued or running in the extension: its jobs, titles, Compute Modes and Set Up Backend."""
    return [*(f"job '{j.name}' {j.status}" for j in tasks.JOBS.values() if j.live),
            *(f"title '{t.name}' {t.status}" for t in tasks.TITLES.values() if t.live),
            *(f"Compute Modes '{c.name}'" for c in tasks.COMPUTES.values() if c.live),
            *(["Set Up Backend"] if tasks.SETUP is not None and tasks.SETUP.live else [])]


def reset_preferences() -> None:
    """The extension's preferences back to their defaults (prior, model folders, Ray address…): what
    one test chose must not steer the next, in whatever order they run."""
    import bpy
    prefs = bpy.context.preferences.addons[PACKAGE].preferences
    for prop in prefs.bl_rna.properties:
        if prop.identifier not in ("rna_type", "bl_idname") and not prop.is_readonly:
            prefs.property_unset(prop.identifier)


def forget_caches(extension) -> None:
    """The extension's caches emptied (solved glyph shapes, fitted presets): a cache hit from an
    earlier test gives an equally good answer, not the very one a test computes for itself."""
    extension.operators.live_text.MODE_CACHE.clear()
    extension.operators.drive.FILLED.clear()


def reset(tasks) -> None:
    """Stop every process the extension started and wait for each to exit (a backend checkpoints at
    its next step; held, at once), then empty the queue: no job, title, setup or timer is left."""
    children = [job.process.process for job in tasks.JOBS.values() if job.process is not None]
    if tasks.SETUP is not None:
        children.append(tasks.SETUP.process.process)
    tasks.stop_all()
    # a real child that ignores SIGTERM stalls: it is killed and the test fails, naming it; a test's
    # stand-in for one (test_prompt_title.Scripted) has ended once its test says so
    for child in children:
        if isinstance(child, subprocess.Popen):
            waits.wait(child)
        else:
            child.wait()
