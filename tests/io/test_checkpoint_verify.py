"""A checkpoint is read only if its sha256 is the one its manifest records: 4 KB zeroed in the
middle of ``pointsdf.pt`` loaded silently before; now it is one line naming the file."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import pytest
import torch

from stages.errors import InputError
from stages.io.checkpoint import load_checkpoint, save_checkpoint, verify_checkpoint
from stages.io.manifest import manifest_path, write_manifest
from stages.models.pointsdf import PointSDF, PointSDFConfig, load_pointsdf

# ~130 KB, two thirds of it one decoder layer: the middle of the file is weights
TINY = PointSDFConfig(
    feature_dim=32, encoder_widths=(16, 32), query_embed_dim=16, decoder_width=128, decoder_layers=2
)


def write_tiny_pointsdf(path: Path, manifest: bool = True) -> Path:
    """A complete ``pointsdf.pt`` of a small PointSDF, written as the trainer writes one."""
    torch.manual_seed(0)
    model = PointSDF(TINY)
    save_checkpoint(
        path,
        {
            "kind": "pointsdf",
            "config": {"epochs": 1},
            "inputs": {},
            "seed": 0,
            "epoch": 1,
            "complete": True,
            "models": {"pointsdf": model.state_dict()},
            "model_config": {"pointsdf": TINY.to_dict()},
            "optimisers": {},
            "history": [],
            "metrics": {},
            "split": {},
        },
    )
    if manifest:
        write_manifest(path, "train-pointsdf", {"epochs": 1}, seed=0)
    return path


def zero_middle(path: Path, size: int = 4096) -> None:
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle - size // 2 : middle + size // 2] = bytes(size)
    path.write_bytes(bytes(data))


@pytest.fixture
def checkpoint(tmp_path) -> Path:
    return write_tiny_pointsdf(tmp_path / "pointsdf.pt")


def test_an_intact_checkpoint_is_verified_and_loads(checkpoint):
    assert verify_checkpoint(checkpoint)
    model = load_pointsdf(checkpoint)
    assert sum(p.numel() for p in model.parameters()) > 4096


def test_4kb_zeroed_in_the_middle_is_refused(checkpoint, tmp_path):
    zero_middle(checkpoint)
    # the damage sits in the weights: without its manifest the file still loads
    bare = tmp_path / "bare" / "pointsdf.pt"
    bare.parent.mkdir()
    shutil.copy(checkpoint, bare)
    assert load_checkpoint(bare, "pointsdf")["complete"]
    with pytest.raises(InputError) as err:
        load_pointsdf(checkpoint)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{checkpoint} is damaged or was changed after training")
    assert message.endswith("retrain it with vtgrasp train-sdf")


def test_no_manifest_is_accepted_with_a_warning(tmp_path, caplog):
    path = write_tiny_pointsdf(tmp_path / "pointsdf.pt", manifest=False)
    assert not verify_checkpoint(path)
    with caplog.at_level(logging.WARNING, logger="stages.io.checkpoint"):
        load_pointsdf(path)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "no manifest" in warnings[0]


def test_saving_again_removes_the_manifest_it_no_longer_matches(checkpoint):
    """An unfinished epoch saved over a finished run's file (``--restart``) must not be
    refused on resume for the old run's manifest."""
    record = load_checkpoint(checkpoint, "pointsdf")
    save_checkpoint(checkpoint, {**record, "complete": False, "epoch": 0})
    assert not manifest_path(checkpoint).exists()
    assert not load_checkpoint(checkpoint, "pointsdf")["complete"]


def test_a_models_folder_with_a_damaged_file_is_refused(tmp_path):
    """The bundle loader reads every file through the verifying loader."""
    from stages.models.bundle import load_planning_models

    folder = tmp_path / "models"
    for name in ("autoencoder.pt", "classifiers.pt", "pointsdf.pt"):
        write_tiny_pointsdf(folder / name)
    zero_middle(folder / "autoencoder.pt")
    with pytest.raises(InputError, match=r"autoencoder\.pt is damaged") as err:
        load_planning_models(folder, pointsdf=True)
    assert "retrain it with vtgrasp train-autoencoder" in str(err.value)
