"""The matrix products of one SQL update, counted analytically, and their FLOPs.

A product (m, k, n) is an (m x k) by (k x n) matrix multiplication: 2 m k n FLOPs. Only these
products are counted; biases, activations, the kernel and Adam are elementwise work that the
"ceiling" (the same products timed alone with `torch.matmul`) leaves out on purpose.

For a layer with R input rows, I inputs and O outputs:

    forward              (R, I, O)
    weight gradient      (O, R, I)    grad_W = grad_out^T @ input
    input gradient       (R, O, I)    grad_in = grad_out @ W

The networks apply their first layer in two parts (see `skilltransfer.agent.fast.networks`): the
state part at the states' own rows, the action/noise part at the particles' rows. With batch B,
value particles K, fixed and updated SVGD particles F and U, observation size o, action size d
and hidden widths h_1 .. h_L, one update performs

    target Q, no grad:       state B rows, actions K rows (shared by the batch), rest B*K rows
    Q(s, a), loss:           forward at B rows; weight gradients of every layer; input
                             gradients of layers 2..L+1 (states and actions need none)
    sampler, forward:        all M = F + U particles in one pass: state B rows, noise and
                             rest B*M rows
    Q at the fixed particles forward (state B, rest B*F rows) and input gradients down to the
                             action part of the first layer (no weight gradients)
    sampler, backward:       through the U updated particles only: weight gradients of every
                             layer (the state part's after summing over the U particles, so B
                             rows); input gradients of layers 2..L+1

`update_products` lists these products; `update_flops` sums them.
"""

from __future__ import annotations

from collections.abc import Sequence

Product = tuple[int, int, int]


def _forward(
    rows_obs: int, rows_other: int, rows: int, obs: int, other: int, hidden: Sequence[int], out: int
) -> list[Product]:
    widths = [*hidden, out]
    products = [(rows_obs, obs, widths[0]), (rows_other, other, widths[0])]
    products += [(rows, widths[i], widths[i + 1]) for i in range(len(widths) - 1)]
    return products


def _weight_grads(
    rows_obs: int, rows_other: int, rows: int, obs: int, other: int, hidden: Sequence[int], out: int
) -> list[Product]:
    widths = [*hidden, out]
    products = [(widths[0], rows_obs, obs), (widths[0], rows_other, other)]
    products += [(widths[i + 1], rows, widths[i]) for i in range(len(widths) - 1)]
    return products


def _input_grads(rows: int, hidden: Sequence[int], out: int) -> list[Product]:
    """Input gradients of layers 2..L+1 (down to the first hidden activation)."""
    widths = [*hidden, out]
    return [(rows, widths[i + 1], widths[i]) for i in range(len(widths) - 1)]


def update_products(
    obs_dim: int,
    act_dim: int,
    hidden: Sequence[int],
    batch: int,
    value_particles: int,
    num_fixed: int,
    num_updated: int,
) -> dict[str, list[Product]]:
    """The products of one `SQLAgent.update`, grouped by the part of the update."""
    o, d, b = obs_dim, act_dim, batch
    bk, bf, bu = batch * value_particles, batch * num_fixed, batch * num_updated
    return {
        "target_q": _forward(b, value_particles, bk, o, d, hidden, 1),
        "q_loss": _forward(b, b, b, o, d, hidden, 1)
        + _weight_grads(b, b, b, o, d, hidden, 1)
        + _input_grads(b, hidden, 1),
        "sampler_forward": _forward(b, bf + bu, bf + bu, o, d, hidden, d),
        "q_grad_fixed": _forward(b, bf, bf, o, d, hidden, 1)
        + _input_grads(bf, hidden, 1)
        + [(bf, hidden[0], d)],  # down to the action part of the first layer
        "sampler_backward": _weight_grads(b, bu, bu, o, d, hidden, d) + _input_grads(bu, hidden, d),
    }


def flops(products: Sequence[Product]) -> int:
    return sum(2 * m * k * n for m, k, n in products)


def update_flops(**sizes: int | Sequence[int]) -> int:
    """FLOPs of one update's matrix products (`update_products`' arguments)."""
    return sum(flops(group) for group in update_products(**sizes).values())
