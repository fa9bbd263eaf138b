"""A fit's cost is linear in the number of drops: preparing a data set of 10^5
drops, with the shared references of thousands of configurations, allocates memory
in proportion to n (nothing n x n), measured by tracemalloc without running a fit."""

import tracemalloc

import numpy as np

import jaxpen
from jaxpen._inference.objective import prepare


def drops(n, seed=0):
    """n drops of one bed: 30 % without spin, over 50 heights x 5 spheres, and spins."""
    rng = np.random.default_rng(seed)
    d = rng.choice([0.01, 0.015, 0.02, 0.025, 0.03], n)
    h = rng.choice(np.geomspace(0.01, 0.5, 50), n)
    w = np.where(rng.random(n) < 0.3, 0.0, rng.choice(np.linspace(1.0, 10.0, 20), n))
    cols = dict(d=d, rho=np.full(n, 8000.0), rho_g=np.full(n, 2500.0), phi=np.full(n, 0.6), h=h, omega=w)
    cols["delta"] = 0.05 * (h / 0.1) ** 0.3 * np.exp(0.01 * rng.standard_normal(n))  # any positive depths
    cols["sigma"] = 0.01 * cols["delta"]
    return jaxpen.Dataset.from_columns(cols)


def peak_bytes(ds, objective):
    tracemalloc.start()
    try:
        problem = prepare(ds, "linear", False, objective)
        problem.log_ratio_sigma, problem.ref_mean(problem.rel)  # the reference sums, as the fit reads them
        return tracemalloc.get_traced_memory()[1], problem
    finally:
        tracemalloc.stop()


def test_prepare_is_linear_in_the_number_of_drops():
    for objective in ("depths", "ratios"):
        small, big = drops(50_000), drops(200_000)
        p_small, _ = peak_bytes(small, objective)
        p_big, problem = peak_bytes(big, objective)
        n = big.n
        assert problem.has_ref.sum() > 0.5 * n and problem.is_ref.sum() > 0.2 * n  # references shared widely
        assert p_big < 250 * n, (objective, p_big / n)  # bytes per drop (about 110): a dozen (n,) arrays
        assert p_big / p_small < 4.0 * 1.25, objective  # four times the drops, about four times the memory
