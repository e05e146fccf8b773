"""The user's folder names map onto one namespace without shadowing the standard library."""

import subprocess
import sys
import sysconfig
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(code: str, cwd: Path) -> str:
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, check=True, timeout=120
    ).stdout.strip()


def test_import_platform_from_repo_root_is_stdlib():
    out = _run("import platform; print(platform.__file__); print(platform.system())", REPO)
    path, system = out.splitlines()
    assert Path(path).parent == Path(sysconfig.get_paths()["stdlib"])
    assert system  # the real module's functions work


def test_fcg_namespace_maps_folders(tmp_path):
    out = _run(
        "import fcg, fcg.config, fcg.runs.registry, fcg.dataset_tools, fcg.viewer; "
        "print(fcg.__file__); print(fcg.dataset_tools.__file__); print(fcg.viewer.__file__)",
        tmp_path,
    )
    fcg_init, ds_init, viewer_init = (Path(p) for p in out.splitlines())
    assert fcg_init == REPO / "platform" / "__init__.py"
    assert ds_init == REPO / "dataset_tools" / "__init__.py"
    assert viewer_init == REPO / "viewer" / "__init__.py"


def test_presets_ship_with_the_package():
    from fcg.config import preset_names

    assert {"smoke", "paper-explicit", "paper-constraint"} <= set(preset_names())


def test_cli_version_and_help():
    exe = Path(sys.executable).parent / "fcg"
    version = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60)
    assert version.returncode == 0 and version.stdout.startswith("fcg ")
    helptext = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert helptext.returncode == 0
    for command in ("train", "runs"):
        assert command in helptext.stdout


def test_cli_reference_is_current():
    """docs/cli.md is generated from the live command tree; regenerate it when commands change."""
    from fcg.utils.clidoc import render

    current = (REPO / "docs" / "cli.md").read_text()
    assert current == render(), "docs/cli.md is stale: run `python -m fcg.utils.clidoc > docs/cli.md`"


def test_slim_wheel_keeps_what_is_imported(tmp_path):
    """The GPU carry's wheels lose only what is never imported, RECORD included; a wheel with
    nothing to drop is left byte for byte."""
    import zipfile

    from fcg.utils.slim_wheel import slim

    names = {
        "igl/__init__.py": "from .pyigl_core import *\n",
        "igl/pyigl_core.abi3.so": "x" * 1000,
        "igl/embree/__init__.py": "",
        "lib64/libembree4.a": "y" * 5000,
        "include/Eigen/Core": "z" * 100,
    }
    record = "".join(f"{n},sha256=0,1\n" for n in names) + "libigl-2.6.3.dist-info/RECORD,,\n"
    wheel = tmp_path / "libigl-2.6.3-cp312-abi3-any.whl"
    with zipfile.ZipFile(wheel, "w") as z:
        for n, text in names.items():
            z.writestr(n, text)
        z.writestr("libigl-2.6.3.dist-info/RECORD", record)
    assert slim(wheel) > 0
    with zipfile.ZipFile(wheel) as z:
        kept = set(z.namelist())
        assert kept == {"igl/__init__.py", "igl/pyigl_core.abi3.so", "libigl-2.6.3.dist-info/RECORD"}
        lines = z.read("libigl-2.6.3.dist-info/RECORD").decode().splitlines()
    assert [line.split(",")[0] for line in lines] == [
        "igl/__init__.py",
        "igl/pyigl_core.abi3.so",
        "libigl-2.6.3.dist-info/RECORD",
    ]
    mujoco = tmp_path / "mujoco-3.17.0-cp312-cp312-manylinux.whl"
    with zipfile.ZipFile(mujoco, "w") as z:
        z.writestr("mujoco/__init__.py", "")
        z.writestr("mujoco/experimental/studio.py", "s" * 1000)
    assert slim(mujoco) > 0
    with zipfile.ZipFile(mujoco) as z:
        assert z.namelist() == ["mujoco/__init__.py"]
    # another distribution's folders of the same generic names (include/, share/) are its own
    plain = tmp_path / "plain-1.0-py3-none-any.whl"
    with zipfile.ZipFile(plain, "w") as z:
        z.writestr("plain/__init__.py", "")
        z.writestr("include/plain.h", "")
        z.writestr("share/plain.txt", "")
    before = plain.read_bytes()
    assert slim(plain) == 0 and plain.read_bytes() == before
