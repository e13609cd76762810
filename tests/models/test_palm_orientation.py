"""g's palm orientation (stages.models.palm_orientation): the circle, the von Mises components,
the angle floor, and the checkpoint record (old checkpoints stay Euler, new training writes
von Mises)."""

from __future__ import annotations

import math

import pytest
import torch

from stages.models import palm_orientation as po
from stages.models.mdn import MixtureDensityNetwork

PI = math.pi


def test_the_circle_round_trips_angles_near_the_seam_and_zero():
    angles = torch.tensor(
        [0.0, -0.0, 1e-9, -1e-9, PI / 2, -PI / 2, PI - 1e-6, -PI + 1e-6, 3.0, -3.0],
        dtype=torch.float64,
    )
    back = po.from_circle(po.to_circle(angles))
    torch.testing.assert_close(po.wrap(back - angles), torch.zeros_like(angles), atol=1e-12, rtol=0)
    # pi and -pi are one angle: both land on the same unit vector
    torch.testing.assert_close(
        po.to_circle(torch.tensor(PI, dtype=torch.float64)),
        po.to_circle(torch.tensor(-PI, dtype=torch.float64)),
    )
    assert bool(((po.wrap(angles + 4 * PI) >= -PI) & (po.wrap(angles + 4 * PI) < PI)).all())


def test_a_preshape_round_trips_through_the_mdn_density_unchanged():
    """The 14 numbers in are the 14 numbers scored: rpy at the seam and at pitch 0 or pi/2
    gives a finite, differentiable log g in float32 and float64."""
    model = MixtureDensityNetwork(orientation="von_mises")
    latent, size = torch.randn(4, 100), torch.rand(4, 3)
    x = torch.zeros(4, 14)
    x[:, 3:6] = torch.tensor([[PI, 0.0, -PI], [-PI, PI / 2, 0.0], [0.1, 0.0, PI / 2], [3, -1, 3]])
    for dtype in (torch.float32, torch.float64):
        xd = x.to(dtype).detach().clone().requires_grad_(True)
        logp = model.log_prob(latent, size, xd)
        logp.sum().backward()
        assert logp.dtype == dtype and bool(torch.isfinite(logp).all())
        assert bool(torch.isfinite(xd.grad).all())


def test_von_mises_density_is_normalised_and_the_sampler_follows_it():
    grid = torch.linspace(-PI, PI, 20001, dtype=torch.float64)
    for log_std in (math.log(2.0), math.log(0.3), math.log(po.ANGLE_FLOOR)):
        p = po.von_mises_log_prob(grid, torch.tensor(3.0), torch.tensor(log_std)).exp()
        assert torch.trapezoid(p, grid).item() == pytest.approx(1.0, abs=1e-4)
    mean, log_std = torch.full((20000,), 3.0), torch.full((20000,), math.log(0.3))
    draws = po.sample_von_mises(mean, log_std, torch.Generator().manual_seed(0))
    assert bool(((draws >= -PI) & (draws < PI)).all())
    assert po.circular_mean(draws[:, None].double()).item() == pytest.approx(3.0, abs=0.02)
    # circular std at this kappa: sqrt(-2 log(I1/I0))
    kappa = 1 / 0.3**2
    r = torch.special.i1e(torch.tensor(kappa)) / torch.special.i0e(torch.tensor(kappa))
    resultant = po.to_circle(draws.double()).mean(0).norm().item()
    assert resultant == pytest.approx(r.item(), abs=0.01)
    again = po.sample_von_mises(mean, log_std, torch.Generator().manual_seed(0))
    assert torch.equal(draws, again)


def test_yaw_cannot_wrap():
    """pi - e and -pi + e are neighbours: the same density, whatever side the mean is on."""
    eps = 1e-3
    for mean in (PI - 0.01, -PI + 0.01, PI):
        a = po.von_mises_log_prob(torch.tensor(PI - eps), torch.tensor(mean), torch.tensor(-3.0))
        b = po.von_mises_log_prob(torch.tensor(-PI + eps), torch.tensor(mean), torch.tensor(-3.0))
        assert abs(a.item() - b.item()) < 0.5
    model = MixtureDensityNetwork(orientation="von_mises")
    latent, size = torch.randn(1, 100).expand(2, -1), torch.rand(1, 3).expand(2, -1)
    x = torch.zeros(2, 14)
    x[:, 5] = torch.tensor([PI - eps, -PI + eps])
    with torch.no_grad():
        logp = model.log_prob(latent, size, x)
    assert abs(logp[0].item() - logp[1].item()) < 0.05


def test_no_component_std_goes_below_its_floor():
    model = MixtureDensityNetwork(orientation="von_mises")
    model.fit_normaliser(torch.randn(50, 14) * 1e-5)  # a data std far below the angle floor
    with torch.no_grad():
        model.log_std_head.bias.fill_(-50.0)
        model.log_std_head.weight.zero_()
    _, means, log_stds = model(torch.randn(3, 100), torch.rand(3, 3))
    floors = model.log_std_floors()
    assert bool((log_stds >= floors - 1e-6).all())
    assert bool((log_stds[..., 3:6] >= math.log(po.ANGLE_FLOOR) - 1e-6).all())
    assert bool(((means[..., [3, 5]] >= -PI) & (means[..., [3, 5]] < PI)).all())


def test_the_angle_floor_is_the_arm_ik_rotation_tolerance():
    from stages.robot.arm_ik import ROTATION_TOLERANCE

    assert po.ANGLE_FLOOR == ROTATION_TOLERANCE


def _top_grasps_across_the_seam(n: int, gen: torch.Generator) -> torch.Tensor:
    """Collection's top grasps as scipy writes them: pitch exactly pi/2, yaw exactly 0 or, for
    a few side grasps on the +x face, +-pi by the sign of a zero; the spin (roll) across +-pi."""
    x = torch.zeros(n, 14)
    x[:, :3] = 0.01 * torch.randn(n, 3, generator=gen) + torch.tensor([0.0, 0.0, 0.15])
    x[:, 6:] = 0.3 + 0.1 * torch.randn(n, 8, generator=gen)
    x[:, 3] = po.wrap(PI + 0.4 * torch.randn(n, generator=gen))
    x[:, 4] = PI / 2
    side = torch.rand(n, generator=gen) < 0.1
    x[side, 4] = 0.0
    x[side, 5] = torch.where(torch.rand(int(side.sum()), generator=gen) < 0.5, PI, -PI)
    return x


@pytest.mark.parametrize(
    "orientation",
    [
        "von_mises",
        pytest.param(
            "euler",
            marks=pytest.mark.xfail(strict=True, reason="the old g collapses onto its floor"),
        ),
    ],
)
def test_exact_angles_do_not_collapse_g(orientation, fit_mdn):
    """Fitted on exact pitch and yaw (with the yaw seam and a spin across it), g keeps its
    pitch and yaw stds at a width the arm can execute, and a preshape within the arm's
    rotation tolerance of a training one (a tilt of half a degree) costs under 2 nats."""
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    data = _top_grasps_across_the_seam(2000, gen)
    latent, size = torch.randn(1, 100, generator=gen), torch.tensor([[0.06, 0.08, 0.2]])
    model = MixtureDensityNetwork(orientation=orientation)
    fit_mdn(model, latent, size, data, gen, steps=400, batch=128)
    with torch.no_grad():
        logits, _, log_stds = model(latent, size)
        top = torch.argmax(logits[0])
        assert log_stds[0, top, 4].exp().item() >= po.ANGLE_FLOOR * (1 - 1e-4)
        base = data[~(data[:, 4] == 0.0)][:200]
        tilted = base.clone()
        tilted[:, 4] -= math.radians(0.5)
        n = base.shape[0]
        drop = model.log_prob(latent.expand(n, -1), size.expand(n, -1), base) - model.log_prob(
            latent.expand(n, -1), size.expand(n, -1), tilted
        )
    assert drop.median().item() < 2.0


def test_an_old_checkpoint_loads_as_euler_and_plans_as_before():
    from stages.io.checkpoint import load_checkpoint
    from stages.models.bundle import default_models_dir, load_planning_models, mdn_kwargs

    assert mdn_kwargs({"latent_dim": 100}) == {"orientation": "euler"}
    record = load_checkpoint(default_models_dir() / "classifiers.pt", "classifiers")
    if "mdn" not in record["model_config"]:  # the shipped checkpoint predates the record
        models = load_planning_models(default_models_dir())
        assert models.g.orientation == "euler" and models.g_pos.orientation == "euler"
    with pytest.raises(Exception, match="orientation"):
        mdn_kwargs({"mdn": {"orientation": "quaternion"}})


def test_the_trainer_writes_the_von_mises_record(tiny_models):
    from stages.io.checkpoint import load_checkpoint
    from stages.models.bundle import load_planning_models

    record = load_checkpoint(tiny_models / "classifiers.pt", "classifiers")
    assert record["model_config"]["mdn"] == {
        "orientation": "von_mises",
        "angle_floor": po.ANGLE_FLOOR,
    }
    models = load_planning_models(tiny_models)
    assert models.g.orientation == "von_mises" and models.g_pos.orientation == "von_mises"
    draws = models.g.sample(
        torch.randn(1, 100),
        torch.tensor([[0.06, 0.08, 0.2]]),
        16,
        torch.Generator().manual_seed(0),
        torch.as_tensor(models.lower, dtype=torch.float32),
        torch.as_tensor(models.upper, dtype=torch.float32),
    )
    lower = torch.as_tensor(models.lower, dtype=torch.float32)
    upper = torch.as_tensor(models.upper, dtype=torch.float32)
    assert bool(((draws >= lower) & (draws <= upper)).all())


def test_an_unknown_orientation_is_refused():
    from stages.errors import InputError
    from stages.train_classifiers import mdn_config

    with pytest.raises(ValueError):
        MixtureDensityNetwork(orientation="quaternion")
    with pytest.raises(ValueError):
        MixtureDensityNetwork(preshape_dim=1, orientation="von_mises")
    with pytest.raises(InputError):
        mdn_config("quaternion")
    assert mdn_config("euler") == {"orientation": "euler"}
