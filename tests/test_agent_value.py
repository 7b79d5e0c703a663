"""The importance-sampled soft value against the exact log-integral over the action box."""

import math

import numpy as np
import pytest
import torch

from skilltransfer.agent.common import soft_value


def exact_soft_value(c: float, centre: np.ndarray, alpha: float) -> float:
    """alpha log int_{[-1,1]^d} exp(-c ||a - m||^2 / alpha) da, a product of 1-D erf integrals."""
    s = math.sqrt(c / alpha)
    log_integral = 0.0
    for m in centre:
        one_d = math.sqrt(math.pi) / (2 * s) * (math.erf(s * (1 - m)) - math.erf(s * (-1 - m)))
        log_integral += math.log(one_d)
    return alpha * log_integral


@pytest.mark.parametrize("dim", [1, 2])
@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_soft_value_matches_exact_integral_and_error_shrinks(dim, alpha):
    c, centre = 2.0, np.array([0.3, -0.2][:dim])
    exact = exact_soft_value(c, centre, alpha)
    generator = torch.Generator().manual_seed(0)
    errors = []
    for num in (16, 256, 4096):
        trials = []
        for _ in range(200):
            a = torch.rand(num, dim, generator=generator, dtype=torch.float64) * 2 - 1
            q = -c * ((a - torch.as_tensor(centre)) ** 2).sum(-1)
            trials.append(float(soft_value(q, alpha, dim)))
        errors.append(np.sqrt(np.mean((np.array(trials) - exact) ** 2)))
    assert errors[2] < 0.02 * max(1.0, abs(exact))
    assert errors[0] > errors[1] > errors[2]
    # Monte-Carlo error falls roughly as 1/sqrt(K): 16x the samples, ~4x smaller.
    assert errors[1] / errors[2] > 2.5


def test_soft_value_of_constant_q_is_q_plus_log_volume():
    q = torch.full((3, 16), 1.5)
    v = soft_value(q, alpha=2.0, act_dim=3)
    torch.testing.assert_close(v, torch.full((3,), 1.5 + 2.0 * 3 * math.log(2.0)))
