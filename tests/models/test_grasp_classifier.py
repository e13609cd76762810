"""Grasp classifiers h_p / h_c: shapes, normaliser, learning a separable rule, gradients."""

from __future__ import annotations

import pytest
import torch

from stages.models.grasp_classifier import AffineNormaliser, GraspClassifier


def _inputs(b: int, n_joints: int, gen: torch.Generator, dtype=torch.float32):
    latent = torch.randn(b, 100, generator=gen, dtype=dtype)
    size = 0.05 + 0.1 * torch.rand(b, 3, generator=gen, dtype=dtype)
    palm = torch.cat(
        [
            0.1 * torch.randn(b, 3, generator=gen, dtype=dtype),
            torch.pi * (2 * torch.rand(b, 3, generator=gen, dtype=dtype) - 1),
        ],
        dim=1,
    )
    joints = 0.5 * torch.rand(b, n_joints, generator=gen, dtype=dtype)
    return latent, size, palm, joints


@pytest.mark.parametrize("n_joints", [8, 16])
def test_shapes_and_probabilities(n_joints):
    gen = torch.Generator().manual_seed(1)
    model = GraspClassifier(n_joints)
    latent, size, palm, joints = _inputs(5, n_joints, gen)
    logits = model(latent, size, palm, joints)
    logp = model.log_probability(latent, size, palm, joints)
    assert logits.shape == (5,) and logp.shape == (5,)
    assert bool((logp <= 0).all())
    torch.testing.assert_close(logp.exp(), model.probability(latent, size, palm, joints))
    with pytest.raises(ValueError):
        model(latent, size, palm, joints[:, :-1])


def test_rejects_other_joint_counts():
    with pytest.raises(ValueError):
        GraspClassifier(14)


def test_normaliser_is_fitted_and_saved():
    gen = torch.Generator().manual_seed(2)
    model = GraspClassifier(8)
    _, size, palm, joints = _inputs(400, 8, gen)
    config = torch.cat([palm, joints], dim=1)
    model.fit_normaliser(config, size)
    z = model.config_normaliser(config)
    torch.testing.assert_close(z.mean(0), torch.zeros(14), atol=1e-5, rtol=0)
    torch.testing.assert_close(z.std(0), torch.ones(14), atol=1e-5, rtol=0)
    state = model.state_dict()
    assert {"config_normaliser.mean", "config_normaliser.std", "size_normaliser.std"} <= set(state)
    restored = GraspClassifier(8)
    restored.load_state_dict(state)
    torch.testing.assert_close(restored.config_normaliser.std, model.config_normaliser.std)
    norm = AffineNormaliser(3)
    norm.fit(size)
    torch.testing.assert_close(norm.inverse(norm(size)), size)


@pytest.mark.parametrize("n_joints", [8, 16])
def test_learns_linearly_separable_rule(n_joints):
    """Label = palm x > 0 over grasps on 5 objects: held-out accuracy above 95 %."""
    torch.set_num_threads(1)
    gen = torch.Generator().manual_seed(3)
    n, n_train = 1400, 1000
    latent, size, palm, joints = _inputs(n, n_joints, gen)
    objects = torch.randint(0, 5, (n,), generator=gen)
    latent, size = latent[:5][objects], size[:5][objects]
    label = (palm[:, 0] > 0).float()
    model = GraspClassifier(n_joints)
    model.fit_normaliser(torch.cat([palm, joints], dim=1)[:n_train], size[:n_train])
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(400):
        idx = torch.randint(0, n_train, (128,), generator=gen)
        opt.zero_grad()
        model.loss(latent[idx], size[idx], palm[idx], joints[idx], label[idx]).backward()
        opt.step()
    test = slice(n_train, n)
    with torch.no_grad():
        pred = model.probability(latent[test], size[test], palm[test], joints[test]) > 0.5
    accuracy = (pred.float() == label[test]).float().mean().item()
    assert accuracy > 0.95, f"held-out accuracy {accuracy:.3f}"


def test_log_probability_gradient_matches_finite_differences():
    gen = torch.Generator().manual_seed(4)
    model = GraspClassifier(8).double()
    latent, size, palm, joints = _inputs(3, 8, gen, dtype=torch.float64)
    model.fit_normaliser(torch.cat(_inputs(50, 8, gen, dtype=torch.float64)[2:], dim=1))
    palm.requires_grad_(True)
    joints.requires_grad_(True)
    model.log_probability(latent, size, palm, joints).sum().backward()
    eps = 1e-6
    for tensor, grad in ((palm, palm.grad), (joints, joints.grad)):
        assert grad is not None and bool(grad.abs().sum() > 0)
        numeric = torch.zeros_like(tensor)
        with torch.no_grad():
            for i in range(tensor.shape[0]):
                for j in range(tensor.shape[1]):
                    tensor[i, j] += eps
                    up = model.log_probability(latent, size, palm, joints).sum()
                    tensor[i, j] -= 2 * eps
                    down = model.log_probability(latent, size, palm, joints).sum()
                    tensor[i, j] += eps
                    numeric[i, j] = (up - down) / (2 * eps)
        torch.testing.assert_close(grad, numeric, atol=1e-6, rtol=1e-4)
    # torch.autograd.gradcheck agrees on the joint input too
    assert torch.autograd.gradcheck(
        lambda q: model.log_probability(latent, size, palm.detach(), q),
        (joints.detach().clone().requires_grad_(True),),
    )


def test_rotation_encoding_sees_one_orientation_in_any_rpy_form():
    from scipy.spatial.transform import Rotation

    torch.manual_seed(0)
    model = GraspClassifier(8, pose_encoding="rotation").double().eval()
    rpy_a = torch.tensor([[0.4, -torch.pi / 2, 0.0]], dtype=torch.float64)  # gimbal lock
    R = Rotation.from_euler("xyz", rpy_a[0].numpy()).as_matrix()
    # the same rotation written with another roll and yaw (pitch -pi/2: only roll + yaw matters)
    rpy_b = torch.tensor([[0.1, -torch.pi / 2, 0.3]], dtype=torch.float64)
    assert abs(Rotation.from_euler("xyz", rpy_b[0].numpy()).as_matrix() - R).max() < 1e-12
    xyz = torch.tensor([[0.0, 0.01, 0.12]], dtype=torch.float64)
    latent, size = torch.zeros(1, 100, dtype=torch.float64), torch.full((1, 3), 0.1).double()
    joints = torch.zeros(1, 8, dtype=torch.float64)
    a = model(latent, size, torch.cat([xyz, rpy_a], 1), joints)
    b = model(latent, size, torch.cat([xyz, rpy_b], 1), joints)
    torch.testing.assert_close(a, b)
    rpy_model = GraspClassifier(8, pose_encoding="rpy").double().eval()
    a_rpy = rpy_model(latent, size, torch.cat([xyz, rpy_a], 1), joints)
    assert not torch.allclose(a_rpy, rpy_model(latent, size, torch.cat([xyz, rpy_b], 1), joints))


def test_no_object_dropout_is_lus_network_and_draws_no_random_numbers():
    """``object_dropout = 0`` (the default) is Lu's network: the same state dict keys and, in
    training mode, a forward pass that leaves the torch generator where it was."""
    gen = torch.Generator().manual_seed(3)
    inputs = _inputs(6, 8, gen)
    torch.manual_seed(0)
    lu = GraspClassifier(8)
    torch.manual_seed(0)
    kept = GraspClassifier(8, object_dropout=0.0)
    assert list(lu.state_dict()) == list(kept.state_dict())
    kept.train()
    state = torch.get_rng_state()
    torch.testing.assert_close(kept(*inputs), lu(*inputs), rtol=0, atol=0)
    assert torch.equal(state, torch.get_rng_state())


def test_object_dropout_acts_while_training_only():
    gen = torch.Generator().manual_seed(4)
    inputs = _inputs(6, 16, gen)
    model = GraspClassifier(16, object_dropout=0.5)
    model.train()
    assert not torch.equal(model(*inputs), model(*inputs))
    model.eval()
    plain = GraspClassifier(16)
    plain.load_state_dict(model.state_dict())  # no parameters of its own
    plain.eval()
    torch.testing.assert_close(model(*inputs), plain(*inputs), rtol=0, atol=0)
    with pytest.raises(ValueError, match="object_dropout"):
        GraspClassifier(8, object_dropout=1.0)
