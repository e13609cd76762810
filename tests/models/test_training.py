"""What every trainer shares (``stages.models.training``): the step LR schedule, per-epoch RNGs,
resumable epochs that end like an uninterrupted run, the refusals, and the files of a finished
run. A toy trainer (a 3-8-1 MLP with dropout and Adam) follows the trainers' pattern."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from stages.errors import InputError
from stages.io.checkpoint import load_checkpoint
from stages.io.manifest import manifest_path
from stages.models.training import Schedule, TrainingRun, plot_curves, set_lr

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
KIND = "autoencoder"  # any checkpoint kind the io layer accepts


class Interrupted(Exception):
    pass


def _toy_data(path: Path, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(48, 3))
    y = x @ np.array([0.5, -1.0, 2.0]) + 0.1 * rng.normal(size=48)
    np.save(path, np.column_stack([x, y]))
    return path


def _config(**changes) -> dict:
    """The toy trainer's config (what the checkpoint records and a resume compares)."""
    return {"epochs": 5, "lr": 0.1, "hidden": 8, "batch": 8, **changes}


def _train(
    out: Path,
    data: Path,
    epochs: int = 5,
    *,
    seed: int = 3,
    stop_before: int | None = None,
    restart: bool = False,
    hidden: int = 8,
):
    """Train the toy model to ``out``; raises :class:`Interrupted` at the start of epoch
    ``stop_before`` (a kill between epochs). Returns (run, model)."""
    config = _config(epochs=epochs, hidden=hidden)
    run = TrainingRun(out, KIND, config, {"data": data}, seed, restart)
    torch.manual_seed(seed)
    model = torch.nn.Sequential(
        torch.nn.Linear(3, hidden),
        torch.nn.ReLU(),
        torch.nn.Dropout(0.2),
        torch.nn.Linear(hidden, 1),
    )
    optimiser = torch.optim.Adam(model.parameters(), lr=config["lr"])
    run.restore({"net": model}, {"net": optimiser})
    if run.complete:
        return run, model
    table = torch.as_tensor(np.load(data), dtype=torch.float32)
    x, y = table[:, :3], table[:, 3:]
    schedule = Schedule.scaled(epochs, config["lr"])
    model_config = {"net": {"hidden": hidden}}
    split = {"seed": seed, "train_rows": len(x)}
    for epoch in range(run.start_epoch, epochs):
        if epoch == stop_before:
            raise Interrupted(epoch)
        rng = run.epoch_rng(epoch)
        set_lr(optimiser, schedule.lr_at(epoch))
        model.train()
        order = rng.permutation(len(x))
        total = 0.0
        for start in range(0, len(x), config["batch"]):
            rows = order[start : start + config["batch"]]
            noise = torch.randn(len(rows), 1) * 0.01  # torch's global RNG, seeded per epoch
            loss = torch.nn.functional.mse_loss(model(x[rows]), y[rows] + noise)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += loss.item() * len(rows)
        run.end_epoch(
            {"loss": total / len(x), "lr": schedule.lr_at(epoch)},
            {"net": model},
            model_config,
            {"net": optimiser},
            split,
        )
    model.eval()
    with torch.no_grad():
        final = float(torch.nn.functional.mse_loss(model(x), y))
    run.finish({"loss": final}, {"net": model}, model_config, split, {"MSE": ["loss"]})
    return run, model


@pytest.fixture
def data(tmp_path) -> Path:
    return _toy_data(tmp_path / "toy.npy")


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """An uninterrupted 5-epoch run: (run, model)."""
    folder = tmp_path_factory.mktemp("straight")
    return _train(folder / "toy.pt", _toy_data(folder / "toy.npy"))


def _same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


# ------------------------------------------------------------------------------ the schedule


def test_lu_schedule_drops_tenfold_at_epochs_30_and_60():
    s = Schedule()
    assert (s.epochs, s.lr_drops) == (90, (30, 60))
    expected = {0: 1e-3, 29: 1e-3, 30: 1e-4, 59: 1e-4, 60: 1e-5, 89: 1e-5}
    for epoch, lr in expected.items():
        assert s.lr_at(epoch) == pytest.approx(lr, rel=1e-12)


def test_scaled_schedule_drops_at_a_third_and_two_thirds():
    s = Schedule.scaled(9, lr=0.01)
    assert s.epochs == 9 and s.lr_drops == (3, 6)
    lrs = [s.lr_at(e) for e in range(9)]
    np.testing.assert_allclose(lrs, [1e-2] * 3 + [1e-3] * 3 + [1e-4] * 3, rtol=1e-12)
    assert Schedule.scaled(90) == Schedule()  # Lu's own run is the 90-epoch case
    assert Schedule.scaled(10).lr_drops == (3, 7)
    for epochs in (2, 3, 7, 45, 200):
        lrs = [Schedule.scaled(epochs).lr_at(e) for e in range(epochs)]
        assert lrs[0] == 1e-3 and all(np.diff(lrs) <= 0)  # starts at lr, never rises
        assert lrs[-1] == pytest.approx(1e-5, rel=1e-12)  # both drops applied by the end


def test_a_one_epoch_run_trains_at_the_configured_lr():
    assert Schedule.scaled(1, lr=1e-3).lr_at(0) == pytest.approx(1e-3)


def test_scaled_refuses_fewer_than_one_epoch():
    with pytest.raises(InputError, match="--epochs"):
        Schedule.scaled(0)


def test_set_lr_sets_every_parameter_group():
    a, b = torch.nn.Parameter(torch.zeros(2)), torch.nn.Parameter(torch.zeros(3))
    optimiser = torch.optim.SGD([{"params": [a], "lr": 1.0}, {"params": [b], "lr": 2.0}], lr=1.0)
    set_lr(optimiser, 0.125)
    assert [g["lr"] for g in optimiser.param_groups] == [0.125, 0.125]


# ------------------------------------------------------------------------------ epoch RNGs


def test_epoch_rng_depends_only_on_seed_and_epoch(tmp_path, data):
    run = TrainingRun(tmp_path / "r.pt", KIND, {}, {"data": data}, seed=5)
    a = run.epoch_rng(3).random(4), torch.rand(4)
    run.epoch_rng(7).random(10), torch.rand(10)  # whatever happened in between
    b = run.epoch_rng(3).random(4), torch.rand(4)
    np.testing.assert_array_equal(a[0], b[0])
    assert torch.equal(a[1], b[1])
    other = run.epoch_rng(4).random(4), torch.rand(4)
    assert not np.array_equal(a[0], other[0]) and not torch.equal(a[1], other[1])
    reseeded = TrainingRun(tmp_path / "s.pt", KIND, {}, {"data": data}, seed=6).epoch_rng(3)
    assert not np.array_equal(a[0], reseeded.random(4))


# ------------------------------------------------------------------------------ resuming


def test_each_epoch_is_saved_incomplete_with_optimiser_state(tmp_path, data):
    out = tmp_path / "toy.pt"
    with pytest.raises(Interrupted):
        _train(out, data, stop_before=2)
    record = load_checkpoint(out, KIND)
    assert record["epoch"] == 2 and record["complete"] is False
    assert len(record["history"]) == 2
    assert set(record["optimisers"]) == {"net"} and record["optimisers"]["net"]["state"]
    assert record["metrics"] == {}
    assert not (tmp_path / "toy.metrics.json").exists()  # only a finished run writes these


def test_a_resumed_run_continues_from_the_saved_epoch_and_ends_like_an_uninterrupted_one(
    tmp_path, data, straight
):
    ref_run, ref_model = straight
    out = tmp_path / "toy.pt"
    with pytest.raises(Interrupted):
        _train(out, data, stop_before=2)
    resumed = TrainingRun(out, KIND, _config(), {"data": data}, 3)
    assert resumed.start_epoch == 2 and not resumed.complete
    assert resumed.history == ref_run.history[:2]
    with pytest.raises(Interrupted):  # killed once more, later
        _train(out, data, stop_before=4)
    run, model = _train(out, data)
    assert run.start_epoch == 4
    assert len(run.history) == 5
    assert run.history == ref_run.history  # same losses, epoch for epoch, bit for bit
    assert _same_weights(model, ref_model)
    record = load_checkpoint(out, KIND)
    assert record["complete"] is True and record["epoch"] == 5
    assert record["optimisers"] == {}  # dropped once complete
    assert record["metrics"] == load_checkpoint(ref_run.out, KIND)["metrics"]


def test_history_records_the_schedule_and_learns(straight):
    run, _ = straight
    lrs = [row["lr"] for row in run.history]
    np.testing.assert_allclose(lrs, [Schedule.scaled(5, 0.1).lr_at(e) for e in range(5)])
    assert run.history[-1]["loss"] < 0.7 * run.history[0]["loss"]


def test_a_complete_run_is_not_trained_again(straight):
    ref_run, ref_model = straight
    run, model = _train(ref_run.out, ref_run.input_paths["data"])
    assert run.complete and run.start_epoch == 5
    assert run.history == ref_run.history
    assert _same_weights(model, ref_model)  # restored from the file, not retrained


def test_finishing_writes_metrics_curves_and_manifest(straight):
    run, _ = straight
    assert run.metrics_path == run.out.with_name("toy.metrics.json")
    metrics = json.loads(run.metrics_path.read_text())
    assert metrics["kind"] == KIND and metrics["checkpoint"] == "toy.pt"
    assert metrics["seed"] == 3 and metrics["history"] == run.history
    assert metrics["inputs"]["data"]["sha256"] == run.inputs["data"]["sha256"]
    assert metrics["metrics"]["loss"] < run.history[0]["loss"]
    assert run.curves_path.read_bytes()[:8] == PNG_MAGIC
    manifest = json.loads(manifest_path(run.out).read_text())
    assert manifest["stage"] == f"train-{KIND}"
    leftovers = [p.name for p in run.out.parent.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []


def test_other_settings_seed_or_input_are_refused_unless_restarted(tmp_path, data):
    out = tmp_path / "toy.pt"
    with pytest.raises(Interrupted):
        _train(out, data, stop_before=1)
    with pytest.raises(InputError, match=r"other settings \(hidden\).*--restart"):
        TrainingRun(out, KIND, _config(hidden=4), {"data": data}, 3)
    with pytest.raises(InputError, match=r"other settings \(seed\)"):
        TrainingRun(out, KIND, _config(), {"data": data}, 4)
    other = _toy_data(tmp_path / "other.npy", seed=1)
    with pytest.raises(InputError, match="another data"):
        TrainingRun(out, KIND, _config(), {"data": other}, 3)
    with pytest.raises(InputError, match="another encoder"):  # a role it was not trained on
        TrainingRun(out, KIND, _config(), {"data": data, "encoder": other}, 3)
    fresh = TrainingRun(out, KIND, _config(hidden=4), {"data": other}, 4, restart=True)
    assert fresh.start_epoch == 0 and fresh.history == [] and not fresh.complete


def test_a_checkpoint_of_another_kind_is_refused(tmp_path, data):
    out = tmp_path / "toy.pt"
    with pytest.raises(Interrupted):
        _train(out, data, stop_before=1)
    with pytest.raises(InputError, match="'autoencoder' checkpoint, expected 'pointsdf'"):
        TrainingRun(out, "pointsdf", _config(), {"data": data}, 3)


def test_plot_curves_draws_keys_missing_in_some_epochs(tmp_path):
    history = [{"a": 1.0, "b": 2.0}, {"a": 0.5}, {"a": 0.25, "b": 1.0}]
    path = plot_curves(history, {"A": ["a"], "B": ["a", "b"]}, tmp_path / "c.png", title="t")
    assert path.read_bytes()[:8] == PNG_MAGIC
    assert [p.name for p in tmp_path.iterdir()] == ["c.png"]
