"""The package: Blender's own tool validates and builds it, and bpy installs and enables it."""
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.blender import harness

PLATFORMS = ("linux-x64", "windows-x64", "macos-arm64", "macos-x64")
BUNDLED = {"scipy", "shapely", "triangle", "fonttools", "threadpoolctl"}


def blender_ext(*args):
    import bpy
    tool = Path(bpy.utils.system_resource('SCRIPTS')) / "addons_core/bl_pkg/cli/blender_ext.py"
    return subprocess.run([sys.executable, str(tool), *args], capture_output=True, text=True)


def wheel_names(names):
    return {Path(n).name for n in names if n.endswith(".whl")}


def test_manifest_lists_exactly_the_fetched_wheels(extension):
    listed = wheel_names(harness.MANIFEST["wheels"])
    fetched = wheel_names(p.name for p in (harness.REPO / "wheels").iterdir())
    assert listed == fetched, ("blender_manifest.toml and `make wheels/.fetched` disagree: "
                               f"listed only {sorted(listed - fetched)}, fetched only {sorted(fetched - listed)}")
    assert {n.split("-")[0] for n in listed} == BUNDLED
    assert not any(n.startswith("numpy") for n in listed)  # Blender's own


@pytest.mark.parametrize("platform", PLATFORMS)
def test_every_platform_zip_validates_and_carries_its_wheels(extension, platform):
    path = harness.zip_path(platform)
    result = blender_ext("validate", str(path))
    assert result.returncode == 0, result.stdout + result.stderr
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    assert "__init__.py" in names and "blender_manifest.toml" in names
    assert not any(n.startswith(("tests/", "wheels/.", ".venv/", "build/")) for n in names)
    wheels = wheel_names(names)
    packages = {(w.split("-")[0], w.split("-")[2]) for w in wheels}
    pythons = ("cp311",) if platform == "macos-x64" else ("cp311", "cp313")  # Intel Macs end at Blender 4.5
    for package in BUNDLED - {"fonttools", "threadpoolctl"}:
        for python in pythons:
            assert (package, python) in packages, f"{platform}: no {package} wheel for {python}"
    arch = {"linux-x64": "x86_64", "windows-x64": "amd64", "macos-arm64": "arm64", "macos-x64": "x86_64"}[platform]
    assert all(w.endswith("none-any.whl") or arch in w for w in wheels)


def test_installed_enabled_and_its_wheels_in_blenders_site_packages(extension):
    import bpy
    assert harness.PACKAGE in bpy.context.preferences.addons
    assert extension.__package__ == harness.PACKAGE
    site = Path(bpy.utils.user_resource('EXTENSIONS')) / ".local/lib/python3.11/site-packages"
    installed = {p.name.split("-")[0].lower() for p in site.glob("*.dist-info")}
    assert BUNDLED <= installed, f"not installed from the extension's wheels: {sorted(BUNDLED - installed)}"
    assert hasattr(bpy.ops.mkt, "compute_modes") and hasattr(bpy.types.Object, "modal_letter")


def test_disable_and_enable_again(extension):
    import addon_utils
    import bpy
    addon_utils.disable(harness.PACKAGE)
    assert not hasattr(bpy.types.Object, "modal_letter")
    assert "MKT_PT_letter" not in dir(bpy.types)
    addon_utils.enable(harness.PACKAGE, default_set=True)
    assert hasattr(bpy.types.Object, "modal_letter") and "MKT_PT_letter" in dir(bpy.types)
