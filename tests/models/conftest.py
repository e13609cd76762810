"""Fixtures of the model tests."""

from __future__ import annotations

import pytest
import torch


def _fit(model, latent, size, data, gen, steps: int, batch: int):
    """Fit ``model`` (an MDN with its normaliser fitted to ``data`` (N, 14)) by Adam, lr 3e-3,
    for ``steps`` minibatches of ``batch`` rows drawn with ``gen``, one object's context
    ``latent`` (1, 100) and ``size`` (1, 3); returns the model."""
    model.fit_normaliser(data)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(steps):
        idx = torch.randint(0, data.shape[0], (batch,), generator=gen)
        opt.zero_grad()
        model.nll_loss(latent.expand(batch, -1), size.expand(batch, -1), data[idx]).backward()
        opt.step()
    return model


@pytest.fixture(scope="session")
def fit_mdn():
    """The MDN fitting loop the tests share (:func:`_fit`)."""
    return _fit
