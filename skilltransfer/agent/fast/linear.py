"""The matrix products of the networks' layers, with the CPU's fastest fp32 kernels.

Two products serve every layer (`skilltransfer.agent.fast.networks` writes the backward pass by
hand from them):

    linear(x, W, b)          y = [relu](x W^T + b)       forward, and input gradients g W
    weight_gradient(g, x)    dW = g^T x                  weight gradients

Why not just `torch.mm`. PyTorch's CPU `mm`/`addmm` call MKL's sgemm. On the AMD EPYC (Zen 5)
machine of docs/performance.md MKL runs a generic path at ~95 GFLOP/s per core, while oneDNN,
which PyTorch also ships (`torch.backends.mkldnn`), runs its AVX-512 kernels at ~205 GFLOP/s for
the same fp32 products (same IEEE fp32 arithmetic: the error against a float64 reference is the
same). So on the CPU both products go through oneDNN's `mkldnn::_linear_pointwise` (the op
PyTorch's own compiler uses for CPU linear layers), with the ReLU fused into the forward one.

oneDNN wants its source rows contiguous. For the weight gradient that source is g^T, a reduction
over the rows: with g^T copied to contiguous memory first, oneDNN computes g^T x for 1024 rows
about twice as fast as MKL on g^T as a view. Below 512 rows the copy does not pay and
`torch.mm` does the product. (Timings: docs/performance.md, "Numbers behind comments".)

`_linear_pointwise` is an internal op: `cpu_backend()` checks it exists and agrees with
`torch.addmm` on a small product before using it, and `set_cpu_backend("blas")` switches back
to plain PyTorch ops (for comparison, or on a PyTorch without the op). Other devices always
use plain PyTorch ops.
"""

from __future__ import annotations

import torch

_BACKENDS = ("onednn", "blas")
_backend: str | None = None  # resolved on first use
_MIN_ROWS_ONEDNN_WEIGHT_GRADIENT = 512
_MIN_MACS_ONEDNN = 2**19


def _onednn_works() -> bool:
    """The op exists, runs, and matches torch.addmm on a small product (including strides)."""
    try:
        op = torch.ops.mkldnn._linear_pointwise
        if not torch.backends.mkldnn.is_available():
            return False
        generator = torch.Generator().manual_seed(0)
        x = torch.randn(37, 19, generator=generator)
        weight = torch.randn(5, 19, generator=generator)
        strided = torch.randn(19, 5, generator=generator).t()  # (5, 19), column-major
        bias = torch.randn(5, generator=generator)
        with torch.no_grad():
            fused = op(x, weight, bias, "relu", [], "")
            plain = op(x.t().contiguous().t(), strided, None, "none", [], "")
        return torch.allclose(
            fused, torch.relu(torch.addmm(bias, x, weight.t())), rtol=1e-5, atol=1e-5
        ) and torch.allclose(plain, x @ strided.t(), rtol=1e-5, atol=1e-5)
    except (AttributeError, RuntimeError):
        return False


def cpu_backend() -> str:
    """ "onednn" or "blas": what CPU layers use (oneDNN when it is available and sound)."""
    global _backend
    if _backend is None:
        _backend = "onednn" if _onednn_works() else "blas"
    return _backend


def set_cpu_backend(name: str) -> None:
    """Choose the CPU product: "onednn" (default where it works) or "blas" (torch.mm)."""
    global _backend
    if name not in _BACKENDS:
        raise ValueError(f"unknown CPU matmul backend {name!r}; valid: {', '.join(_BACKENDS)}")
    if name == "onednn" and not _onednn_works():
        raise RuntimeError("oneDNN's linear op is not available in this PyTorch build")
    _backend = name


def _onednn_ok(x: torch.Tensor, weight: torch.Tensor) -> bool:
    """Whether oneDNN should do x @ weight^T.

    * Only products of at least 2^19 multiply-adds: a oneDNN call has a fixed overhead several
      times `addmm`'s, so smaller ones are faster with MKL; from (128, 128) x (128, 128) on,
      oneDNN wins (the measured pairs are in docs/performance.md).
    * Only weights that are contiguous or transposed-contiguous: for another layout (a column
      slice of the first layer's weight) it rebuilds its kernel on every call (milliseconds).
    """
    rows, inputs = x.shape
    outputs = weight.shape[0]
    return (
        rows * inputs * outputs >= _MIN_MACS_ONEDNN
        and x.device.type == "cpu"
        and (_backend or cpu_backend()) == "onednn"
        and weight.stride() in ((inputs, 1), (1, outputs))  # contiguous or transposed-contiguous
    )


def linear(
    x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None = None, relu: bool = False
) -> torch.Tensor:
    """[relu](x @ weight^T + bias) for a 2-D x; weight may be a strided view (a split or W^T).

    No autograd: the networks' gradients are written by hand from this and `weight_gradient`.
    """
    if _onednn_ok(x, weight):
        return torch.ops.mkldnn._linear_pointwise(
            x, weight, bias, "relu" if relu else "none", [], ""
        )
    out = torch.mm(x, weight.t()) if bias is None else torch.addmm(bias, x, weight.t())
    return torch.relu_(out) if relu else out


def weight_gradient(grad: torch.Tensor, x: torch.Tensor, out: torch.Tensor) -> None:
    """out = grad^T @ x: the gradient of a layer's weight from its output gradient (R, O) and
    input (R, I), written into `out` (O, I), which may be a view (of a flat gradient vector)."""
    grad_t, x_t = grad.t(), x.t()
    if grad.shape[0] >= _MIN_ROWS_ONEDNN_WEIGHT_GRADIENT and _onednn_ok(grad_t, x_t):
        out.copy_(linear(grad_t.contiguous(), x_t))
    elif out.is_contiguous():
        torch.mm(grad_t, x, out=out)
    else:
        out.copy_(torch.mm(grad_t, x))
