"""The built wheel installs only the ``maslam`` namespace and imports in a fresh venv."""

import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(ROOT),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(out),
        ],
        check=True,
        capture_output=True,
    )
    (whl,) = out.glob("ma_slam-*.whl")
    return whl


def test_wheel_holds_only_the_namespace(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"maslam", next(t for t in tops if t.endswith(".dist-info"))}
    for sub in ("slam", "structure", "planning", "sim", "decision", "eval"):
        assert f"maslam/{sub}/__init__.py" in names
    assert not any(n.startswith("maslam/__init__") for n in names)  # PEP 420 namespace
    for world in ("env1", "env2", "env3", "env4"):  # shipped data files
        assert f"maslam/sim/worlds/{world}.yaml" in names
    assert "maslam/sim/ugv.urdf" in names


def test_wheel_imports_in_fresh_venv(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    # Dependencies come from the running environment via a .pth; the wheel itself
    # is installed without them, so only its own layout is under test.
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True)
    code = (
        "import maslam.slam, maslam.structure, maslam.planning, maslam.sim, "
        "maslam.decision, maslam.eval, sys; print(maslam.slam.__file__); "
        "from maslam.sim.worlds import load_world; assert load_world('env1').explorable_area_m2 > 0"
    )
    r = subprocess.run([str(py), "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert str(env_dir) in r.stdout  # the installed copy, not the source tree
    r = subprocess.run(
        [str(env_dir / "bin" / "maslam"), "--version"], capture_output=True, text=True, cwd=tmp_path
    )
    assert r.returncode == 0 and r.stdout.startswith("maslam 0.")
