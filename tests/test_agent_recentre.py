"""q_recentre: the shift zeroes the mean soft Bellman error and leaves the policy alone."""

import pytest
import torch

from skilltransfer.agent import SQLConfig
from skilltransfer.agent.recentre import bellman_shift, shift_q_
from skilltransfer.agent.sql import SQLAgent

OBS, ACT, ROWS = 5, 2, 64


def batch(seed: int = 0, reward: float = 3.0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    discount = torch.ones(ROWS)
    discount[:4] = 0.0  # a few true terminations
    return {
        "obs": torch.randn(ROWS, OBS, generator=g),
        "action": torch.rand(ROWS, ACT, generator=g) * 2 - 1,
        "reward": reward + torch.rand(ROWS, generator=g),
        "next_obs": torch.randn(ROWS, OBS, generator=g),
        "discount": discount,
    }


def shift_of(agent) -> float:
    return bellman_shift(agent, batch(), torch.Generator().manual_seed(7))


@pytest.mark.parametrize("proposal", ["uniform", "policy"])
def test_shift_zeroes_the_mean_bellman_error(agent_class, proposal):
    config = SQLConfig(reward_scale=10.0, value_proposal=proposal)
    agent = agent_class(OBS, ACT, config, seed=0)
    data = batch()
    before = agent.q_values(data["obs"], data["action"])
    shift = shift_of(agent)
    assert abs(shift) > 100  # rewards ~35 a step against a near-zero untrained Q
    shift_q_(agent, shift)
    after = agent.q_values(data["obs"], data["action"])
    torch.testing.assert_close(after - before, torch.full_like(before, shift), rtol=0, atol=1e-3)
    # same value samples: the error left is rounding only
    assert abs(shift_of(agent)) < 1e-3 * abs(shift)


def test_shift_leaves_the_policy_and_its_energy_gradient(agent_class):
    agent = agent_class(OBS, ACT, SQLConfig(), seed=1)
    obs = batch()["obs"]
    particles = torch.rand(3, ROWS, ACT) * 2 - 1
    grad = agent.energy_gradient(obs, particles)
    actions = agent.sample_actions(obs, 4, torch.Generator().manual_seed(0))
    shift_q_(agent, 250.0)
    torch.testing.assert_close(agent.energy_gradient(obs, particles), grad)
    torch.testing.assert_close(
        agent.sample_actions(obs, 4, torch.Generator().manual_seed(0)), actions
    )


def test_shift_moves_targets_and_both_q_networks_alike():
    agent = SQLAgent(OBS, ACT, SQLConfig(double_q=True, tau=0.005), seed=2)
    data = batch()
    nets = [agent.q, agent.q2, agent.q_target, agent.q2_target]
    before = [net(data["obs"], data["action"]) for net in nets]
    shift_q_(agent, -40.0)
    for net, old in zip(nets, before):
        torch.testing.assert_close(net(data["obs"], data["action"]), old - 40.0)
    assert abs(shift_of(agent) - shift_of(agent)) == 0  # deterministic given the generator


@pytest.mark.parametrize("gamma", [0.9, 0.99])
def test_shift_is_the_fixed_point_of_the_backup(gamma):
    """A Q that is constant in (s, a) is its own soft value up to d log 2 alpha: the shift puts
    it at the fixed point r / (1 - gamma) of a constant reward (no terminations)."""
    agent = SQLAgent(OBS, ACT, SQLConfig(gamma=gamma, alpha=1e-3), seed=3)
    with torch.no_grad():
        for net in (agent.q, agent.q_target):
            net.net[-1].weight.zero_()
            net.net[-1].bias.zero_()
    data = batch()
    data["reward"] = torch.full((ROWS,), 2.0)
    data["discount"] = torch.ones(ROWS)
    shift = bellman_shift(agent, data, torch.Generator().manual_seed(0))
    bonus = agent.config.alpha * ACT * torch.log(torch.tensor(2.0)).item()
    expected = (agent.config.reward_scale * 2.0 + gamma * bonus) / (1 - gamma)
    assert shift == pytest.approx(expected, rel=1e-5)
