"""Blender integration tests: the real bpy module, headless, with the built extension installed.

The session builds the zips (`make extension`), installs the linux-x64 one into a throw-away
Blender user folder and enables it; every test starts from an empty scene.
"""
import pytest

from tests.blender import harness


@pytest.fixture(scope="session")
def extension(tmp_path_factory):
    harness.build_extension()
    return harness.start(str(tmp_path_factory.mktemp("blender-user")))


@pytest.fixture
def bpy(extension):
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy
