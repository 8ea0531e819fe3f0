"""The command line as a user sees it: one clear line and a non-zero exit on bad input."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

MASLAM = [sys.executable, "-m", "maslam.eval.cli"]


def run(*args, env=None):
    return subprocess.run([*MASLAM, *args], capture_output=True, text=True, env=env)


def test_version():
    r = run("--version")
    assert r.returncode == 0 and r.stdout.startswith("maslam ")


def test_config_dump_is_valid_yaml():
    import yaml

    r = run("config", "dump")
    assert r.returncode == 0
    assert yaml.safe_load(r.stdout)["structure"]["roi_size"] == 4


@pytest.mark.parametrize(
    "content,needle",
    [("sim: [1, 2\n", "invalid YAML"), ("sim:\n  nope: 1\n", "sim.nope")],
)
def test_bad_config_is_one_line(tmp_path, content, needle):
    p = tmp_path / "c.yaml"
    p.write_text(content)
    r = run("config", "dump", "--config", str(p))
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and str(p) in lines[0]
    assert "Traceback" not in r.stderr


def test_missing_map_file(tmp_path):
    r = run("map", "info", str(tmp_path / "missing.yaml"))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "missing.yaml" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_yaml_pointing_elsewhere(tmp_path):
    (tmp_path / "m.yaml").write_text("image: other.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    r = run("map", "info", str(tmp_path / "m.yaml"))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "'image'" in r.stderr and "m.yaml" in r.stderr


def test_map_render_writes_outputs(tmp_path, box_grid):
    src = box_grid.save(tmp_path / "in" / "box.yaml")
    out = tmp_path / "out"
    r = run("map", "render", str(src), "--out", str(out))
    assert r.returncode == 0, r.stderr
    for f in ("map.png", "map.pgm", "map.yaml", "summary.json", "config.yaml"):
        assert (out / f).is_file()
    s = json.loads((out / "summary.json").read_text())
    assert s["width_cells"] == 60 and s["height_cells"] == 40
    assert s["free_m2"] == pytest.approx(58 * 38 * 0.01)


def test_output_folder_is_a_file(tmp_path, box_grid):
    src = box_grid.save(tmp_path / "box.yaml")
    f = tmp_path / "afile"
    f.write_text("x")
    r = run("map", "render", str(src), "--out", str(f))
    assert r.returncode != 0 and "is an existing file" in r.stderr


def test_demo_prints_output_folder(tmp_path):
    out = tmp_path / "demo"
    r = run("demo", "--maps-only", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert str(out.resolve()) in r.stdout
    assert (out / "map.png").is_file() and (out / "summary.json").is_file()
    assert Path(out / "config.yaml").is_file()
