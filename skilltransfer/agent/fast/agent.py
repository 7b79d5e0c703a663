"""The fast path: the reference SQL update (`skilltransfer.agent.sql`, the spec) with
hand-written backward passes, for the CPU.

Gradients are written by hand (`networks`: three backward passes of known shape, each a few
products; the losses below name the gradient each one feeds), and each network's parameters
live in one flat vector that a single Adam step updates (`optim`). Acting on the CPU runs the
sampler's one-row forward pass in NumPy. Same initial weights, random stream, checkpoint format
and update as the reference (`tests/test_agent_equivalence.py`), with every option of the
reference (clipped double Q, both SVGD spaces, both proposals of the soft value, the
fine-tuning schedule). It runs on any device; `agent.impl=auto` picks it on the CPU only, where
its gains are, and `make gpu-check` holds it to the reference on CUDA.
Why and how fast: docs/performance.md.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from skilltransfer.agent.common import (
    agent_state,
    check_config,
    init_generator,
    init_mlp_,
    load_agent_state,
    policy_proposal,
    sampled_soft_value,
    schedule,
    soft_value,
    with_twin_q,
)
from skilltransfer.agent.config import SQLConfig
from skilltransfer.agent.fast.networks import QNetwork, Sampler, min_action_gradient
from skilltransfer.agent.fast.optim import Adam, FlatParameters
from skilltransfer.agent.kernel import svgd_direction


class FastSQLAgent:
    """The reference `SQLAgent`'s update with hand-written gradients and flat Adam."""

    impl = "fast"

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
        self.q = QNetwork(obs_dim, act_dim, config.hidden)
        self.sampler = Sampler(obs_dim, act_dim, config.hidden)
        nets = [self.q, self.sampler]
        if config.double_q:
            self.q2 = QNetwork(obs_dim, act_dim, config.hidden)
            nets.append(self.q2)
        for net in nets:  # the reference agent's order and draws
            init_mlp_(net.net, init)
            net.to(self.device)
        self.q_target = copy.deepcopy(self.q)
        self.q_flat, self.q_target_flat, self.sampler_flat = (
            FlatParameters(net) for net in (self.q, self.q_target, self.sampler)
        )
        self.q_optim = Adam(self.q_flat, config.q_lr)
        self.sampler_optim = Adam(self.sampler_flat, config.sampler_lr)
        # (online, its flat vector, its optimiser, target's flat vector) per Q network
        self.critics = [(self.q, self.q_flat, self.q_optim, self.q_target_flat)]
        if config.double_q:
            self.q2_target = copy.deepcopy(self.q2)
            self.q2_flat, self.q2_target_flat = (
                FlatParameters(self.q2),
                FlatParameters(self.q2_target),
            )
            self.q2_optim = Adam(self.q2_flat, config.q_lr)
            self.critics.append((self.q2, self.q2_flat, self.q2_optim, self.q2_target_flat))
        # One generator for all of the agent's noise, so a seed fixes every loss.
        self.generator = torch.Generator(self.device).manual_seed(seed)
        self.updates = 0
        # Noise buffers, refilled in place by every update (the same draws as torch.rand /
        # torch.randn of these shapes, so preallocating leaves the random stream unchanged).
        # The SVGD noise is particle-major, (M, B, d): each particle's rows are contiguous.
        self._uniform_buf = torch.empty(config.value_particles, act_dim, device=self.device)
        self._noise_buf = torch.empty(
            config.svgd_particles, config.batch_size, act_dim, device=self.device
        )
        # Acting input [obs, xi], preallocated. On the CPU the sampler's forward pass for one
        # state runs in NumPy on views of its parameters: a 1-row MLP is ~10 small calls, and
        # NumPy's per-call cost is a fraction of torch's (timings: docs/performance.md, "Numbers
        # behind comments in the code"). The noise still comes from the agent's
        # generator, so actions match the torch path draw for draw.
        self._act_in = torch.zeros(obs_dim + act_dim, device=self.device)
        self._act_noise = self._act_in[obs_dim:]
        self._numpy_act = self.device.type == "cpu"
        if self._numpy_act:
            self._act_np = self._act_in.numpy()
            self._sampler_np: list[tuple[np.ndarray, np.ndarray]] = []
            self._sampler_ptrs: list[int] = []
            self._sampler_params = list(self.sampler.parameters())

    # Acting ------------------------------------------------------------------------------
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """One action for one observation; deterministic freezes the noise xi at zero.

        Returns a new float64 array (callers keep it, e.g. in the replay buffer).
        """
        if not self._numpy_act:
            return self._act_torch(obs, deterministic)
        if deterministic:
            self._act_noise.zero_()
        else:
            self._act_noise.normal_(generator=self.generator)  # no autograd: a plain buffer
        x = self._act_np
        x[: self.obs_dim] = obs
        *hidden, (weight_out, bias_out) = self._sampler_views()
        h = x
        for weight, bias in hidden:
            h = weight @ h
            h += bias
            np.maximum(h, 0.0, out=h)
        out = weight_out @ h
        out += bias_out
        return np.tanh(out, out=out).astype(np.float64)

    @torch.inference_mode()
    def _act_torch(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        """`act` through torch, for devices whose memory NumPy cannot see."""
        if deterministic:
            self._act_noise.zero_()
        else:
            self._act_noise.normal_(generator=self.generator)
        self._act_in[: self.obs_dim].copy_(torch.as_tensor(obs, dtype=torch.float32))
        action = self.sampler(self._act_in[None, : self.obs_dim], self._act_noise[None])
        return action[0].cpu().numpy().astype(np.float64)

    def _sampler_views(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """NumPy views of the sampler's parameters, rebuilt if any parameter got new storage
        (e.g. `param.data = ...`; every update here is in place, so normally never)."""
        pointers = [p.data_ptr() for p in self._sampler_params]
        if pointers != self._sampler_ptrs:
            self._sampler_np, self._sampler_ptrs = self.sampler.numpy_views(), pointers
        return self._sampler_np

    @torch.inference_mode()
    def sample_actions(
        self, obs: torch.Tensor, num: int, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """`num` stochastic actions per observation: (B, obs_dim) -> (B, num, act_dim).

        With `generator`, the noise comes from it and the agent's own stream is untouched.
        """
        if generator is None:
            noise = self._noise(num, obs.shape[0])
        else:
            shape = (num, obs.shape[0], self.act_dim)
            noise = torch.randn(shape, generator=generator, device=self.device)
        return self.sampler(obs, noise).transpose(0, 1)

    @torch.inference_mode()
    def q_values(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q(s, a) for matching rows (the minimum of both with double Q): (B,)."""
        return self._q_min(obs, actions, target=False)

    # Learning ----------------------------------------------------------------------------
    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One Q step and one SVGD step on a batch (obs, action, reward, next_obs, discount).

        `discount` is 0 at true terminations and 1 otherwise (time-limit ends bootstrap).
        Returns detached scalar tensors (no host sync here).
        """
        cfg = self.config
        alpha, num_fixed = schedule(cfg, self.updates)
        obs, action = batch["obs"], batch["action"]

        # V(s') = alpha log E_{a'~q}[exp(Q_target(s', a') / alpha) / q(a')], K samples, with
        # q = 2^-d (shared by the batch) or fitted to the sampler at s' (`value_proposal`);
        # with double Q, of min(Q1_target, Q2_target)
        next_obs = batch["next_obs"]
        if cfg.value_proposal == "uniform":
            uniform = self._uniform(cfg.value_particles)  # (K, d)
            q_next = self._q_min(next_obs.unsqueeze(1), uniform, target=True)  # (B, K)
            v_next = soft_value(q_next, alpha, self.act_dim)
        else:
            noise = self._noise(cfg.value_particles, next_obs.shape[0])  # (K, B, d)
            particles = self.sampler(next_obs, noise).transpose(0, 1)  # (B, K, d)
            actions, log_q = policy_proposal(particles, cfg.value_particles, self.generator)
            q_next = self._q_min(next_obs.unsqueeze(1), actions, target=True)  # (B, K)
            v_next = sampled_soft_value(q_next, log_q, alpha)
        # y = reward_scale r + gamma discount V(s'), loss L = 0.5 mean_B (Q(s, a) - y)^2 per Q
        target = cfg.reward_scale * batch["reward"] + cfg.gamma * batch["discount"] * v_next
        losses = []
        for net, flat, optim, _ in self.critics:
            q_pred, trace = net.traced(obs, action)  # (B, 1)
            td_error = q_pred.squeeze(-1) - target
            losses.append((0.5 * td_error.square().mean(), q_pred))
            # dL/dQ = (Q - y) / B, back through Q into its parameters' gradients
            trace.backward((td_error / obs.shape[0]).unsqueeze(-1), flat.grads, False)
            optim.step()
        q_loss, q_pred = losses[0]

        if self.updates >= cfg.sampler_delay:
            phi = self.sampler_step(obs, self.energy_gradient, alpha, num_fixed)  # the new Qs
        else:  # `sampler_delay`: Q alone, as the reference
            phi = obs.new_zeros(1, self.act_dim)  # on the batch's device, as the metrics

        self.updates += 1
        self._update_target()
        return {
            "q_loss": q_loss,
            "q_mean": q_pred.mean(),
            "v_next": v_next.mean(),
            "svgd_norm": phi.norm(dim=-1).mean(),
        }

    def energy_gradient(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """grad_a Q(s, a) at (F, B, d) actions, the SVGD driving term; with double Q, of
        min(Q1, Q2): the smaller Q's gradient (Q1's at ties)."""
        if not self.config.double_q:
            return self.q.action_gradient(obs, actions)
        return min_action_gradient(self.q, self.q2, obs, actions)

    def sampler_step(
        self,
        obs: torch.Tensor,
        energy_gradient,
        alpha: float | None = None,
        num_fixed: int | None = None,
    ) -> torch.Tensor:
        """One amortised SVGD step of the sampler towards exp(E(s, a) / alpha) on the box, in
        the box's coordinates or (`svgd_space: pretanh`) in the pre-tanh ones.

        `energy_gradient(obs, actions)` is grad_a E(s, a) for obs (B, obs_dim) and actions
        (F, B, d) (Q's; any callable, so tests can use a known energy). The updated particles
        y move along phi(y); the sampler's parameters get the vector-Jacobian product
        -(d y / d params)^T phi, averaged over states (so Adam ascends). Returns phi, (B, U, d).
        """
        cfg = self.config
        if alpha is None or num_fixed is None:
            alpha, num_fixed = schedule(cfg, self.updates)
        batch = obs.shape[0]
        noise = self._noise(cfg.svgd_particles, batch)  # (M, B, d)
        pre, trace = self.sampler.traced(obs, noise)  # u = f(s, xi), all M particles at once
        if cfg.svgd_space == "action":
            # SVGD on the box: particles are actions a = tanh(u), alpha score = grad_a Q
            particles = torch.tanh_(pre)
            score = energy_gradient(obs, particles[:num_fixed])
        else:
            # SVGD on u: alpha grad_u log p(u) = (1 - a^2) grad_a Q - 2 alpha a, a = tanh(u)
            particles = pre
            a_fixed = torch.tanh(pre[:num_fixed])
            score = energy_gradient(obs, a_fixed).mul_(1.0 - a_fixed.square())
            score.add_(a_fixed, alpha=-2.0 * alpha)
        fixed, updated = particles[:num_fixed], particles[num_fixed:]  # (F|U, B, d)
        # phi(y) = mean_x [k(x, y) alpha grad_x log p(x) + alpha grad_x k(x, y)] (state-major)
        phi = svgd_direction(
            fixed.transpose(0, 1), score.transpose(0, 1), updated.transpose(0, 1), alpha
        )
        # Loss -mean_B <phi, y> with phi constant: dL/dy = -phi / B, and through y = tanh(u)
        # on the box, dL/du = -(phi / B) (1 - tanh(u)^2)
        if cfg.svgd_space == "action":
            grad_pre = phi.transpose(0, 1) * (updated.square().sub_(1.0).div_(batch))
        else:
            grad_pre = phi.transpose(0, 1) / -batch
        # Fixed particles only steer: the backward pass runs through the updated ones alone.
        trace.particles(num_fixed).backward(grad_pre, self.sampler_flat.grads, False)
        self.sampler_optim.step()
        return phi

    def _q_min(self, obs: torch.Tensor, actions: torch.Tensor, target: bool) -> torch.Tensor:
        """Q(s, a), or min(Q1, Q2)(s, a) with double Q, of the online or the target networks."""
        if target:
            q1, q2 = self.q_target, getattr(self, "q2_target", None)
        else:
            q1, q2 = self.q, getattr(self, "q2", None)
        value = q1(obs, actions)
        return torch.minimum(value, q2(obs, actions)) if q2 is not None else value

    def _update_target(self) -> None:
        cfg = self.config
        for _, flat, _, target_flat in self.critics:
            if cfg.tau > 0:
                target_flat.data.lerp_(flat.data, cfg.tau)
            elif self.updates % cfg.target_update_interval == 0:
                target_flat.data.copy_(flat.data)

    def _noise(self, num: int, batch: int) -> torch.Tensor:
        """xi ~ N(0, I) of shape (num, batch, d), in the preallocated buffer when it fits."""
        buf = self._noise_buf
        if buf.shape[0] == num and buf.shape[1] == batch:
            return buf.normal_(generator=self.generator)
        return torch.randn(num, batch, self.act_dim, generator=self.generator, device=self.device)

    def _uniform(self, num: int) -> torch.Tensor:
        """(num, d) uniform on the box [-1, 1]^d."""
        buf = self._uniform_buf if self._uniform_buf.shape[0] == num else None
        u = torch.rand(num, self.act_dim, generator=self.generator, device=self.device, out=buf)
        return u.mul_(2.0).sub_(1.0)

    # State -------------------------------------------------------------------------------
    def modules(self) -> dict[str, torch.nn.Module]:
        out: dict[str, torch.nn.Module] = {
            "q": self.q,
            "q_target": self.q_target,
            "sampler": self.sampler,
        }
        if self.config.double_q:
            out.update(q2=self.q2, q2_target=self.q2_target)
        return out

    def optimizers(self) -> dict[str, Adam]:
        out = {"q_optim": self.q_optim, "sampler_optim": self.sampler_optim}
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
        """Load the named parts of a `state()` (either implementation's; q2's parts follow
        q's with double Q)."""
        if self.config.double_q:
            tensors, extra, parts = with_twin_q(tensors, extra, parts)
        updates = load_agent_state(
            self.modules(), self.optimizers(), tensors, extra, parts, self.device
        )
        if updates is not None:
            self.updates = updates
            self.generator.set_state(tensors["generator"])
