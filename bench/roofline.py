"""How far a kernel runs from this core's flop bound.

The bound is measured, not taken from a data sheet: the rate of a large
double-precision matrix product on one BLAS thread (``bench/_setup.py`` pins
it), the best this core reaches with its vector units. A kernel's line states
its counted flops per unit of work, its time per unit, the rate that makes, and
that rate as a share of the bound.
"""

from __future__ import annotations

import time

import _setup  # noqa: F401  (one BLAS thread, before numpy)
import numpy as np


def dense_peak_gflops(n: int = 1024, repeats: int = 5) -> float:
    """Best GFLOP/s of an ``n`` x ``n`` float64 matrix product on one thread."""
    if n < 64 or repeats < 1:
        raise ValueError(
            f"dense_peak_gflops: expected n >= 64 and repeats >= 1, got n={n}, repeats={repeats}"
        )
    rng = np.random.default_rng(0)
    a = rng.standard_normal((n, n))
    b = rng.standard_normal((n, n))
    a @ b  # warm the BLAS and the caches
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2.0 * n**3 / best / 1e9


def roofline_line(
    kernel: str, flops_per_unit: float, seconds_per_unit: float, unit: str, peak_gflops: float
) -> str:
    """One Markdown bullet: flops counted, time, achieved rate and its share of the bound."""
    if flops_per_unit <= 0 or seconds_per_unit <= 0 or peak_gflops <= 0:
        raise ValueError(
            "roofline_line: expected positive flops, time and peak, got "
            f"{flops_per_unit}, {seconds_per_unit}, {peak_gflops}"
        )
    rate = flops_per_unit / seconds_per_unit / 1e9
    bound_ns = flops_per_unit / peak_gflops
    return (
        f"- {kernel}: {flops_per_unit:,.0f} flops per {unit} (counted), "
        f"{seconds_per_unit * 1e9:,.1f} ns per {unit} = {rate:.2f} GFLOP/s, "
        f"{100 * rate / peak_gflops:.0f} % of this core's measured bound of "
        f"{peak_gflops:.1f} GFLOP/s "
        f"(one-thread float64 matrix product; at the bound: {bound_ns:.1f} ns per {unit})."
    )


if __name__ == "__main__":
    print(f"dense float64 peak on one thread: {dense_peak_gflops():.1f} GFLOP/s")
