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
