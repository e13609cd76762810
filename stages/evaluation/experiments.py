"""The paper's experiments (§V-C, §V-D) as lists of scenes: which objects, yaws and methods,
the seed of each scene, and the folder layout of an evaluation.

    OUT/runs/<object>/yaw<deg>/shared/     scene files; ours' preshape.json and contact.json
    OUT/runs/<object>/yaw<deg>/<method>/   copies of what it shares + its own stage files
"""

from __future__ import annotations

import logging
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stages.io.run_files import REGRASP_FILE

log = logging.getLogger(__name__)

EXPERIMENTS = ("grasping", "contact")
DEFAULT_METHODS = {"grasping": ("ours", "b1", "b2", "b3", "b4"), "contact": ("ours", "b1", "b5")}
DEFAULT_POSES = {"grasping": 3, "contact": 5}
CONTACT_OBJECTS = ("pringles", "domino", "soft_scrub", "mustard", "wooden_block")
"""Paper §V-C's making-contact objects (ycb-like slugs)."""
SHARED = "shared"
ERROR_FILE = "error.json"
TIMING_FILE = "evaluate_timing.json"
LOW_PROFILE_HEIGHT = 0.10
"""m; objects of a mesh folder (no category) lower than this are low profile (paper §V-D)."""


@dataclass(frozen=True)
class SceneTask:
    """One scene and the methods to run on it (picklable: sent to workers).

    ``preshape``, ``contact`` and ``execute`` are the evaluation's stage configs
    (:class:`~stages.evaluate.EvaluateConfig`), resolved: models and physics set, the paper-
    faithful preset applied. Each method's stage gets its template with only the run folder, the
    method's own choices (method, SDF^ source, controller) and the scene's seed replaced, so
    every option of a stage reaches it without being named here.
    """

    experiment: str
    object_set: str
    object_name: str
    display_name: str
    category: str | None
    yaw_deg: float
    seed: int
    scene_seed: int
    methods: tuple[str, ...]
    folder: str
    """OUT/runs/<object>/yaw<deg>, absolute."""
    out: str
    models: str
    contact_sdf: str
    # the stages' configs (stages.plan_preshape.PlanPreshapeConfig,
    # stages.plan_contact.PlanContactConfig, stages.execute.ExecuteConfig): a part package does
    # not import the stage modules above it, not even for their types
    preshape: Any
    contact: Any
    execute: Any
    physics: str | None = None

    @property
    def regrasp(self) -> int:
        """Replanned attempts after an h_c rejection (the execute config's)."""
        return self.execute.regrasp

    @property
    def hc_threshold(self) -> float:
        """The h_c gate's threshold (the execute config's episode's)."""
        return self.execute.episode.hc_threshold

    def method_dir(self, method: str) -> Path:
        return Path(self.folder) / method

    def done(self) -> bool:
        """Every method's episode is finished (:func:`episode_done`)."""
        return all(episode_done(self.method_dir(m), self.regrasp) for m in self.methods)


def episode_done(run: Path, regrasp: int = 0) -> bool:
    """The method folder ``run`` holds a valid ``outcome.json`` (:mod:`stages.io.records`; an
    invalid or truncated one is run again, with one warning line) and, when the first attempt
    was rejected and ``regrasp`` attempts may follow, the ``regrasp.json`` written after
    them."""
    from stages.errors import InputError
    from stages.io.run_files import read_outcome

    if not (Path(run) / "outcome.json").is_file():
        return False
    try:
        status = read_outcome(run)["status"]
    except InputError as err:
        log.warning("%s: running the episode again", err)
        return False
    return not regrasp or (Path(run) / REGRASP_FILE).is_file() or status != "rejected"


def yaws(poses: int) -> list[float]:
    """``poses`` yaw angles, degrees, evenly spaced in [0, 360)."""
    return [360.0 * k / poses for k in range(poses)]


def yaw_label(yaw_deg: float) -> str:
    """Folder name of a yaw: ``yaw000``, ``yaw120``, ``yaw51.43``."""
    if abs(yaw_deg - round(yaw_deg)) < 1e-9:
        return f"yaw{round(yaw_deg):03d}"
    return f"yaw{yaw_deg:06.2f}"


def scene_seed(seed: int, name: str, yaw_deg: float) -> int:
    """Seed of scene ``(name, yaw)``: independent of the other scenes evaluated."""
    rng = np.random.default_rng([seed, zlib.crc32(name.encode()), round(yaw_deg * 1000) % 360000])
    return int(rng.integers(1 << 31))


def category_of(model) -> str | None:
    """``tall`` / ``low_profile``: the object's own category, else by height (< 10 cm low)."""
    if getattr(model, "category", None):
        return model.category
    try:
        return "low_profile" if float(model.height) < LOW_PROFILE_HEIGHT else "tall"
    except (AttributeError, TypeError, ValueError):
        return None
