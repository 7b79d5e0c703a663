"""Would a batched two-Q ensemble speed up clipped double Q on this CPU? The products alone.

    .venv/bin/python benchmarks/ensemble_products.py [--threads 1] [--reps 7]

Clipped double Q runs every Q product twice, once per network. A batched ensemble (the two
networks' weights stacked, one batched product per layer) does the same arithmetic in one call
per layer instead of two. This times, at the cheetah defaults' shapes (hidden 128; rows: the
TD batch 128, the SVGD driving term's F * B = 1024, the soft value's B * K = 2048), the two
ways side by side in CPU time, interleaved, median of `--reps`:

* `two calls`: each network's (rows, 128) x (128, 128) layer as the fast path does it now
  (skilltransfer.agent.fast.linear.linear: oneDNN where it pays, else MKL);
* `batched`: one torch.baddbmm over the stacked (2, rows, 128) x (2, 128, 128).

A ratio near 1 means stacking saves nothing here: the products cost the same either way and
the per-call overhead they would save is small against them (docs/performance.md). Prints
one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch

from skilltransfer.agent.fast.linear import linear

HIDDEN = 128
ROWS = (128, 1024, 2048)


def cpu_us(fn, calls: int) -> float:
    start = time.process_time()
    for _ in range(calls):
        fn()
    return (time.process_time() - start) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--reps", type=int, default=7)
    parser.add_argument("--calls", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    g = torch.Generator().manual_seed(0)
    result: dict = {"threads": args.threads, "hidden": HIDDEN, "rows": {}}
    for rows in ROWS:
        x = torch.randn(rows, HIDDEN, generator=g)
        weights = [torch.randn(HIDDEN, HIDDEN, generator=g) for _ in range(2)]
        biases = [torch.randn(HIDDEN, generator=g) for _ in range(2)]
        stacked_x = torch.stack([x, x])
        stacked_w = torch.stack(weights).transpose(1, 2)  # (2, in, out)
        stacked_b = torch.stack(biases).unsqueeze(1)

        def two_calls(x=x, weights=weights, biases=biases):
            for w, b in zip(weights, biases):
                linear(x, w, b, relu=True)

        def batched(b=stacked_b, x=stacked_x, w=stacked_w):
            torch.baddbmm(b, x, w).relu_()

        for fn in (two_calls, batched):  # warm-up: kernels, allocator
            cpu_us(fn, 20)
        times: dict[str, list[float]] = {"two_calls": [], "batched": []}
        for _ in range(args.reps):
            times["two_calls"].append(cpu_us(two_calls, args.calls))
            times["batched"].append(cpu_us(batched, args.calls))
        two, one = statistics.median(times["two_calls"]), statistics.median(times["batched"])
        result["rows"][str(rows)] = {
            "two_calls_us": round(two, 1),
            "batched_us": round(one, 1),
            "two_calls_over_batched": round(two / one, 3),
        }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
