"""Soft Q-Learning (Haarnoja, Tang, Abbeel, Levine, ICML 2017): the reference implementation.

This file is the spec: nn.Sequential networks, torch.optim.Adam and autograd, one update read
top to bottom, each loss under the paper's equation. `skilltransfer.agent.fast` computes the
same update with hand-written backward passes (faster on a CPU); `tests/test_agent_equivalence`
holds the two to the same losses and parameters.

The policy is the energy-based model pi(a|s) = exp((Q(s, a) - V(s)) / alpha) on the action box
A = (-1, 1)^d, with the soft value V(s) = alpha log integral_A exp(Q(s, a') / alpha) da'.

Squash formulation (one consistent choice; the reference codes mix two). The target density
is defined on the box A itself, p(a | s) proportional to exp(Q(s, a) / alpha) for a in A:

* the soft value integrates over A, estimated with a uniform proposal q(a) = 2^-d on A;
* SVGD runs in A's coordinates: particles are actions a in A, the kernel measures distances
  between actions, and the score is grad_a log p(a | s) = grad_a Q(s, a) / alpha;
* the sampler a = tanh(f(s, xi)) is just a parameterisation that keeps particles in A; its
  parameters receive the SVGD direction by the chain rule (a vector-Jacobian product).

No density of the pre-tanh variable is used there, so the log(1 - a^2) Jacobian term that the
reference codes add to log p has no place. `tests/test_agent_sampler.py` proves the
formulation: the sampler trained on a fixed bimodal energy matches exp(E / alpha) on A.

The other consistent choice, `svgd_space: pretanh`: SVGD on u = f(s, xi) with the target's
density in u, which carries the Jacobian, log p(u) = Q(s, tanh u) / alpha + sum log(1 - a^2),
and the kernel on u. The distribution of a = tanh(u) is the same exp(Q / alpha) on A (and the
soft value is unchanged), but the Jacobian's -2a pulls particles back from the faces of the box,
where a tanh saturates and its gradient vanishes.

Options beyond the paper: clipped double Q (`double_q`, softlearning's SQL: the minimum of two
Q networks in the target and in the SVGD energy), Polyak targets (`tau`), the soft value's
samples drawn near the sampler's particles instead of uniformly (`value_proposal: policy`),
the paper's fine-tuning schedule (`anneal_updates`: alpha and the fixed particles annealed), and
for fine-tuning `sampler_delay` (the first updates train Q alone; the sampler holds still).
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from skilltransfer.agent.common import (
    agent_state,
    check_config,
    init_generator,
    init_mlp_,
    load_agent_state,
    mlp,
    policy_proposal,
    sampled_soft_value,
    schedule,
    soft_value,
    with_twin_q,
)
from skilltransfer.agent.config import SQLConfig
from skilltransfer.agent.kernel import rbf_kernel

__all__ = ["SQLAgent", "SQLConfig", "PairMLP"]


class PairMLP(nn.Module):
    """An MLP over [state, x]: Q(s, a) with x an action, or f(s, xi) with x the sampler's noise.

    Leading shapes broadcast, so one state can meet many actions: (B, 1, ds) with (K, da)
    gives (B, K, out).
    """

    def __init__(self, obs_dim: int, other_dim: int, hidden: list[int], out_dim: int) -> None:
        super().__init__()
        self.net = mlp(obs_dim + other_dim, hidden, out_dim)

    def forward(self, obs: torch.Tensor, other: torch.Tensor) -> torch.Tensor:
        lead = torch.broadcast_shapes(obs.shape[:-1], other.shape[:-1])
        x = torch.cat([obs.expand(*lead, -1), other.expand(*lead, -1)], dim=-1)
        return self.net(x)


class SQLAgent:
    """Soft Q network(s), their targets, the sampling network and their optimisers."""

    impl = "reference"

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SQLConfig,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        check_config(config)
        self.obs_dim, self.act_dim, self.config = obs_dim, act_dim, config
        self.device = torch.device(device)
        init = init_generator(seed)
        hidden = list(config.hidden)
        self.q = PairMLP(obs_dim, act_dim, hidden, 1)
        self.sampler = PairMLP(obs_dim, act_dim, hidden, act_dim)
        nets = [self.q, self.sampler]
        if config.double_q:
            self.q2 = PairMLP(obs_dim, act_dim, hidden, 1)
            nets.append(self.q2)
        for net in nets:  # in this order, so q and sampler start alike with or without q2
            init_mlp_(net.net, init)
            net.to(self.device)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.q_optim = torch.optim.Adam(self.q.parameters(), lr=config.q_lr)
        self.sampler_optim = torch.optim.Adam(self.sampler.parameters(), lr=config.sampler_lr)
        if config.double_q:
            self.q2_target = copy.deepcopy(self.q2).requires_grad_(False)
            self.q2_optim = torch.optim.Adam(self.q2.parameters(), lr=config.q_lr)
        # One generator for all of the agent's noise, so a seed fixes every loss.
        self.generator = torch.Generator(self.device).manual_seed(seed)
        self.updates = 0

    # Acting ------------------------------------------------------------------------------
    @torch.inference_mode()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """One action a = tanh(f(s, xi)), xi ~ N(0, I); deterministic freezes xi at zero.

        Returns a new float64 array (callers keep it, e.g. in the replay buffer).
        """
        if deterministic:
            noise = torch.zeros(self.act_dim, device=self.device)
        else:
            noise = torch.randn(self.act_dim, generator=self.generator, device=self.device)
        state = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        action = torch.tanh(self.sampler(state, noise))
        return action.cpu().numpy().astype(np.float64)

    @torch.inference_mode()
    def sample_actions(
        self, obs: torch.Tensor, num: int, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """`num` stochastic actions per observation: (B, obs_dim) -> (B, num, act_dim).

        With `generator`, the noise comes from it and the agent's own stream is untouched.
        """
        noise = self._noise(num, obs.shape[0], generator)  # (num, B, d)
        return torch.tanh(self.sampler(obs, noise)).transpose(0, 1)

    @torch.inference_mode()
    def q_values(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q(s, a) for matching rows (the minimum of both with double Q): (B,)."""
        return self._q_min(obs, actions, target=False).squeeze(-1)

    # Learning ----------------------------------------------------------------------------
    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One Q step and one SVGD step on a batch (obs, action, reward, next_obs, discount).

        `discount` is 0 at true terminations and 1 otherwise (time-limit ends bootstrap).
        Returns detached scalar tensors (no host sync here).
        """
        cfg = self.config
        alpha, num_fixed = schedule(cfg, self.updates)
        obs, action = batch["obs"], batch["action"]

        # Soft value of the next state by importance sampling (eq. 10), K samples a' ~ q:
        #   V(s') = alpha log E_{a'~q}[exp(Q_target(s', a') / alpha) / q(a')]
        # with the paper's uniform q = 2^-d (the K samples shared by the batch), or q fitted
        # to the sampler's particles at s' (`policy_proposal`), whose log is far less biased
        # when exp(Q / alpha) is peaked (benchmarks/value_bias.py measures both).
        next_obs = batch["next_obs"]
        with torch.no_grad():
            if cfg.value_proposal == "uniform":
                uniform = self._uniform(cfg.value_particles)  # (K, d)
                q_next = self._q_min(next_obs.unsqueeze(1), uniform, target=True).squeeze(-1)
                v_next = soft_value(q_next, alpha, self.act_dim)  # (B,)
            else:
                noise = self._noise(cfg.value_particles, next_obs.shape[0])
                particles = torch.tanh(self.sampler(next_obs, noise)).transpose(0, 1)  # (B, K, d)
                actions, log_q = policy_proposal(particles, cfg.value_particles, self.generator)
                q_next = self._q_min(next_obs.unsqueeze(1), actions, target=True).squeeze(-1)
                v_next = sampled_soft_value(q_next, log_q, alpha)  # (B,)
            # soft Bellman target (eq. 11): y = reward_scale r + gamma (1 - done) V(s')
            target = cfg.reward_scale * batch["reward"] + cfg.gamma * batch["discount"] * v_next

        # J_Q = E[0.5 (Q(s, a) - y)^2] (eq. 11), for each Q network
        q_pred = self.q(obs, action).squeeze(-1)
        q_loss = 0.5 * (q_pred - target).square().mean()
        self._step(self.q_optim, q_loss)
        if cfg.double_q:
            q2_loss = 0.5 * (self.q2(obs, action).squeeze(-1) - target).square().mean()
            self._step(self.q2_optim, q2_loss)

        if self.updates >= cfg.sampler_delay:
            phi = self.sampler_step(obs, self.energy_gradient, alpha, num_fixed)  # the new Q
        else:  # `sampler_delay`: Q alone for now; the sampler and its noise stream hold still
            phi = obs.new_zeros(1, self.act_dim)  # on the batch's device, as the metrics

        self.updates += 1
        self._update_targets()
        return {
            "q_loss": q_loss.detach(),
            "q_mean": q_pred.detach().mean(),
            "v_next": v_next.mean(),
            "svgd_norm": phi.norm(dim=-1).mean(),
        }

    def sampler_step(
        self,
        obs: torch.Tensor,
        energy_gradient,
        alpha: float | None = None,
        num_fixed: int | None = None,
    ) -> torch.Tensor:
        """One amortised SVGD step of the sampler towards exp(E(s, a) / alpha) on the box,
        in the box's coordinates or (`svgd_space: pretanh`) in the pre-tanh ones.

        `energy_gradient(obs, actions)` is grad_a E(s, a) for obs (B, obs_dim) and actions
        (F, B, d) (Q's here; any callable, so tests can use a known energy). Returns phi,
        (B, U, d).
        """
        cfg = self.config
        if alpha is None or num_fixed is None:
            alpha, num_fixed = schedule(cfg, self.updates)
        noise = self._noise(cfg.svgd_particles, obs.shape[0])  # (M, B, d)
        pre = self.sampler(obs, noise)  # u = f(s, xi); the action is a = tanh(u): (M, B, d)
        actions = torch.tanh(pre)
        # Fixed particles x only steer (no gradient); the updated ones y are moved.
        grad_q = energy_gradient(obs, actions[:num_fixed].detach())  # grad_a Q at fixed x
        if cfg.svgd_space == "action":
            # SVGD on the box: particles are actions, score = grad_a Q / alpha.
            particles, score_alpha = actions, grad_q
        else:
            # SVGD in the pre-tanh space: the same target, seen through u -> tanh(u), has
            # log p(u) = Q(s, tanh u) / alpha + sum log(1 - tanh(u)^2), so
            #   alpha grad_u log p(u) = (1 - a^2) grad_a Q - 2 alpha a,
            # whose last term keeps particles off the box's faces, where tanh's gradient dies.
            a_fixed = actions[:num_fixed].detach()
            particles, score_alpha = pre, (1 - a_fixed.square()) * grad_q - 2 * alpha * a_fixed
        fixed, updated = particles[:num_fixed].detach(), particles[num_fixed:]

        # SVGD direction (eq. 13), per state, with the RBF kernel k of `rbf_kernel`:
        #   phi(y) = mean_x [ k(x, y) alpha grad_x log p(x) + alpha grad_x k(x, y) ]
        x, y = fixed.transpose(0, 1), updated.detach().transpose(0, 1)  # (B, F|U, d)
        kernel, grad_kernel, _ = rbf_kernel(x, y)  # (B, F, U), (B, F, U, d)
        phi = (
            kernel.unsqueeze(-1) * score_alpha.transpose(0, 1).unsqueeze(2) + alpha * grad_kernel
        ).mean(dim=1)  # (B, U, d)

        # Amortised SVGD (eq. 14): move the sampler's output along phi, i.e. ascend
        #   sum_y <phi(y), f_theta(s, xi_y)> with phi held constant, averaged over states.
        sampler_loss = -(phi.transpose(0, 1) * updated).sum() / obs.shape[0]
        self._step(self.sampler_optim, sampler_loss)
        return phi

    def energy_gradient(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """grad_a Q(s, a) at the (F, B, d) fixed particles; with double Q, of min(Q1, Q2)."""
        actions = actions.detach().requires_grad_(True)
        q = self._q_min(obs, actions, target=False)
        (grad,) = torch.autograd.grad(q.sum(), actions)
        return grad

    def _q_min(self, obs: torch.Tensor, actions: torch.Tensor, target: bool) -> torch.Tensor:
        """Q(s, a), or min(Q1, Q2)(s, a) with double Q (clipped double Q), of the online or
        the target networks."""
        q1, q2 = (self.q_target, getattr(self, "q2_target", None)) if target else (
            self.q, getattr(self, "q2", None)
        )  # fmt: skip
        value = q1(obs, actions)
        return torch.minimum(value, q2(obs, actions)) if q2 is not None else value

    @staticmethod
    def _step(optim: torch.optim.Optimizer, loss: torch.Tensor) -> None:
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()

    @torch.no_grad()
    def _update_targets(self) -> None:
        """theta_target <- tau theta + (1 - tau) theta_target every update, or a hard copy every
        `target_update_interval` updates when tau == 0 (the authors' code)."""
        cfg = self.config
        pairs = [(self.q, self.q_target)]
        if cfg.double_q:
            pairs.append((self.q2, self.q2_target))
        for online, target in pairs:
            for p, p_target in zip(online.parameters(), target.parameters()):
                if cfg.tau > 0:
                    p_target.lerp_(p, cfg.tau)
                elif self.updates % cfg.target_update_interval == 0:
                    p_target.copy_(p)

    def _noise(
        self, num: int, batch: int, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """xi ~ N(0, I) of shape (num, batch, d): particle-major, as the fast path draws it."""
        generator = generator or self.generator
        return torch.randn(num, batch, self.act_dim, generator=generator, device=self.device)

    def _uniform(self, num: int) -> torch.Tensor:
        """(num, d) uniform on the box [-1, 1]^d."""
        u = torch.rand(num, self.act_dim, generator=self.generator, device=self.device)
        return u.mul_(2.0).sub_(1.0)

    # State -------------------------------------------------------------------------------
    def modules(self) -> dict[str, nn.Module]:
        out: dict[str, nn.Module] = {
            "q": self.q,
            "q_target": self.q_target,
            "sampler": self.sampler,
        }
        if self.config.double_q:
            out.update(q2=self.q2, q2_target=self.q2_target)
        return out

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        out: dict[str, torch.optim.Optimizer] = {
            "q_optim": self.q_optim,
            "sampler_optim": self.sampler_optim,
        }
        if self.config.double_q:
            out["q2_optim"] = self.q2_optim
        return out

    def state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """Tensors and JSON-able extras of `skilltransfer.agent.common.agent_state`."""
        return agent_state(self.modules(), self.optimizers(), self.generator, self.updates)

    def load_state(
        self,
        tensors: dict[str, torch.Tensor],
        extra: dict | None = None,
        parts: tuple[str, ...] = ("q", "q_target", "sampler", "q_optim", "sampler_optim"),
    ) -> None:
        """Load the named parts of a `state()` (q2's parts follow q's with double Q)."""
        if self.config.double_q:
            tensors, extra, parts = with_twin_q(tensors, extra, parts)
        updates = load_agent_state(
            self.modules(), self.optimizers(), tensors, extra, parts, self.device
        )
        if updates is not None:
            self.updates = updates
            self.generator.set_state(tensors["generator"])
