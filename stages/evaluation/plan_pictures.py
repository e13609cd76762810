"""Pictures of plans (``docs/plans.png``): per run folder, the planned preshape and the planned
contact configuration on the object, with the contact points p_i of Eq. 5 as red dots.

``python -m stages.evaluation.plan_pictures OUT.png RUN [RUN ...]`` rebuilds each run's
scene (the object settled as ``vtgrasp scene`` settled it), places the robot at
``preshape.json``'s arm and hand joints, renders, then sets the hand to ``contact.json``'s
``q_target`` and renders again.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from stages.io.atomic import atomic_path
from stages.io.run_files import read_contact, read_preshape, read_scene


def _render(world, aim: np.ndarray) -> np.ndarray:
    from stages.sim.camera import CameraConfig, look_at, render

    T = look_at(aim + np.array([0.22, 0.3, 0.16]), aim)
    config = CameraConfig(width=360, height=270, T_world_camera=tuple(map(tuple, T)), noise=False)
    return render(world.client, config).rgb


def plan_row(run: Path) -> np.ndarray:
    """(270, 720, 3) uint8: preshape (left) and contact plan (right) of one run folder."""
    import pybullet as p

    from stages.episode.scene import rebuild_scene
    from stages.sim.world import World

    scene, pre, con = read_scene(run), read_preshape(run), read_contact(run)
    T_true = np.asarray(scene["truth"]["T_world_object"])
    with World(robot="full", seed=int(scene["seed"])) as world:  # as vtgrasp scene built it
        rebuild_scene(world, scene, where=str(run / "scene.json"))
        aim = T_true[:3, 3] + np.array([0.0, 0.0, 0.04])
        world.reset_joints(np.asarray(pre["q_hand"]), np.asarray(pre["q_arm"]))
        left = _render(world, aim)
        if "q_target" in con:
            world.reset_joints(np.asarray(con["q_target"]), np.asarray(pre["q_arm"]))
            shape = p.createVisualShape(
                p.GEOM_SPHERE, radius=0.004, rgbaColor=[1, 0, 0, 1], physicsClientId=world.client
            )
            for point in con["contact_points"]:
                p.createMultiBody(0, -1, shape, list(point), physicsClientId=world.client)
        right = _render(world, aim)
    row = Image.fromarray(np.concatenate([left, right], axis=1))
    draw = ImageDraw.Draw(row)
    name = scene["object"]["display_name"]
    draw.text((6, 4), f"{name}: preshape ({pre['status']}, {pre.get('method')})", fill=(0, 0, 0))
    worst = max(abs(v) for v in con.get("sdf_at_fingertips", [float("nan")])) * 1e3
    draw.text(
        (366, 4),
        f"contact plan on {con.get('sdf')} ({con['status']}, worst tip |SDF^| {worst:.1f} mm)",
        fill=(0, 0, 0),
    )
    return np.asarray(row)


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(
            "usage: python -m stages.evaluation.plan_pictures OUT.png RUN [RUN ...]",
            file=sys.stderr,
        )
        return 2
    picture = np.concatenate([plan_row(Path(run)) for run in argv[1:]], axis=0)
    with atomic_path(argv[0]) as tmp:
        Image.fromarray(picture).save(tmp, format="PNG")
    print(f"wrote {argv[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
