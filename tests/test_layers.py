"""Layer rules: the lower modules never pull the heavy learning/simulation stacks."""

import subprocess
import sys

import pytest

FORBIDDEN = ("torch", "pybullet", "stable_baselines3", "sb3_contrib")


@pytest.mark.parametrize(
    "module,extra",
    [
        ("maslam.slam", ()),
        ("maslam.structure", ("gtsam", "ompl")),
        ("maslam.planning", ()),
    ],
)
def test_lower_layers_do_not_import_heavy_stacks(module, extra):
    banned = FORBIDDEN + tuple(extra)
    code = (
        f"import sys, {module}\n"
        f"bad = [m for m in {banned!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{module} imported {out.stdout.strip()}"


def test_check_can_fail():
    """The probe above really sees imports: importing torch is detected."""
    code = "import sys, torch\nprint('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


LAYER = {"slam": 0, "structure": 1, "planning": 1, "sim": 1, "decision": 2, "eval": 3}


def test_imports_point_down_only():
    """Static check over the source: no module imports a layer above (or beside) its own."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    bad = []
    for pkg, level in LAYER.items():
        for f in (root / pkg).glob("*.py"):
            for node in ast.walk(ast.parse(f.read_text())):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module:
                    names = [node.module]
                for n in names:
                    parts = n.split(".")
                    if parts[0] == "maslam" and len(parts) > 1 and parts[1] in LAYER:
                        other = parts[1]
                        if other != pkg and LAYER[other] >= level:
                            bad.append(f"{pkg}/{f.name} imports {n}")
    assert bad == []
