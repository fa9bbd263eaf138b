"""A small calibration check of the default objective's standard errors by
simulation (benchmarks/calibration.py is the full study, R = 200): replicas from
known parameters with fresh noise, refitted; z = (value - truth) / stderr must
spread about as a unit normal. With the sigma column stated, the errors are
scaled by the Birge ratio max(1, sqrt(chi^2 / 15)) (n - k = 15): z then spreads
as N(0, 1) / max(1, sqrt(chi2_15 / 15)), sd 0.95, 95 % coverage 0.96."""

import numpy as np
from conftest import C_TRUE, TRUTH, columns

import jaxpen

R = 40


def test_depth_objective_standard_errors_are_calibrated():
    z = []
    for seed in range(R):
        res = jaxpen.fit(columns(["A", "B"], noise=0.02, seed=100 + seed))
        assert res.converged
        truth = np.array([TRUTH["A"][0], TRUTH["B"][0], TRUTH["A"][1], TRUTH["B"][1], C_TRUE])
        z.append((res.values - truth) / res.stderr)
    z = np.array(z)  # (R, 5): pooled, 200 values
    assert 0.85 < z.std() < 1.3, z.std(axis=0)
    assert abs(z.mean()) < 0.25, z.mean(axis=0)
    assert 0.88 <= np.mean(np.abs(z) < 1.96) <= 0.99
