"""stages.robot.pk_import and stages.quiet.defer_pyplot: pytorch_kinematics without its MJCF, SDF
and IK parts, and pyplot left to its first use, with every name meaning what it would have.

Each case runs in a fresh interpreter (the test process may have imported either already)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _python(code: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.strip()


def test_kinematics_import_loads_neither_mujoco_nor_pyplot_and_names_match_the_package():
    out = _python(
        """
        import sys
        import stages.robot.kinematics
        import stages.robot.arm_ik
        loaded = [m for m in ("mujoco", "matplotlib", "matplotlib.pyplot",
                              "pytorch_kinematics.ik", "pytorch_kinematics.mjcf")
                  if m in sys.modules]
        pk = sys.modules["pytorch_kinematics"]
        ours = {n: getattr(pk, n) for n in ("PseudoInverseIK", "SerialChain", "Transform3d",
                                            "build_chain_from_urdf", "build_chain_from_sdf")}
        names = {n for n in vars(pk) if not n.startswith("_")}
        print(loaded)
        print(type(sys.modules["matplotlib.pyplot"]).__name__)
        import pytorch_kinematics.ik as ik
        print(all(ours[n] is getattr(ik if n == "PseudoInverseIK" else pk, n) for n in ours))
        print(sorted(names))
        """
    )
    loaded, pyplot, same, names = out.splitlines()
    assert loaded == "[]"
    assert pyplot == "_OnFirstUse"  # binding PseudoInverseIK imported ik, not pyplot
    assert same == "True"
    reference = _python(
        """
        import pytorch_kinematics as pk
        print(sorted(n for n in vars(pk) if not n.startswith("_")))
        """
    )
    assert names == reference  # once every part is bound: the package's own namespace


def test_deferred_pyplot_is_the_real_module_on_first_use():
    out = _python(
        """
        import inspect, sys
        from stages.quiet import defer_pyplot
        defer_pyplot()
        import matplotlib.pyplot as plt
        import toppra, toppra.algorithm
        inspect.getmodule(inspect)  # scans sys.modules (asks every module for __file__)
        print(type(sys.modules["matplotlib.pyplot"]).__name__)
        import matplotlib
        matplotlib.use("Agg")
        figure = plt.figure()
        import matplotlib.pyplot as again
        print(type(again).__name__, again is sys.modules["matplotlib.pyplot"],
              matplotlib.pyplot is again, type(figure).__name__, matplotlib.get_backend().lower())
        """
    )
    assert out.splitlines() == ["_OnFirstUse", "module True True Figure agg"]
