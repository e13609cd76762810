"""``vtgrasp collect``: simulated grasp trials into ``grasps.h5`` (paper §V-A).

Trial ``i`` is fully determined by ``(seed, i)``: its object (a seeded shuffle of the set, cycled),
its yaw and its own seed. Trials run in a process pool (or on Ray) and are written in trial order,
in chunks; ``--resume`` continues after the last committed chunk, so the file is identical to an
uninterrupted run with the same seed.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from stages.errors import InputError, VtgraspError
from stages.runtime.parallel import EXECUTORS

log = logging.getLogger(__name__)


RUN_ONLY_SETTINGS = ("resume", "workers", "executor", "ray_address")
"""How a run was carried out, not what it collects: not stored in the file's ``config``, so an
interrupted-and-resumed file equals an uninterrupted one."""


@dataclass(frozen=True)
class CollectConfig:
    """What to collect."""

    objects: str
    """Object set (``train``, ``ycb-like``) or a folder of meshes."""
    grasps: int
    """Executed grasps to collect (trials without a usable preshape do not count)."""
    out: Path
    """The ``grasps.h5`` to write."""
    seed: int = 0
    """Seeds the trials: the order of the objects, and each trial's yaw and own seed."""
    workers: int = 2
    """Worker processes (0 = run in this process)."""
    executor: str = "local"
    """``local`` (process pool) or ``ray``."""
    ray_address: str | None = None
    """Ray cluster to join (``None``: start a local one)."""
    resume: bool = False
    """Continue the file ``out`` after its last written chunk (its recorded settings must
    match); False: ``out`` must not hold trials yet."""
    chunk: int = 8
    """Trials per written chunk."""
    physics: Path | None = None
    """Physics config file (TOML / YAML); None: the defaults. Recorded in the file."""
    back_offs: tuple[float, ...] = (0.0,)
    """m; each heuristic preshape is also tried this much further back along its approach
    (:attr:`stages.collection.trial.TrialConfig.back_offs`); recorded in the file when it is
    not the default (0.0,), so files collected before it resume."""


@dataclass(frozen=True)
class TrialSpec:
    index: int
    object_set: str
    object_name: str
    yaw: float
    seed: int
    physics: str | None = None
    """Physics config file of the world (None: defaults)."""
    back_offs: tuple[float, ...] = (0.0,)
    """m, the trial's preshape back-offs."""


def trial_specs(
    object_set: str,
    names: list[str],
    seed: int,
    start: int,
    count: int,
    physics: str | None = None,
    back_offs: tuple[float, ...] = (0.0,),
):
    """Specs of trials ``start .. start + count - 1`` (deterministic in ``seed``)."""
    order = np.random.default_rng([seed, 0]).permutation(len(names))
    specs = []
    for i in range(start, start + count):
        rng = np.random.default_rng([seed, i, 1])
        name = names[int(order[i % len(names)])]
        specs.append(
            TrialSpec(
                i,
                object_set,
                name,
                float(rng.uniform(-math.pi, math.pi)),
                int(rng.integers(1 << 31)),
                physics,
                tuple(back_offs),
            )
        )
    return specs


def run_spec(spec: TrialSpec) -> dict:
    """Run one trial (importable by pool workers and Ray)."""
    import torch

    from stages.collection.trial import TrialConfig, run_trial
    from stages.sim.config import load_sim_config

    # one thread per worker: the small batched linear algebra here is 10-70x slower when torch
    # threads compete with the other workers (measured: IK of 24 poses 0.65 s vs 48 s)
    torch.set_num_threads(1)
    try:
        sim = load_sim_config(None if spec.physics is None else Path(spec.physics))
        trial = TrialConfig(back_offs=tuple(spec.back_offs))
        record = run_trial(spec.object_set, spec.object_name, spec.yaw, spec.seed, trial, sim=sim)
    except VtgraspError as err:  # e.g. a broken mesh in the set: counted, collection goes on
        record = {
            "status": "error",
            "object_name": spec.object_name,
            "message": str(err),
            "label": 0,
        }
    record["trial_index"] = spec.index
    return record


def _file_settings(config: CollectConfig, set_size: int | None = None) -> dict[str, str]:
    """What the file records of the collection (and a resume must match): every setting but
    the run-only ones, ``back_offs`` only when it is not the default, and the object set's
    size (``set_size``, when given: the trial schedule draws from the whole set, so a set that
    grew would change the objects of a resumed file's later trials)."""
    settings = {k: str(v) for k, v in asdict(config).items() if k not in RUN_ONLY_SETTINGS}
    if tuple(config.back_offs) == (0.0,):
        del settings["back_offs"]
    if set_size is not None:
        settings["set_size"] = str(set_size)
    return settings


def _execution_record(config: CollectConfig) -> dict:
    """How the trials execute their plans: the episode settings and the physics."""
    from stages.collection.trial import TrialConfig
    from stages.io.manifest import jsonable
    from stages.sim.config import load_sim_config

    return {
        "episode": jsonable(TrialConfig().episode),
        "physics": load_sim_config(config.physics).record(),
    }


def _canonical_execution(record: dict) -> dict:
    """A file's recorded execution ``record`` as :func:`_execution_record` writes it now: its
    episode settings read back through :class:`EpisodeConfig` (a field removed since is dropped
    when it holds its old default, :func:`stages.config.config_from_record`), so that a file
    collected before a removal that changed no behaviour still resumes. A record that does not
    read back is returned as it is (and then differs)."""
    from stages.collection.trial import TrialConfig
    from stages.config import config_from_record
    from stages.io.manifest import jsonable

    episode = record.get("episode")
    if not isinstance(episode, dict):
        return record
    try:
        read = config_from_record(type(TrialConfig().episode), episode, where="episode")
    except InputError:
        return record
    return {**record, "episode": jsonable(read)}


def _validate(config: CollectConfig) -> tuple[float, ...]:
    """InputError (one line) for a bad count, back-off or executor; the back-offs."""

    if config.grasps < 1:
        raise InputError(f"--grasps must be at least 1, got {config.grasps}")
    backs = tuple(config.back_offs)
    if not backs or not all(math.isfinite(b) and 0.0 <= b <= 0.2 for b in backs):
        raise InputError(f"--back-offs must be metres in [0, 0.2], got {config.back_offs}")
    if config.executor not in EXECUTORS:  # before the writer creates the file
        raise InputError(
            f"--executor must be one of {', '.join(EXECUTORS)}, not {config.executor!r}"
        )
    return backs


def _chunk_records(config: CollectConfig, records, grasps: int) -> list[dict]:
    """A chunk's trial records up to the requested number of grasps (``grasps``: in the file
    before it); a failed trial is logged."""
    kept = []
    for record in records:  # stop exactly at the requested number of grasps
        if grasps >= config.grasps:
            break
        kept.append(record)
        grasps += "q_contact" in record
        if record["status"] == "error":
            log.warning("trial skipped: %s", record["message"])
    return kept


def _collect_chunks(config, names, backs, writer, executor, progress) -> None:
    """Run chunks of trials and append them until the file holds ``config.grasps``."""
    if progress is not None:
        progress(writer.n_grasps, writer.n_successes(), writer.trials_done)
    while writer.n_grasps < config.grasps:
        specs = trial_specs(
            config.objects,
            names,
            config.seed,
            writer.trials_done,
            config.chunk,
            None if config.physics is None else str(config.physics),
            backs,
        )
        writer.append(_chunk_records(config, executor.map(specs), writer.n_grasps))
        if progress is not None:
            progress(writer.n_grasps, writer.n_successes(), writer.trials_done)


def run(config: CollectConfig, progress: Callable[[int, int, int], None] | None = None) -> Path:
    """Collect until ``config.grasps`` grasps are in ``config.out``.

    ``progress(n_grasps, n_successes, trials_done)`` is called once before the first chunk
    (the state of a resumed file) and after every chunk.
    """
    from stages.io.grasp_dataset import GraspWriter
    from stages.io.manifest import write_manifest
    from stages.objects.checks import check_physics
    from stages.objects.registry import load_object_set
    from stages.runtime.parallel import TaskRunner
    from stages.sim.config import load_sim_config

    backs = _validate(config)
    names = list(load_object_set(config.objects))
    check_physics(load_sim_config(config.physics), config.objects, config.physics)
    execution = _execution_record(config)
    if execution["physics"].get("engine", "pybullet") != "pybullet":
        raise InputError(
            f"{config.physics}: collection runs on PyBullet (its camera sees the scene); "
            'engine = "mujoco" is for execute and evaluate'
        )
    # locks the file (a live writer is refused, a killed one's lock taken over), refuses a
    # damaged or foreign file or other execution settings before changing anything, and drops
    # the rows of an interrupted chunk
    writer = GraspWriter(
        config.out,
        config.objects,
        config.seed,
        _file_settings(config, len(names)),
        config.resume,
        execution=execution,
        canonical=_canonical_execution,
    )
    try:  # workers = 0 runs the trials in this process (no pool to start)
        executor = TaskRunner(
            run_spec,
            config.workers,
            config.executor,
            config.ray_address,
        )
    except BaseException:
        writer.close()  # and its lock
        raise
    try:
        _collect_chunks(config, names, backs, writer, executor, progress)
    finally:
        executor.close()
        writer.close()
    write_manifest(config.out, "collect", config, seed=config.seed, physics=execution["physics"])
    return Path(config.out)
