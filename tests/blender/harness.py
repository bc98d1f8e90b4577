"""Blender as a Python module with this extension installed the way a designer installs it.

`make extension` builds the zips with Blender's own tool; `start()` points Blender's user
resources at a fresh folder (nothing in ~/.config is read or written), installs the linux-x64 zip
with `extensions.package_install_files` and enables it. Shared by the tests, `make demo` and the
benchmarks. Blender reads BLENDER_USER_RESOURCES once, when bpy is first imported.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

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


# generous: make test's other lane shares the 2 cores, and a backend's start (torch) slows most
RUN_TIMEOUT = 400.0


def run_until(tasks, done, timeout=RUN_TIMEOUT) -> list[float]:
    """Tick the extension's timer as Blender would (bpy as a module has no event loop) until
    `done()`; how long each tick held the interface (ms)."""
    deadline, ticks = time.monotonic() + timeout, []
    while not done():
        if time.monotonic() > deadline:
            raise TimeoutError("the job did not end in time")
        start = time.perf_counter()
        tasks.tick()
        ticks.append(1e3 * (time.perf_counter() - start))
        time.sleep(tasks.TICK)
    return ticks
