"""Is `torch.compile` of the SQL networks faster than eager here? (It was not: see
docs/performance.md; the agent has no compile path because of this measurement.)

    .venv/bin/python benchmarks/compile_check.py [--threads 1] [--mode default]

Compiles the forward pass of the Q network, its target and the sampler (`_PairMLP.body`, the
whole of each network; autograd's backward is compiled with it by AOTAutograd), then times
`agent.update` for the eager and the compiled agent, interleaved, best of 7 x 100 updates.
The optimiser steps and `autograd.grad` stay eager (they break the graph). Prints one JSON line.

The figure in docs/performance.md is from the autograd agent (28eb55a and before). Since the
backward passes are written by hand (0bba6b5), the update calls `traced` directly and only its
forward-only passes (the target Q, the fixed particles) go through `body`; for the original
comparison run this script from a worktree of 28eb55a.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from skilltransfer.agent import SQLConfig, make_agent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--mode", default="default", help="torch.compile mode")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    obs_dim, act_dim, batch_size = 17, 6, 128  # cheetah_run
    batch = {
        "obs": torch.randn(batch_size, obs_dim),
        "action": torch.rand(batch_size, act_dim) * 2 - 1,
        "reward": torch.randn(batch_size),
        "next_obs": torch.randn(batch_size, obs_dim),
        "discount": torch.ones(batch_size),
    }
    eager = make_agent(obs_dim, act_dim, SQLConfig(), seed=0)
    compiled = make_agent(obs_dim, act_dim, SQLConfig(), seed=0)
    start = time.perf_counter()
    for net in (compiled.q, compiled.q_target, compiled.sampler):
        net.body = torch.compile(net.body, mode=args.mode, dynamic=False)
    for _ in range(3):
        compiled.update(batch)
    compile_s = time.perf_counter() - start

    def best_ms(agent) -> float:
        times = []
        for _ in range(7):
            start = time.perf_counter()
            for _ in range(100):
                agent.update(batch)
            times.append((time.perf_counter() - start) / 100 * 1e3)
        return min(times)

    for agent in (eager, compiled):
        best_ms(agent)  # warm up
    result = {"threads": args.threads, "mode": args.mode, "compile_s": compile_s}
    result["eager_ms"], result["compiled_ms"] = best_ms(eager), best_ms(compiled)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
