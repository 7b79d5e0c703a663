"""Flat parameter vectors and the Adam step on them.

Each network's parameters are views into one contiguous vector, with a gradient vector of the
same layout. The hand-written backward passes (`skilltransfer.agent.fast.networks`) write into
the gradient's views, and one Adam step, one target copy or one Polyak average is then a handful
of operations on whole vectors, instead of `torch.optim`'s per-step Python (parameter groups,
device grouping, state lookups: several times the arithmetic; docs/performance.md has numbers).

`Adam.state_dict()` has `torch.optim.Adam`'s format (per-parameter `exp_avg`, `exp_avg_sq`,
`step`, and its parameter groups), so checkpoints keep their keys and older ones load.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class FlatParameters:
    """Re-points a module's parameters into one vector `data`, with gradients in `grad`.

    Call after the module has reached its device: `module.to` would give the parameters new
    storage. `load_state_dict` copies in place and keeps the views.
    """

    def __init__(self, module: nn.Module) -> None:
        self.params = list(module.parameters())
        self.data = torch.cat([p.detach().reshape(-1) for p in self.params])
        self.grad = torch.zeros_like(self.data)
        for param, view in zip(self.params, self.split(self.data), strict=True):
            param.data = view
        self.grads = self.split(self.grad)  # dL/d(param) views, in `parameters()` order

    def split(self, flat: torch.Tensor) -> list[torch.Tensor]:
        """Views of a vector of `data`'s layout, one per parameter (its shape)."""
        sizes = [p.numel() for p in self.params]
        return [v.view_as(p) for v, p in zip(flat.split(sizes), self.params, strict=True)]


class Adam:
    """Adam (Kingma & Ba, 2015) on a `FlatParameters`' whole vector; torch.optim.Adam's math.

    With gradient g and step t:

        m <- b1 m + (1 - b1) g,        v <- b2 v + (1 - b2) g^2
        theta <- theta - lr / (1 - b1^t) * m / (sqrt(v / (1 - b2^t)) + eps)

    The step count is a Python int: nothing is read back from the device.
    """

    def __init__(
        self,
        flat: FlatParameters,
        lr: float,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        self.flat, self.lr, self.betas, self.eps = flat, lr, betas, eps
        self.exp_avg = torch.zeros_like(flat.data)
        self.exp_avg_sq = torch.zeros_like(flat.data)
        self.steps = 0

    def step(self) -> None:
        beta1, beta2 = self.betas
        grad = self.flat.grad
        self.steps += 1
        self.exp_avg.lerp_(grad, 1.0 - beta1)
        self.exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1.0 - beta2)
        denom = self.exp_avg_sq.sqrt().div_(math.sqrt(1.0 - beta2**self.steps)).add_(self.eps)
        self.flat.data.addcdiv_(self.exp_avg, denom, value=-self.lr / (1.0 - beta1**self.steps))

    # torch.optim.Adam's state format --------------------------------------------------------
    def state_dict(self) -> dict:
        """{"state": {i: {"step", "exp_avg", "exp_avg_sq"}}, "param_groups": [...]} with views
        into the flat moments (callers clone what they keep)."""
        moments = zip(self.flat.split(self.exp_avg), self.flat.split(self.exp_avg_sq))
        state = {}
        if self.steps:
            for index, (exp_avg, exp_avg_sq) in enumerate(moments):
                step = torch.tensor(float(self.steps))
                state[index] = {"step": step, "exp_avg": exp_avg, "exp_avg_sq": exp_avg_sq}
        group = {
            "lr": self.lr,
            "betas": list(self.betas),
            "eps": self.eps,
            "weight_decay": 0.0,
            "amsgrad": False,
            "maximize": False,
            "params": list(range(len(self.flat.params))),
        }
        return {"state": state, "param_groups": [group]}

    def load_state_dict(self, state_dict: dict) -> None:
        """Load `state_dict()` (or torch.optim.Adam's of the same parameters): copies in place."""
        (group,) = state_dict["param_groups"]
        if group.get("weight_decay", 0.0) or group.get("amsgrad") or group.get("maximize"):
            raise ValueError("only plain Adam states load (no weight decay, amsgrad, maximize)")
        if len(group["params"]) != len(self.flat.params):
            raise ValueError(
                f"optimiser state for {len(group['params'])} parameters, "
                f"this network has {len(self.flat.params)}"
            )
        self.lr, self.betas, self.eps = group["lr"], tuple(group["betas"]), group["eps"]
        slots = state_dict["state"]
        self.steps = int(slots[0]["step"]) if slots else 0
        moments = zip(self.flat.split(self.exp_avg), self.flat.split(self.exp_avg_sq))
        for index, (exp_avg, exp_avg_sq) in enumerate(moments):
            if slots:
                exp_avg.copy_(slots[index]["exp_avg"])
                exp_avg_sq.copy_(slots[index]["exp_avg_sq"])
            else:
                exp_avg.zero_()
                exp_avg_sq.zero_()
