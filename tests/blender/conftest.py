"""Blender integration tests: the real bpy module, headless, with the built extension installed.

The session builds the zips (`make extension`), installs the linux-x64 one into a throw-away
Blender user folder and enables it; every test starts from an empty scene and an empty queue.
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


@pytest.fixture(autouse=True)
def empty_queue(request):
    """No work outlives its test: a test with the extension starts with nothing queued or running,
    and must end so (it waits for its jobs or cancels them). Either way every process the extension
    started is stopped and its jobs, titles, Set Up Backend and timer are forgotten, and it starts
    with the preferences' defaults and empty caches, so that no test passes or fails by what an
    earlier one left."""
    if "extension" not in request.fixturenames:
        yield
        return
    extension = request.getfixturevalue("extension")
    tasks = extension.operators.tasks
    harness.reset(tasks)  # what a module's fixture left behind
    harness.reset_preferences()
    harness.forget_caches(extension)
    yield
    left = harness.live_work(tasks)
    harness.reset(tasks)
    assert not left, f"the test left work in the extension's queue: {left}"
