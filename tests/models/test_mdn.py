"""MDN prior g: shapes, recovering a known mixture, normalised density, bounded seeded sampling."""

from __future__ import annotations

import pytest
import torch

from stages.models.mdn import MixtureDensityNetwork

# A known 2-component mixture over the 14-number preshape (m, rad): "overhead" and "side".
WEIGHTS = torch.tensor([0.6, 0.4])
MEANS = torch.stack(
    [
        torch.tensor([0.0, 0.0, 0.15, 3.14, 0.0, 0.0] + [0.1, 0.3] * 4),
        torch.tensor([-0.12, 0.0, 0.05, 1.57, 0.0, 1.57] + [0.0, 0.6] * 4),
    ]
)
STDS = torch.stack(
    [
        torch.tensor([0.02, 0.02, 0.01, 0.1, 0.1, 0.2] + [0.05] * 8),
        torch.tensor([0.01, 0.03, 0.02, 0.1, 0.1, 0.1] + [0.08] * 8),
    ]
)


def _draw_known(n: int, gen: torch.Generator) -> torch.Tensor:
    comp = torch.multinomial(WEIGHTS, n, replacement=True, generator=gen)
    return MEANS[comp] + STDS[comp] * torch.randn(n, 14, generator=gen)


@pytest.fixture(scope="module")
def fitted(fit_mdn):
    """An MDN fitted to 4000 draws of the known mixture for one object (constant context)."""
    torch.set_num_threads(1)
    gen = torch.Generator().manual_seed(5)
    torch.manual_seed(5)
    data = _draw_known(4000, gen)
    latent = torch.randn(1, 100, generator=gen)
    size = torch.tensor([[0.06, 0.08, 0.2]])
    model = fit_mdn(MixtureDensityNetwork(), latent, size, data, gen, steps=500, batch=256)
    return model, latent, size


def test_shapes_and_floor():
    model = MixtureDensityNetwork(min_std=1e-2)
    latent, size = torch.randn(4, 100), torch.rand(4, 3)
    logits, means, log_stds = model(latent, size)
    assert logits.shape == (4, 2) and means.shape == (4, 2, 14) and log_stds.shape == (4, 2, 14)
    with torch.no_grad():
        model.log_std_head.bias.fill_(-50.0)
    assert bool((model(latent, size)[2] >= torch.log(torch.tensor(1e-2)) - 1e-6).all())
    preshape = torch.randn(4, 14, requires_grad=True)
    logp = model.log_prob(latent, size, preshape)
    assert logp.shape == (4,)
    logp.sum().backward()
    assert preshape.grad is not None and bool(torch.isfinite(preshape.grad).all())
    assert model.sample(latent, size, 7, torch.Generator().manual_seed(0)).shape == (4, 7, 14)
    assert model.nll_loss(latent, size, preshape.detach()).shape == ()


def test_recovers_known_mixture(fitted):
    model, latent, size = fitted
    with torch.no_grad():
        logits, means, log_stds = model(latent, size)
    weights = torch.softmax(logits[0], dim=0)
    # match learned components to the true ones by the palm height (0.15 vs 0.05 m)
    order = torch.argsort(means[0, :, 2], descending=True)
    err = (means[0, order] - MEANS).abs()
    assert err.max().item() < 0.03, f"max mean error {err.max().item():.4f}"
    torch.testing.assert_close(weights[order], WEIGHTS, atol=0.05, rtol=0)
    std_ratio = log_stds[0, order].exp() / STDS
    assert 0.7 < std_ratio.min().item() and std_ratio.max().item() < 1.4


def test_density_integrates_to_one_14d(fitted):
    """Importance sampling E_q[p / q] = 1 with q the known mixture, stds widened 1.5x."""
    model, latent, size = fitted
    gen = torch.Generator().manual_seed(6)
    n = 100_000
    comp = torch.multinomial(WEIGHTS, n, replacement=True, generator=gen)
    wide = 1.5 * STDS
    x = MEANS[comp] + wide[comp] * torch.randn(n, 14, generator=gen)
    q = torch.distributions.MixtureSameFamily(
        torch.distributions.Categorical(probs=WEIGHTS),
        torch.distributions.Independent(torch.distributions.Normal(MEANS, wide), 1),
    )
    with torch.no_grad():
        log_p = model.log_prob(latent.expand(n, -1), size.expand(n, -1), x)
    estimate = torch.exp(log_p.double() - q.log_prob(x).double()).mean().item()
    assert estimate == pytest.approx(1.0, abs=0.05)


def test_density_integrates_to_one_on_a_grid():
    """A 1-D MDN with a fitted (scaled, shifted) normaliser: trapezoid integral of p is 1."""
    gen = torch.Generator().manual_seed(7)
    model = MixtureDensityNetwork(preshape_dim=1)
    model.fit_normaliser(0.3 + 0.05 * torch.randn(500, 1, generator=gen))
    latent, size = torch.randn(1, 100, generator=gen), torch.rand(1, 3, generator=gen)
    x = torch.linspace(-1.0, 1.6, 20001).unsqueeze(1)
    with torch.no_grad():
        p = model.log_prob(latent.expand(x.shape[0], -1), size.expand(x.shape[0], -1), x).exp()
    assert torch.trapezoid(p, x[:, 0]).item() == pytest.approx(1.0, abs=1e-3)


def test_bounded_sampling_is_within_bounds_and_seeded(fitted):
    model, latent, size = fitted
    lower = MEANS.min(0).values - 0.5 * STDS.max(0).values
    upper = MEANS.max(0).values + 0.5 * STDS.max(0).values
    lower[2] = 0.08  # excludes most side grasps: rejection must redraw them
    draws = model.sample(latent, size, 500, torch.Generator().manual_seed(1), lower, upper)
    assert draws.shape == (1, 500, 14)
    assert bool((draws >= lower).all()) and bool((draws <= upper).all())
    again = model.sample(latent, size, 500, torch.Generator().manual_seed(1), lower, upper)
    assert torch.equal(draws, again)
    other = model.sample(latent, size, 500, torch.Generator().manual_seed(2), lower, upper)
    assert not torch.equal(draws, other)
    # unbounded draws follow the mixture: the share of overhead grasps is the learned weight
    with torch.no_grad():
        logits, means, _ = model(latent, size)
    overhead = torch.softmax(logits[0], dim=0)[torch.argmax(means[0, :, 2])].item()
    free = model.sample(latent, size, 4000, torch.Generator().manual_seed(3))
    assert (free[0, :, 2] > 0.1).float().mean().item() == pytest.approx(overhead, abs=0.03)
    with pytest.raises(ValueError):
        model.sample(latent, size, 2, None, upper, lower)
