"""What every trainer shares: the learning-rate schedule, resumable epochs, curves and metrics.

A :class:`TrainingRun` owns one output checkpoint. Each finished epoch is saved atomically
(models, optimisers, history), so an interrupted trainer started again with the same config and
inputs continues after the last saved epoch and ends with the same weights as an uninterrupted
run: all randomness of epoch ``e`` comes from generators seeded by ``(seed, e)``
(:meth:`TrainingRun.epoch_rng`), never from state carried across epochs.

A different config or input file than the checkpoint records is refused (one line) unless the
run is restarted. Finishing writes, next to ``<name>.pt``: ``<name>.metrics.json`` (final
validation metrics and the per-epoch history), ``<name>.curves.png`` (training curves) and the
manifest sidecar.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stages.errors import InputError
from stages.io.atomic import atomic_path, write_text
from stages.io.checkpoint import load_checkpoint, save_checkpoint
from stages.io.manifest import jsonable, sha256_file, write_manifest


@dataclass(frozen=True)
class Schedule:
    """Step learning-rate schedule (Lu et al.'s code: 1e-3, x0.1 at epochs 30 and 60, 90 epochs).

    Attributes:
        epochs: epochs in total.
        lr: learning rate of the first epochs.
        lr_drops: epochs (0-based) at which the rate is multiplied by ``lr_factor``.
        lr_factor: the multiplier.
    """

    epochs: int = 90
    lr: float = 1e-3
    lr_drops: tuple[int, ...] = (30, 60)
    lr_factor: float = 0.1

    def lr_at(self, epoch: int) -> float:
        """Learning rate of 0-based ``epoch``."""
        return self.lr * self.lr_factor ** sum(epoch >= d for d in self.lr_drops)

    @classmethod
    def scaled(cls, epochs: int, lr: float = 1e-3) -> Schedule:
        """Lu's schedule stretched to ``epochs`` (drops at 1/3 and 2/3 of the run)."""
        if epochs < 1:
            raise InputError(f"--epochs must be at least 1, got {epochs}")
        # at least one epoch at the configured rate (round(1 / 3) would drop it at once)
        first, second = max(1, round(epochs / 3)), max(1, round(2 * epochs / 3))
        return cls(epochs=epochs, lr=lr, lr_drops=(first, second))


def set_lr(optimiser: torch.optim.Optimizer, lr: float) -> None:
    for group in optimiser.param_groups:
        group["lr"] = lr


class TrainingRun:
    """One resumable training run writing the checkpoint ``out``.

    Args:
        out: the checkpoint path (``.pt``).
        kind: checkpoint kind (``autoencoder``, ``classifiers``, ``pointsdf``).
        config: the trainer's resolved config (JSON-able; compared on resume).
        inputs: role -> input file; their sha256 are recorded and compared on resume.
        seed: training seed.
        restart: ignore (overwrite) an existing checkpoint instead of resuming it.
    """

    def __init__(
        self,
        out: str | Path,
        kind: str,
        config: dict[str, Any],
        inputs: dict[str, str | Path],
        seed: int,
        restart: bool = False,
    ):
        self.out = Path(out)
        self.kind = kind
        self.config = jsonable(config)
        self.inputs = {
            role: {"path": str(p), "sha256": sha256_file(p)} for role, p in inputs.items()
        }
        self.input_paths = {role: Path(p) for role, p in inputs.items()}
        self.seed = int(seed)
        self.history: list[dict[str, float]] = []
        self.start_epoch = 0
        self.complete = False
        self._resumed: dict[str, Any] | None = None
        if self.out.exists() and not restart:
            record = load_checkpoint(self.out, kind)
            self._check_same(record)
            self._resumed = record
            self.history = list(record["history"])
            self.start_epoch = int(record["epoch"])
            self.complete = bool(record["complete"])

    def _check_same(self, record: dict[str, Any]) -> None:
        for role, info in self.inputs.items():
            old = record["inputs"].get(role, {}).get("sha256")
            if old != info["sha256"]:
                raise InputError(
                    f"{self.out} was trained on another {role} ({str(old)[:12]}, now "
                    f"{info['sha256'][:12]}); pass --restart (make checkpoints: RESTART=1) "
                    "to train from scratch"
                )
        if record["config"] != self.config or int(record["seed"]) != self.seed:
            changed = sorted(
                k
                for k in set(record["config"]) | set(self.config)
                if record["config"].get(k) != self.config.get(k)
            ) or ["seed"]
            raise InputError(
                f"{self.out} was trained with other settings ({', '.join(changed)}); "
                "pass --restart (make checkpoints: RESTART=1) to train from scratch"
            )

    def restore(
        self, models: dict[str, torch.nn.Module], optimisers: dict[str, torch.optim.Optimizer]
    ) -> None:
        """Load the resumed checkpoint's weights (and optimiser states while incomplete)."""
        if self._resumed is None:
            return
        for name, model in models.items():
            model.load_state_dict(self._resumed["models"][name])
        for name, optimiser in optimisers.items():
            state = self._resumed.get("optimisers", {}).get(name)
            if state is not None:
                optimiser.load_state_dict(state)

    def epoch_rng(self, epoch: int) -> np.random.Generator:
        """The generator for epoch ``epoch`` (also seeds torch's global RNG the same way)."""
        torch.manual_seed(self.seed * 100_003 + epoch)
        return np.random.default_rng([self.seed, epoch])

    def _payload(self, models, model_config, optimisers, split, metrics, complete) -> dict:
        return {
            "kind": self.kind,
            "config": self.config,
            "inputs": self.inputs,
            "seed": self.seed,
            "epoch": len(self.history),
            "complete": complete,
            "models": {name: m.state_dict() for name, m in models.items()},
            "model_config": jsonable(model_config),
            "optimisers": {} if complete else {n: o.state_dict() for n, o in optimisers.items()},
            "history": self.history,
            "metrics": jsonable(metrics),
            "split": jsonable(split),
        }

    def end_epoch(
        self,
        row: dict[str, float],
        models: dict[str, torch.nn.Module],
        model_config: dict[str, Any],
        optimisers: dict[str, torch.optim.Optimizer],
        split: dict[str, Any],
    ) -> None:
        """Record one epoch's metrics and save the checkpoint (incomplete) atomically."""
        self.history.append({k: float(v) for k, v in row.items()})
        save_checkpoint(
            self.out, self._payload(models, model_config, optimisers, split, {}, complete=False)
        )

    def finish(
        self,
        metrics: dict[str, Any],
        models: dict[str, torch.nn.Module],
        model_config: dict[str, Any],
        split: dict[str, Any],
        curves: dict[str, list[str]],
    ) -> Path:
        """Write the complete checkpoint, ``metrics.json``, ``curves.png`` and the manifest.

        Args:
            metrics: final validation metrics (JSON-able).
            curves: panel title -> history keys plotted in it.
        """
        save_checkpoint(self.out, self._payload(models, model_config, {}, split, metrics, True))
        self.complete = True
        record = {
            "kind": self.kind,
            "checkpoint": self.out.name,
            "seed": self.seed,
            "inputs": self.inputs,
            "split": jsonable(split),
            "metrics": jsonable(metrics),
            "history": self.history,
        }
        write_text(self.metrics_path, json.dumps(record, indent=2) + "\n")
        plot_curves(self.history, curves, self.curves_path, title=self.out.name)
        write_manifest(self.out, f"train-{self.kind}", self.config, self.input_paths, self.seed)
        return self.out

    @property
    def metrics_path(self) -> Path:
        return self.out.with_name(self.out.stem + ".metrics.json")

    @property
    def curves_path(self) -> Path:
        return self.out.with_name(self.out.stem + ".curves.png")


def plot_curves(
    history: list[dict[str, float]], panels: dict[str, list[str]], path: Path, title: str
) -> Path:
    """One panel per entry of ``panels`` (its history keys against the epoch), saved as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.2), squeeze=False)
    epochs = np.arange(1, len(history) + 1)
    for ax, (panel, keys) in zip(axes[0], panels.items(), strict=True):
        for key in keys:
            values = [row.get(key, np.nan) for row in history]
            ax.plot(epochs, values, marker="." if len(epochs) < 30 else None, label=key)
        ax.set_title(panel)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
    return path
