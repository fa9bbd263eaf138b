"""The published laws that `compare` sets beside the ODE's: their depth against
scipy's root finder, their fits recovering the parameters that made noise-free data,
and their rows in a comparison."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import jaxpen
from jaxpen._inference.objective import prepare
from jaxpen._studies.baselines import LAWS, _log_depth, fit_law


def _root(K, alpha, h):
    """delta = K (h + delta)^alpha by bracketing (scipy), the oracle."""
    return brentq(lambda x: x - K * (h + x) ** alpha, 1e-300, 1e6, xtol=1e-300, rtol=1e-15, maxiter=500)


def test_the_depth_solves_its_implicit_law_as_scipys_root_finder_does():
    rng = np.random.default_rng(1)
    K, alpha, h = rng.uniform(0.05, 2.0, 50), rng.uniform(0.05, 0.9, 50), np.append(0.0, rng.uniform(0, 3, 49))
    got = np.exp(np.asarray(_log_depth(np.log(K), alpha, h)))
    want = np.array([_root(*a) for a in zip(K, alpha, h)])
    np.testing.assert_allclose(got, want, rtol=1e-13)


def _drops():
    """Both beds of the shipped example's kinds, spinning and not (SI units)."""
    spheres_in_beds = ((0.02, 14920.0, 2500.0, 0.6), (0.08, 1150.0, 2500.0, 0.6), (0.015, 7865.0, 2600.0, 0.554))
    rows = [(d, rho, rho_g, phi, h, w) for d, rho, rho_g, phi in spheres_in_beds
            for h in (0.01, 0.05, 0.2, 0.4) for w in (0.0, 5.0, 10.0)]
    return {k: np.array(v) for k, v in zip(("d", "rho", "rho_g", "phi", "h", "omega"), zip(*rows))}


@pytest.mark.parametrize("name, truth", [("power law (paper)", {"A": 0.42, "alpha": 0.37, "B": 0.05}),
                                         ("Uehara et al. 2003", {"mu": 0.45})])
def test_a_law_fitted_to_its_own_noise_free_depths_returns_its_parameters(name, truth):
    c = _drops()
    nu = c["omega"] * c["d"] / np.sqrt(2 * 9.81 * c["h"])
    if name.startswith("power"):  # delta0 = A L^(1 - alpha) (h + delta0)^alpha, times 1 + B nu
        L = math.pi / 6 * c["rho"] * c["d"] / (c["rho_g"] * c["phi"])
        K, alpha, factor = truth["A"] * L ** (1 - truth["alpha"]), np.full(len(L), truth["alpha"]), 1 + truth["B"] * nu
    else:  # Uehara et al.: delta = (0.14 / mu) (rho / (rho_g phi))^(1/2) d^(2/3) (h + delta)^(1/3)
        K = 0.14 / truth["mu"] * np.sqrt(c["rho"] / (c["rho_g"] * c["phi"])) * c["d"] ** (2 / 3)
        alpha, factor = np.full(len(K), 1 / 3), 1.0
    c["delta"] = np.array([_root(*a) for a in zip(K, alpha, c["h"])]) * factor
    problem = prepare(jaxpen.Dataset.from_columns(c), "linear", False, "depths")
    p, ok = fit_law(name, problem)
    got = LAWS[name][3](p)
    assert ok and got == pytest.approx(truth, rel=1e-8)
