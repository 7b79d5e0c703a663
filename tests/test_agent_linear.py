"""The CPU products through oneDNN give the values of plain PyTorch ops."""

import pytest
import torch

from skilltransfer.agent.config import SQLConfig
from skilltransfer.agent.fast import linear as layers
from skilltransfer.agent.fast.agent import FastSQLAgent

needs_onednn = pytest.mark.skipif(
    not layers._onednn_works(), reason="this PyTorch has no usable oneDNN linear op"
)


@pytest.fixture()
def backend():
    """Restore the process-wide backend after a test switches it."""
    before = layers.cpu_backend()
    yield layers.set_cpu_backend
    layers.set_cpu_backend(before)


def products(backend_name, relu, transposed_weight, rows, set_backend):
    set_backend(backend_name)
    generator = torch.Generator().manual_seed(0)
    x = torch.randn(rows, 64, generator=generator)
    weight = torch.randn(128, 64, generator=generator)
    if transposed_weight:
        weight = weight.t().contiguous().t()
    bias = torch.randn(128, generator=generator)
    upstream = torch.randn(rows, 128, generator=generator)
    grad_weight = torch.empty(64, 128).t()  # a non-contiguous destination, like a split's
    layers.weight_gradient(upstream, x, grad_weight)
    return [
        layers.linear(x, weight, bias, relu=relu),
        layers.linear(upstream, weight.t()),
        grad_weight,
    ]


@needs_onednn
@pytest.mark.parametrize("relu", [False, True])
@pytest.mark.parametrize("transposed_weight", [False, True])
# 64 rows: 2^19 multiply-adds, oneDNN's smallest products; 700: its weight-gradient path too
@pytest.mark.parametrize("rows", [64, 700])
def test_onednn_products_match_plain_ops(relu, transposed_weight, rows, backend):
    ours = products("onednn", relu, transposed_weight, rows, backend)
    plain = products("blas", relu, transposed_weight, rows, backend)
    for a, b in zip(ours, plain, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-4)


def test_blas_products_are_the_definitions(backend):
    backend("blas")
    x, weight, bias, grad = torch.randn(9, 5), torch.randn(4, 5), torch.randn(4), torch.randn(9, 4)
    torch.testing.assert_close(
        layers.linear(x, weight, bias, relu=True), torch.relu(x @ weight.T + bias)
    )
    out = torch.empty(4, 5)
    layers.weight_gradient(grad, x, out)
    torch.testing.assert_close(out, grad.T @ x)


def test_update_agrees_across_backends(backend):
    """One update on either backend gives the same losses (to float32 rounding)."""
    batch = {
        "obs": torch.randn(16, 3),
        "action": torch.rand(16, 2) * 2 - 1,
        "reward": torch.randn(16),
        "next_obs": torch.randn(16, 3),
        "discount": torch.ones(16),
    }
    results = {}
    for name in ("blas", "onednn") if layers._onednn_works() else ("blas",):
        backend(name)
        agent = FastSQLAgent(3, 2, SQLConfig(batch_size=16), seed=0)
        results[name] = [agent.update(batch) for _ in range(3)]
    for losses in results.values():
        for mine, reference in zip(losses, results["blas"], strict=True):
            for key in mine:
                torch.testing.assert_close(mine[key], reference[key], rtol=1e-4, atol=1e-5)


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="valid: onednn, blas"):
        layers.set_cpu_backend("mkl")
