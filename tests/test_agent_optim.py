"""Flat parameter vectors and the flat Adam: torch.optim.Adam's steps and its state format."""

import pytest
import torch

from skilltransfer.agent.fast.networks import QNetwork
from skilltransfer.agent.fast.optim import Adam, FlatParameters


def test_flat_parameters_are_views_that_survive_load_state_dict():
    net = QNetwork(3, 2, [8, 8])
    flat = FlatParameters(net)
    assert flat.data.numel() == sum(p.numel() for p in net.parameters())
    other = QNetwork(3, 2, [8, 8])
    net.load_state_dict(other.state_dict())
    torch.testing.assert_close(flat.data, torch.cat([p.reshape(-1) for p in other.parameters()]))
    flat.data.zero_()
    assert all(torch.count_nonzero(p) == 0 for p in net.parameters())
    flat.grads[0].fill_(1.0)  # the gradient views write into the flat gradient
    assert flat.grad[: flat.grads[0].numel()].eq(1.0).all()


def test_adam_equals_torch_adam_and_loads_its_state():
    torch.manual_seed(0)
    ours_net, torch_net = QNetwork(3, 2, [8, 8]), QNetwork(3, 2, [8, 8])
    torch_net.load_state_dict(ours_net.state_dict())
    torch_net.requires_grad_(True)
    flat = FlatParameters(ours_net)
    ours = Adam(flat, lr=1e-2, betas=(0.8, 0.99), eps=1e-6)
    reference = torch.optim.Adam(torch_net.parameters(), lr=1e-2, betas=(0.8, 0.99), eps=1e-6)
    for _ in range(20):
        grads = [torch.randn_like(p) for p in torch_net.parameters()]
        for view, p, g in zip(flat.grads, torch_net.parameters(), grads, strict=True):
            view.copy_(g)
            p.grad = g
        ours.step()
        reference.step()
    for a, b in zip(ours_net.parameters(), torch_net.parameters(), strict=True):
        torch.testing.assert_close(a, b.detach(), rtol=1e-5, atol=1e-6)

    # torch.optim.Adam's state (the checkpoint format) loads, and ours round-trips into it
    again = Adam(FlatParameters(QNetwork(3, 2, [8, 8])), lr=0.5)
    again.load_state_dict(reference.state_dict())
    assert again.steps == 20 and again.lr == 1e-2 and again.betas == (0.8, 0.99)
    torch.testing.assert_close(again.exp_avg, ours.exp_avg)
    torch.testing.assert_close(again.exp_avg_sq, ours.exp_avg_sq)
    reference.load_state_dict(ours.state_dict())
    assert reference.state_dict()["state"][0]["step"] == 20


def test_adam_refuses_a_state_it_cannot_follow():
    adam = Adam(FlatParameters(QNetwork(3, 2, [8])), lr=1e-3)
    state = adam.state_dict()
    state["param_groups"][0]["weight_decay"] = 0.1
    with pytest.raises(ValueError, match="weight decay"):
        adam.load_state_dict(state)
    state = adam.state_dict()
    state["param_groups"][0]["params"] = [0, 1]
    with pytest.raises(ValueError, match="2 parameters, this network has 4"):
        adam.load_state_dict(state)
