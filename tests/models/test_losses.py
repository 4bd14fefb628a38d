"""Losses against slow, obviously correct versions and hand-computed values."""

import math

import pytest
import torch

from rank3dgan.models import Critic, CriticConfig
from rank3dgan.models.losses import (
    generator_ranking_loss,
    gradient_penalty,
    nonsaturating_critic_loss,
    nonsaturating_generator_loss,
    r1_penalty,
    ranking_accuracy,
    ranking_loss,
    wgan_critic_loss,
    wgan_generator_loss,
)

TINY_CRITIC = CriticConfig(
    num_charts=3, chart_size=8, num_attributes=2, widths=(8, 16), convs_per_block=1
)
"""A critic of 3 charts at 8^2 and two attributes: a few thousand parameters."""


def test_wgan_losses_by_hand():
    real = torch.tensor([1.0, 2.0, 3.0])
    fake = torch.tensor([-1.0, 0.5])
    assert wgan_critic_loss(real, fake).item() == pytest.approx(-0.25 - 2.0)
    assert wgan_generator_loss(fake).item() == pytest.approx(0.25)


def test_nonsaturating_losses_by_hand():
    real = torch.tensor([1.0, -2.0])
    fake = torch.tensor([0.5, 0.0, -1.0])

    def softplus(x):
        return math.log1p(math.exp(x))

    on_real = (softplus(-1.0) + softplus(2.0)) / 2
    critic = on_real + (softplus(0.5) + softplus(0.0) + softplus(-1.0)) / 3
    assert nonsaturating_critic_loss(real, fake).item() == pytest.approx(critic)
    generator = -sum(math.log(1 / (1 + math.exp(-f))) for f in (0.5, 0.0, -1.0)) / 3
    assert nonsaturating_generator_loss(fake).item() == pytest.approx(generator)


def test_r1_penalty_matches_per_sample_loop_at_the_real_inputs():
    torch.manual_seed(0)
    w = torch.randn(3, 4, dtype=torch.float64)

    def critic(x):  # a non-linear critic: its gradient depends on x
        return torch.tanh(x @ w).sum(1)

    real = torch.randn(5, 3, dtype=torch.float64)
    slow = 0.0
    for b in range(5):
        x = real[b : b + 1].clone().requires_grad_(True)
        (g,) = torch.autograd.grad(critic(x).sum(), x)
        slow += float((g**2).sum())
    assert r1_penalty(critic, real, 4.0).item() == pytest.approx(4.0 / 2 * slow / 5, rel=1e-9)
    # A linear critic's penalty is gamma / 2 ||w||^2 wherever the inputs are.
    v = torch.tensor([3.0, 4.0])
    assert r1_penalty(lambda x: x @ v, torch.randn(6, 2), 1.0).item() == pytest.approx(12.5)


def slow_ranking_loss(si, sj, labels):
    total = 0.0
    for a in range(si.shape[1]):
        terms = []
        for p in range(si.shape[0]):
            y = int(labels[p, a])
            if y == -1:
                continue
            prob = 1.0 / (1.0 + math.exp(-(float(si[p, a]) - float(sj[p, a]))))
            terms.append(-(y * math.log(prob) + (1 - y) * math.log(1 - prob)))
        total += sum(terms) / len(terms) if terms else 0.0
    return total


def test_ranking_loss_matches_slow_version_with_masks():
    torch.manual_seed(0)
    si, sj = torch.randn(2, 7, 3, dtype=torch.float64).unbind(0)
    labels = torch.randint(-1, 2, (7, 3), dtype=torch.int8)
    labels[:, 2] = -1  # an attribute compared on no pair contributes nothing
    got = ranking_loss(si, sj, labels).item()
    assert got == pytest.approx(slow_ranking_loss(si, sj, labels), rel=1e-12)


def test_ranking_loss_single_attribute_by_hand_and_1d():
    si = torch.tensor([2.0, 0.0])
    sj = torch.tensor([0.0, 1.0])
    labels = torch.tensor([1, 0])
    # pair 1: -log sigmoid(2); pair 2: -log(1 - sigmoid(-1)) = -log sigmoid(1)
    expected = 0.5 * (math.log1p(math.exp(-2.0)) + math.log1p(math.exp(-1.0)))
    assert ranking_loss(si, sj, labels).item() == pytest.approx(expected, rel=1e-6)
    assert ranking_loss(si[:, None], sj[:, None], labels[:, None]).item() == pytest.approx(
        expected, rel=1e-6
    )


def test_ranking_loss_is_stable_for_large_differences_and_checks_shapes():
    si, sj = torch.tensor([[1e4]]), torch.tensor([[-1e4]])
    assert ranking_loss(si, sj, torch.tensor([[1]])).item() == 0.0
    assert ranking_loss(si, sj, torch.tensor([[0]])).item() == pytest.approx(2e4)
    with pytest.raises(ValueError, match="share a shape"):
        ranking_loss(torch.zeros(3, 2), torch.zeros(3, 2), torch.zeros(3))


def test_generator_ranking_loss_uses_strict_comparison_labels():
    torch.manual_seed(0)
    s1, s2 = torch.randn(2, 6, 2, dtype=torch.float64).unbind(0)
    r1, r2 = torch.rand(2, 6, 2, dtype=torch.float64).unbind(0)
    labels = (r1 > r2).long()
    got = generator_ranking_loss(s1, s2, r1, r2).item()
    assert got == pytest.approx(slow_ranking_loss(s1, s2, labels), rel=1e-12)


def test_ranking_accuracy():
    si = torch.tensor([[1.0, 0.0], [0.0, 0.0], [3.0, 1.0]])
    sj = torch.tensor([[0.0, 1.0], [1.0, 0.0], [2.0, 0.0]])
    labels = torch.tensor([[1, 1], [1, -1], [0, -1]])
    acc = ranking_accuracy(si, sj, labels)
    assert acc[0].item() == pytest.approx(1 / 3)
    assert acc[1].item() == 0.0


def test_gradient_penalty_of_a_linear_critic_by_hand():
    w = torch.tensor([3.0, 4.0])
    real, fake = torch.randn(2, 5, 2).unbind(0)
    gp = gradient_penalty(lambda x: x @ w, real, fake, weight=10.0)
    assert gp.item() == pytest.approx(10.0 * (5.0 - 1.0) ** 2)
    smooth = gradient_penalty(lambda x: x @ w, real, fake, weight=0.5, target=0.0)
    assert smooth.item() == pytest.approx(0.5 * 5.0**2)  # R1's form: the norm itself


def slow_gradient_penalty(critic, real, fake, log_real, log_fake, alpha):
    total = 0.0
    for b in range(real.shape[0]):
        x = (real[b] + alpha[b] * (fake[b] - real[b]))[None].requires_grad_(True)
        s = (log_real[b] + alpha[b] * (log_fake[b] - log_real[b]))[None].requires_grad_(True)
        gx, gs = torch.autograd.grad(critic(x, s).sum(), (x, s))
        norm = math.sqrt(float((gx**2).sum() + (gs**2).sum()))
        total += (norm - 1.0) ** 2
    return 10.0 * total / real.shape[0]


def test_gradient_penalty_matches_per_sample_loop_with_two_inputs():
    torch.manual_seed(0)
    cfg = TINY_CRITIC
    net = Critic(cfg).double()
    weights = torch.randn(3, dtype=torch.float64)

    def critic(x, s):  # charts and a second input, e.g. per-chart numbers (B, 3)
        return net(x).score + (torch.tanh(s) * weights).sum(1) * net(x).rank[:, 0]

    real, fake = torch.randn(2, 4, 3, 3, 8, 8, dtype=torch.float64).unbind(0)
    log_real, log_fake = torch.randn(2, 4, 3, dtype=torch.float64).unbind(0)
    alpha = torch.rand(4, dtype=torch.float64)
    gp = gradient_penalty(critic, (real, log_real), (fake, log_fake), alpha=alpha)
    slow = slow_gradient_penalty(critic, real, fake, log_real, log_fake, alpha)
    assert gp.item() == pytest.approx(slow, rel=1e-9)


def test_gradient_penalty_trains_the_shared_body_not_the_rank_head():
    torch.manual_seed(0)
    critic = Critic(TINY_CRITIC)
    real = torch.randn(4, 3, 3, 8, 8)
    fake = torch.randn(4, 3, 3, 8, 8, requires_grad=True)
    gp = gradient_penalty(lambda x: critic(x).score, real, fake)
    gp.backward()
    assert fake.grad is None  # inputs are detached
    assert critic.rank_head.weight.grad is None
    for name, p in critic.body.named_parameters():
        # a piecewise-linear net's input gradient is locally constant in its biases
        assert p.grad is not None and (name.endswith("bias") or p.grad.abs().sum() > 0), name
    assert critic.score_head.weight.grad.abs().sum() > 0
