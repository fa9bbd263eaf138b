"""A small calibration check of the default objective's standard errors by
simulation (benchmarks/calibration.py is the full study, R = 200): replicas from
known parameters with fresh noise, refitted; z = (value - truth) / stderr must
spread about as a unit normal. With the sigma column stated, the errors are
scaled by the Birge ratio max(1, sqrt(chi^2 / 15)) (n - k = 15): z then spreads
as N(0, 1) / max(1, sqrt(chi2_15 / 15)), sd 0.95, 95 % coverage 0.96. The
acceptance bands are that mixture's sampling distributions for R replicas, at a
1e-3 chance in all that a correct fit fails the test."""

import numpy as np
import pytest
from conftest import C_TRUE, TRUTH, columns
from scipy import integrate, stats

import jaxpen

R = 40
DOF = 15  # n - k: 20 drops, 5 parameters
ALPHA = 1e-3  # the chance that correct standard errors fail the test: a third to each of its three checks


def birge_mixture(dof):
    """E B^-2, E B^-4 and P(|z| < 1.96) for z = N(0, 1) / B, B = max(1, sqrt(X / dof)),
    X ~ chi2_dof independent of N (the residuals' chi^2 is independent of the
    estimates, exactly so in a linear model). E B^-2m = P(X < dof) + dof^m E[X^-m;
    X > dof], and x^-m times chi2_dof's density is chi2_(dof - 2m)'s over
    (dof - 2)...(dof - 2m)."""
    chi2 = stats.chi2
    b2 = chi2.cdf(dof, dof) + dof / (dof - 2) * chi2.sf(dof, dof - 2)
    b4 = chi2.cdf(dof, dof) + dof**2 / ((dof - 2) * (dof - 4)) * chi2.sf(dof, dof - 4)
    inside = lambda x: (2 * stats.norm.cdf(1.96 * np.sqrt(x / dof)) - 1) * chi2.pdf(x, dof)
    cover = chi2.cdf(dof, dof) * (2 * stats.norm.cdf(1.96) - 1) + integrate.quad(inside, dof, np.inf)[0]
    return b2, b4, cover


@pytest.mark.slow  # a simulation study: 40 refits
def test_depth_objective_standard_errors_are_calibrated():
    z, corr = [], []
    for seed in range(R):
        res = jaxpen.fit(columns(["A", "B"], noise=0.02, seed=100 + seed))
        assert res.converged
        truth = np.array([TRUTH["A"][0], TRUTH["B"][0], TRUTH["A"][1], TRUTH["B"][1], C_TRUE])
        z.append((res.values - truth) / res.stderr)
        corr.append(res.correlation)
    z = np.array(z)  # (R, k): a replica's k values share its data and its B, so they are correlated
    k = z.shape[1]
    P = np.mean(corr, axis=0)  # their correlation, from the fits (Kv, Kz0 of a group: -0.77, -0.73)
    b2, b4, cover = birge_mixture(DOF)  # sd sqrt(b2) = 0.950, coverage 0.960
    a = ALPHA / 3
    # mean square of the R k values about 0 (the truth): a replica's sum of z^2, (N'N) / B^2 with
    # N ~ N(0, P), has mean k b2 and variance b4 (k^2 + 2 tr P^2) - (k b2)^2; as a scaled chi^2 of
    # those two moments (Satterthwaite: nu = 121 here, not R k = 200), mean z^2 ~ b2 chi2_nu / nu
    nu = 2 * R * (k * b2) ** 2 / (b4 * (k**2 + 2 * np.trace(P @ P)) - (k * b2) ** 2)
    lo, hi = np.sqrt(b2 * stats.chi2.ppf([a / 2, 1 - a / 2], nu) / nu)  # 0.74, 1.17
    rms = np.sqrt(np.mean(z**2))
    assert lo < rms < hi, (lo, rms, hi, z.std(axis=0))
    # mean of the R k values: normal, variance b2 1'P1 / (R k^2) (0.049^2), so within 0.18
    bound = stats.norm.isf(a / 2) * np.sqrt(b2 * P.sum() / (R * k**2))
    assert abs(z.mean()) < bound, (z.mean(axis=0), bound)
    # the 95 % intervals that cover the truth, per parameter: binomial(R, 0.960) over independent
    # replicas, Bonferroni over the k parameters: 32 to 40 of 40
    n_lo, n_hi = stats.binom.ppf(a / (2 * k), R, cover), stats.binom.isf(a / (2 * k), R, cover)
    covered = np.sum(np.abs(z) < 1.96, axis=0)
    assert np.all((n_lo <= covered) & (covered <= n_hi)), (covered, n_lo, n_hi)
