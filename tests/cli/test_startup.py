"""``vtgrasp --help`` and each command's ``--help`` import none of the heavy libraries."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("torch", "trimesh", "scipy", "pybullet", "open3d", "h5py", "sklearn", "igl", "toppra")
COMMANDS = [
    [],
    ["scene"],
    ["collect"],
    ["train-autoencoder"],
    ["train-classifiers"],
    ["train-sdf"],
    ["eval-sdf"],
    ["plan-preshape"],
    ["plan-contact"],
    ["execute"],
    ["evaluate"],
    ["demo"],
    ["show"],
    ["robot", "show"],
]


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c) or "vtgrasp")
def test_help_imports_nothing_heavy(command):
    probe = (
        "import sys\n"
        "from vtgrasp_cli.app import main\n"
        f"code = main({command + ['--help']!r})\n"
        f"heavy = [m for m in {HEAVY!r} if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
        "sys.exit(code)\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "Usage:" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "HEAVY []"
