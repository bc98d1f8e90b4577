import pytest

from sds_backend.priors import write_tiny_pipeline


@pytest.fixture(scope="session")
def tiny_pipeline(tmp_path_factory):
    """A tiny random text-to-video pipeline on disk, read back through the real loading code; written
    once per session for the backend's tests and the Blender extension's."""
    return write_tiny_pipeline(tmp_path_factory.mktemp("tiny-t2v"))
