"""What both SQL implementations share: the network layout and its initialisation, the soft
value, the fine-tuning schedule and the checkpoint format.

Sharing these is what makes the two implementations interchangeable: the same seed gives the
same initial weights, the same schedule gives the same alpha at every update, and a checkpoint
written by one loads into the other (`tests/test_agent_equivalence.py`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from skilltransfer.agent.config import SVGD_SPACES, SQLConfig

# The init stream is derived from the seed but differs from the agent's noise stream.
INIT_SEED_OFFSET = 2**31


# The policy proposal of the soft value (`policy_proposal`): its Gaussian part is this much wider
# than the sampler's particles (a proposal wider than its target keeps the importance weights
# bounded), and never narrower than this in any dimension.
PROPOSAL_WIDTH = 1.0
PROPOSAL_MIN_STD = 0.05


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """Fully connected ReLU network; the last layer is linear."""
    if not hidden:
        raise ValueError("the networks need at least one hidden layer")
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


@torch.no_grad()
def init_mlp_(net: nn.Sequential, generator: torch.Generator) -> None:
    """nn.Linear's default initialisation, U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weights and
    biases, drawn from `generator` instead of the process-wide RNG."""
    for layer in net:
        if isinstance(layer, nn.Linear):
            bound = 1.0 / math.sqrt(layer.in_features)
            layer.weight.uniform_(-bound, bound, generator=generator)
            layer.bias.uniform_(-bound, bound, generator=generator)


def init_generator(seed: int) -> torch.Generator:
    """The CPU generator that initialises an agent's networks (q, then sampler, then q2)."""
    return torch.Generator().manual_seed(seed + INIT_SEED_OFFSET)


def soft_value(q_values: torch.Tensor, alpha: float, act_dim: int) -> torch.Tensor:
    """Importance-sampled soft value with the uniform proposal 2^-d on the box, over dim -1:

    V = alpha * (logsumexp_k(Q(s, a_k) / alpha) - log K + d log 2),  a_k ~ U(-1, 1)^d.
    """
    return sampled_soft_value(q_values, -act_dim * math.log(2.0), alpha)


def sampled_soft_value(
    q_values: torch.Tensor, log_q: torch.Tensor | float, alpha: float
) -> torch.Tensor:
    """The soft value by importance sampling from a proposal q, over dim -1:

    V = alpha * (logsumexp_k(Q(s, a_k) / alpha - log q(a_k)) - log K),  a_k ~ q,

    an estimate of alpha log integral_box exp(Q / alpha) da (log q = +inf where q's samples
    leave the box: they add nothing). Unbiased inside the log, biased low outside it (Jensen);
    the closer q is to exp(Q / alpha), the smaller the bias.
    """
    num = q_values.shape[-1]
    return alpha * (torch.logsumexp(q_values / alpha - log_q, dim=-1) - math.log(num))


def policy_proposal(
    particles: torch.Tensor, num: int, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """`num` actions per state for the soft value, drawn near the sampler, and log q of each.

    particles: (B, P, d) sampler actions per state. q is a defensive mixture fitted to them:
    N(mu, diag sigma^2), mu and sigma the particles' mean and spread per dimension (sigma
    widened by PROPOSAL_WIDTH, at least PROPOSAL_MIN_STD), and the uniform density on the
    box. A fixed share of the samples comes from each part (a quarter uniform, at least
    one), and every sample is weighted by the whole mixture with those shares (the balance
    heuristic of multiple importance sampling), so the estimate stays unbiased inside the log
    and never has fewer than one sample in the box. Returns actions (B, num, d) and log q
    (B, num), +inf outside the box.
    """
    mu, sigma = proposal_fit(particles)
    actions = proposal_draw(mu, sigma, num, generator)
    return actions, proposal_log_density(actions, mu, sigma, num)


def proposal_fit(particles: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The Gaussian part of `policy_proposal` fitted to (B, P, d) particles: mu, sigma (B, 1, d)."""
    mu = particles.mean(dim=1, keepdim=True)
    sigma = (particles.std(dim=1, keepdim=True) * PROPOSAL_WIDTH).clamp_min(PROPOSAL_MIN_STD)
    return mu, sigma


def proposal_uniform_count(num: int) -> int:
    """How many of `num` proposal samples are uniform on the box: a quarter, at least one."""
    return max(1, num // 4)


def proposal_draw(
    mu: torch.Tensor, sigma: torch.Tensor, num: int, generator: torch.Generator
) -> torch.Tensor:
    """(B, num, d) draws of the defensive mixture: the uniform ones first, then N(mu, sigma^2)."""
    batch, _, dim = mu.shape
    num_uniform = proposal_uniform_count(num)
    device = mu.device
    uniform = torch.rand(batch, num_uniform, dim, generator=generator, device=device) * 2 - 1
    normal = torch.randn(batch, num - num_uniform, dim, generator=generator, device=device)
    return torch.cat([uniform, mu + sigma * normal], dim=1)


def proposal_log_density(
    actions: torch.Tensor, mu: torch.Tensor, sigma: torch.Tensor, num: int
) -> torch.Tensor:
    """log q of (B, K, d) actions under the defensive mixture of `proposal_draw(.., num, ..)`.

    mu, sigma: (B, C, d), C Gaussian components of equal share (C = 1 for `policy_proposal`,
    one per skill for a composite's proposal, `skilltransfer.agent.compose`):

        q(a) = u 2^-d + (1 - u) (1 / C) sum_c N(a; mu_c, diag sigma_c^2),  u = uniform share,

    +inf outside the box (a sample there carries no weight).
    """
    num_uniform, dim = proposal_uniform_count(num), actions.shape[-1]
    z = (actions.unsqueeze(-2) - mu.unsqueeze(-3)) / sigma.unsqueeze(-3)  # (B, K, C, d)
    log_each = (-0.5 * z.square() - sigma.unsqueeze(-3).log() - 0.5 * math.log(2 * math.pi)).sum(-1)
    components = mu.shape[-2]
    log_gauss = torch.logsumexp(log_each, dim=-1) - math.log(components)  # (B, K)
    log_uniform = torch.full_like(log_gauss, -dim * math.log(2.0))
    log_q = torch.logaddexp(
        log_uniform + math.log(num_uniform / num),
        log_gauss + math.log((num - num_uniform) / num),
    )
    inside = (actions.abs() <= 1.0).all(-1)
    return torch.where(inside, log_q, torch.full_like(log_q, math.inf))


def schedule(config: SQLConfig, updates: int) -> tuple[float, int]:
    """(alpha, fixed SVGD particles) for the update after `updates` updates.

    Without a schedule: the configured alpha and `config.num_fixed`. With `anneal_updates`
    = N: alpha_t = alpha * (alpha_final / alpha)^(t / N) (log-linear), fixed particles
    F_t = round(F + (1 - F) t / N), both held at their final values after N updates.
    """
    if config.anneal_updates <= 0:
        return config.alpha, config.num_fixed
    frac = min(1.0, updates / config.anneal_updates)
    alpha = config.alpha * (config.alpha_final / config.alpha) ** frac
    fixed = int(round(config.num_fixed + (1 - config.num_fixed) * frac))
    return alpha, max(1, fixed)


def check_config(config: SQLConfig) -> None:
    """Values no update could run with, as ValueError (the config schema checks ranges first)."""
    if config.num_fixed >= config.svgd_particles:
        raise ValueError("kernel_update_ratio leaves no updated particles")
    if config.svgd_space not in SVGD_SPACES:
        raise ValueError(f"svgd_space={config.svgd_space}: valid are {', '.join(SVGD_SPACES)}")


def agent_state(
    modules: dict[str, nn.Module],
    optimizers: dict,
    generator: torch.Generator,
    updates: int,
) -> tuple[dict[str, torch.Tensor], dict]:
    """Everything needed to resume: flat tensors (networks, optimiser moments, RNG) plus
    JSON-able extras (optimiser hyperparameters, update count).

    Keys: `<module>/<state_dict key>`, `<optimiser>/<param index>/<slot>`, `generator`; the
    optimisers' states have torch.optim.Adam's format.
    """
    tensors: dict[str, torch.Tensor] = {}
    for name, module in modules.items():
        for key, value in module.state_dict().items():
            # clone: a snapshot must not alias live tensors that later updates change
            tensors[f"{name}/{key}"] = value.detach().cpu().clone()
    extra: dict = {"updates": updates, "param_groups": {}}
    for name, optim in optimizers.items():
        state = optim.state_dict()
        for index, slots in state["state"].items():
            for key, value in slots.items():
                tensors[f"{name}/{index}/{key}"] = torch.as_tensor(value).detach().cpu().clone()
        extra["param_groups"][name] = state["param_groups"]
    tensors["generator"] = generator.get_state()
    return tensors, extra


def with_twin_q(
    tensors: dict[str, torch.Tensor], extra: dict | None, parts: tuple[str, ...]
) -> tuple[dict[str, torch.Tensor], dict | None, tuple[str, ...]]:
    """A double-Q agent's view of a `state()`: q2's parts follow q's, and a single-Q
    checkpoint (no `q2/` tensors) starts both Qs alike (its q copied into q2)."""
    twins = {"q": "q2", "q_target": "q2_target", "q_optim": "q2_optim"}
    parts = (*parts, *(twins[p] for p in parts if p in twins))
    for base, twin in twins.items():
        if not any(k.startswith(twin + "/") for k in tensors):
            copied = {
                twin + k[len(base) :]: v for k, v in tensors.items() if k.startswith(base + "/")
            }
            tensors = {**tensors, **copied}
            if extra is not None and base in extra.get("param_groups", {}):
                groups = {**extra["param_groups"], twin: extra["param_groups"][base]}
                extra = {**extra, "param_groups": groups}
    return tensors, extra, parts


def load_agent_state(
    modules: dict[str, nn.Module],
    optimizers: dict,
    tensors: dict[str, torch.Tensor],
    extra: dict | None,
    parts: tuple[str, ...],
    device: torch.device,
) -> int | None:
    """Load the named parts of an `agent_state`; returns the saved update count when the
    optimisers were loaded (a resume), else None. Missing or mis-shaped tensors raise KeyError
    or RuntimeError (callers check specs first, so this signals a corrupt checkpoint)."""
    for name, module in modules.items():
        if name in parts:
            prefix = f"{name}/"
            own = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
            module.load_state_dict(own)  # copies in place: views of the parameters stay valid
    for name, optim in optimizers.items():
        if name not in parts:
            continue
        slots: dict[int, dict] = {}
        for key, value in tensors.items():
            head, _, rest = key.partition("/")
            if head == name:
                index, _, slot = rest.partition("/")
                value = value.to(device) if slot != "step" else value
                slots.setdefault(int(index), {})[slot] = value
        groups = (extra or {})["param_groups"][name]
        optim.load_state_dict({"state": slots, "param_groups": groups})
    if extra is None or not {"q_optim", "sampler_optim"} <= set(parts):
        return None  # weights only (a transfer): not a resume
    return int(extra["updates"])
