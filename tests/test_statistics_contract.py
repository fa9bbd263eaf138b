"""The statistics contract: errors scaled by the Birge ratio (up, never down), an
optimiser that never claims convergence it did not reach nor keeps a worse point,
a profile that refits an optimum it finds below the fit's, a bootstrap that
converges its refits or warns, and the warnings a careful physicist gives, each
on data made for it and silent on the shipped data and the well-posed test sets.
Oracles: SciPy's distributions, numpy's least squares, simulation with tolerances
from the replica counts."""

import dataclasses
import math

import numpy as np
import pytest
from conftest import columns
from scipy import stats

import jaxpen
from jaxpen._fit.profile import threshold
from jaxpen._inference.levenberg_marquardt import GRAD_TOL, levenberg_marquardt
from jaxpen._inference.objective import Evaluator
from jaxpen._inference.optimize import _lbfgs
from jaxpen._inference.special import chi2_cdf, f_1_sf
from jaxpen._inference.stats import curvature_pvalue, noise_scale

CURVATURE = "the linear law misfits the spin dependence"
OVERSTATED = "the sigma column looks overstated"
NOT_ZERO = "is not distinguishable from zero"


def test_distribution_functions_match_scipy():
    for k in (1, 2, 5, 15, 88, 300):
        for x in (0.01, 0.5, 3.0, 15.0, 88.0, 400.0):
            assert chi2_cdf(x, k) == pytest.approx(stats.chi2.cdf(x, k), rel=1e-11, abs=1e-300)
    for m in (1, 3, 14, 88, 1000):
        for x in (0.0, 0.3, 4.0, 11.0, 60.0):
            assert f_1_sf(x, m) == pytest.approx(stats.f.sf(x, 1, m), rel=1e-10)


def _without_sigma(cols):
    return {k: v for k, v in cols.items() if k != "sigma"}


def _stated(cols, factor):
    """The columns with the sigma column `factor` times the noise the depths carry."""
    return {**cols, "sigma": factor * cols["sigma"]}


def _pvalue(res, s2=None):
    """The curvature score test's p-value of a fit (s2: its noise scale by default)."""
    problem, L = res.problem, res.layout
    theta = L.to_internal(res.values)
    e = Evaluator(problem, np.ones(problem.ds.n), L.free)(theta)
    s2 = noise_scale(res.loss, res.n_points, res.n_params, res.weighted) if s2 is None else s2
    return curvature_pvalue(problem, e, theta, L.free, res.n_points, s2)


# ---- the Birge ratio --------------------------------------------------------------

@pytest.mark.parametrize("factor", [4.0, 0.5])
def test_stated_errors_are_scaled_up_never_down(factor):
    """A constant relative sigma s0 changes the weighted residuals by 1/s0 and not
    the optimum, so the weighted covariance is max(s0^2, s_u^2) (J_u^T J_u)^-1,
    s_u^2 = RSS_u / (n - k) that of the unweighted fit: the stderr ratio is
    max(1, s0 / s_u) (the Birge ratio), exactly. factor 4: sigmas overstated (a
    reduced chi^2 of ~1/16: kept, with a warning whose p is SciPy's); 0.5:
    understated (scaled up by sqrt(reduced chi^2), the misfit warning)."""
    cols = _stated(columns(["A", "B"], noise=0.01, seed=3), factor)
    weighted, bare = jaxpen.fit(cols), jaxpen.fit(_without_sigma(cols))
    np.testing.assert_allclose(weighted.values, bare.values, rtol=1e-8)
    dof = weighted.n_points - weighted.n_params
    s_u = math.sqrt(bare.loss / dof)
    ratio = max(1.0, 0.01 * factor / s_u)
    np.testing.assert_allclose(weighted.stderr / bare.stderr, ratio, rtol=1e-6)
    assert weighted.reduced_chi2 == pytest.approx((s_u / (0.01 * factor)) ** 2, rel=1e-6)
    for level in (0.68, 0.95):  # the profile's threshold carries the same scale
        thr, method = threshold(weighted, level)
        assert method == "chi2"
        assert thr == pytest.approx(max(1.0, weighted.reduced_chi2) * stats.chi2.ppf(level, 1), rel=1e-12)
        thr, method = threshold(bare, level)
        assert method == "F" and thr == pytest.approx(s_u**2 * stats.f.ppf(level, 1, dof), rel=1e-10)
    low = stats.chi2.cdf(weighted.loss, dof)
    over = [w for w in weighted.warnings if OVERSTATED in w]
    misfit = [w for w in weighted.warnings if "within their stated errors" in w]
    if factor > 1:
        assert low < 1e-3 and len(over) == 1 and f"= {low:.2g}" in over[0] and not misfit
        assert "not scaled down" in over[0] and f"reduced chi^2 {weighted.reduced_chi2:.3g}" in over[0]
    else:
        assert stats.chi2.sf(weighted.loss, dof) < 1e-3 and not over and len(misfit) == 1
        assert f"Birge ratio sqrt(reduced chi^2) = {math.sqrt(weighted.reduced_chi2):.3g}" in misfit[0]
    assert not [w for w in bare.warnings if OVERSTATED in w or "stated errors" in w]


def test_profile_interval_of_overstated_sigmas_keeps_the_stated_scale():
    """With sigmas 4x the noise, the 95 % profile interval of C is where the refitted
    loss (SciPy's least_squares, test_profile's oracle) rises by chi2_1(0.95)
    itself, not by reduced chi^2 times it."""
    from test_profile import _refit_loss

    res = jaxpen.fit(_stated(columns(["A", "B"], noise=0.01, seed=3), 4.0))
    assert res.reduced_chi2 < 1
    p = res.profile("C", level=0.95)
    assert p.threshold == pytest.approx(stats.chi2.ppf(0.95, 1), rel=1e-12) and p.warnings == ()
    for end in (p.interval.low, p.interval.high):
        # the ends are bracketed until a refit's rise is within _RISE_TOL = 1 % of
        # the threshold, then interpolated in the root of the rise: 2e-3 of it
        assert _refit_loss(res, "C", end) - res.loss == pytest.approx(p.threshold, rel=2e-3)


# ---- the optimiser ------------------------------------------------------------------

class FakeEvaluator:
    """The evaluator interface the optimisers read (free, loss, grad, and a call
    setting r and J), on made-up residuals r(x) and Jacobian J(x) of x = theta;
    grad: a made-up gradient in place of 2 J^T r."""

    def __init__(self, r, J, grad=None, loss=None):
        self._r, self._J, self._grad, self._loss = r, J, grad, loss
        self.free = None

    def __call__(self, theta):
        self.r, self.J = np.asarray(self._r(theta), float), np.asarray(self._J(theta), float)
        return self

    def loss(self, theta):
        if self._loss is not None:
            return self._loss(theta)
        r = np.asarray(self._r(theta), float)
        return float(r @ r) if np.all(np.isfinite(r)) else math.inf

    def grad(self, theta):
        return self._grad(theta) if self._grad else 2.0 * self(theta).J.T @ self(theta).r


def _fake(free, **kw):
    ev = FakeEvaluator(**kw)
    ev.free = np.ones(free, bool)
    return ev


def test_levenberg_marquardt_solves_a_linear_problem_to_numpys_least_squares():
    rng = np.random.default_rng(0)
    A, b = rng.standard_normal((7, 3)), rng.standard_normal(7)
    ev = _fake(3, r=lambda x: A @ x - b, J=lambda x: A)
    x, _, ok = levenberg_marquardt(ev, np.zeros(3))
    assert ok
    np.testing.assert_allclose(x, np.linalg.lstsq(A, b, rcond=None)[0], rtol=1e-10)


def test_levenberg_marquardt_that_cannot_step_is_stuck_not_converged():
    """A Jacobian of the wrong sign: every Gauss-Newton step raises the loss, the
    damping rises past 1e16 (or the loss can no longer judge a step), and the
    gradient is far from 0: not converged, and the start is kept."""
    ev = _fake(1, r=lambda x: x - 1.0, J=lambda x: -np.ones((1, 1)))
    x0 = np.array([3.0])
    x, _, ok = levenberg_marquardt(ev, x0)
    assert not ok and np.array_equal(x, x0)
    assert np.linalg.norm(2.0 * (x0 - 1.0)) > GRAD_TOL * (1.0 + ev.loss(x0))


@pytest.mark.parametrize("factor", [0.5, 0.99, 1.01, 1.5])
def test_levenberg_marquardt_below_the_losss_rounding_steps_only_where_the_gradient_falls(factor):
    """Residuals (1, x - c) at x = c + 1e-8: the loss 1 + 1e-16 rounds to 1, so no
    step can lower it, and the gradient judges the step: taken where the
    (made-up) gradient at the trial point is `factor` < 1 of the start's, refused
    where it is larger."""
    c, x0 = 0.3, np.array([0.3 + 1e-8])
    start_grad = 2.0 * (x0 - c)
    ev = _fake(1, r=lambda x: np.array([1.0, x[0] - c]), J=lambda x: np.array([[0.0], [1.0]]),
               grad=lambda x: start_grad if np.array_equal(x, x0) else factor * start_grad)
    assert ev.loss(x0) == 1.0
    x, _, ok = levenberg_marquardt(ev, x0)
    assert ok  # |grad| = 2e-8: stationary
    assert np.array_equal(x, x0) == (factor > 1.0)
    if factor < 1.0:
        assert abs(x[0] - c) < 1e-9


def _decay_problem():
    """Residuals of y = a exp(-b t) to noisy data, x = (a, b): (r(x), J(x), data)."""
    t = np.linspace(0.0, 4.0, 12)
    y = 2.0 * np.exp(-0.7 * t) + 0.01 * np.random.default_rng(1).standard_normal(t.size)

    def r(x, xp=np):
        return x[0] * xp.exp(-x[1] * t) - y

    def J(x, xp=np):
        e = xp.exp(-x[1] * t)
        return xp.stack([e, -x[0] * t * e], axis=1)

    return r, J


def test_levenberg_marquardt_steps_alike_in_numpy_and_jax_to_scipys_optimum():
    """The one step, run on the host (numpy) and scanned under jit (jax.numpy, as
    the bootstrap runs it): the same path, step by step, and both at SciPy's
    Levenberg-Marquardt optimum (MINPACK, an independent implementation)."""
    import jax
    import jax.numpy as jnp
    from scipy.optimize import least_squares

    from jaxpen._inference import levenberg_marquardt as lm

    r, J = _decay_problem()
    x0 = np.array([1.0, 0.2])

    def evaluate(x, xp=np):
        rx, Jx = r(x, xp), J(x, xp)
        return rx, Jx, rx @ rx, 2.0 * (Jx.T @ rx)

    host = [lm.start(x0, evaluate)]
    for _ in range(12):
        host.append(lm.step(host[-1], evaluate)[0])

    @jax.jit
    def scanned(x):
        ev = lambda x: evaluate(x, jnp)
        step = lambda state, _: (lm.step(state, ev, xp=jnp)[0],) * 2
        return jax.lax.scan(step, lm.start(x, ev, jnp), None, length=12)[1]

    path = np.asarray(scanned(jnp.asarray(x0)).x)
    np.testing.assert_allclose(path, np.array([s.x for s in host[1:]]), rtol=1e-12, atol=0)
    best = least_squares(r, x0, jac=J, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    np.testing.assert_allclose(path[-1], best, rtol=1e-10)
    x, _, ok = levenberg_marquardt(_fake(2, r=r, J=J), x0)
    assert ok
    np.testing.assert_allclose(x, best, rtol=1e-10)


def test_levenberg_marquardt_holds_a_parameter_at_its_bound_where_the_optimum_lies_beyond():
    """The optimum of x1 lies beyond |x| = THETA_MAX: x1 ends at the bound and x2 at
    the optimum of the box, as SciPy's bounded least squares (trf) finds it."""
    from scipy.optimize import least_squares

    from jaxpen._inference.params import THETA_MAX

    A = np.array([[1.0, 0.0], [0.01, 1.0], [0.3, 0.5]])
    b = np.array([-50.0, 1.0, 2.0])
    x, _, ok = levenberg_marquardt(_fake(2, r=lambda x: A @ x - b, J=lambda x: A), np.zeros(2))
    box = least_squares(lambda x: A @ x - b, np.zeros(2), jac=lambda x: A, bounds=(-THETA_MAX, THETA_MAX),
                        method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    assert ok and x[0] == -THETA_MAX and box[0] == pytest.approx(-THETA_MAX, abs=1e-9)
    np.testing.assert_allclose(x[1], box[1], rtol=1e-9)


@pytest.mark.parametrize("case", ["uphill gradient", "infinite loss"])
def test_lbfgs_never_keeps_a_worse_or_infinite_point(case):
    """A gradient of the wrong sign (every step along -g raises the loss) or a loss
    infinite everywhere but at the start: the line search fails along the L-BFGS
    direction and along steepest descent, and L-BFGS stops at the start."""
    x0 = np.zeros(2)
    if case == "uphill gradient":
        ev = _fake(2, r=lambda x: x - 1.0, J=lambda x: np.eye(2), grad=lambda x: -2.0 * (x - 1.0))
    else:
        ev = _fake(2, r=lambda x: x, J=lambda x: np.eye(2), grad=lambda x: np.ones(2),
                   loss=lambda x: 0.5 if np.array_equal(x, x0) else math.inf)
    x, it = _lbfgs(ev, x0)
    assert np.array_equal(x, x0) and it == 1 and ev.loss(x) == ev.loss(x0)


# ---- the profile below the fit's loss ---------------------------------------------------

def test_a_profile_below_the_fits_loss_refits_the_optimum(noisy_fit):
    """A result whose values sit 3 stderr off the optimum in Kv[A] (its loss the
    loss there), as an optimiser stopped short would leave it: the profile of C
    finds lower losses, refits every parameter from there, says so, and gives the
    interval of the optimum: where SciPy's refitted loss rises by the threshold
    above the optimum's loss."""
    from test_profile import _refit_loss

    res = noisy_fit
    j = res.names.index("Kv[A]")
    values = res.values.copy()
    values[j] += 3 * res.stderr[j]
    problem = res.problem
    off_loss = Evaluator(problem, np.ones(problem.ds.n), res.layout.free).loss(res.layout.to_internal(values))
    assert off_loss > res.loss + 5.0  # 3 stderr: ~9 s^2 above it
    off = dataclasses.replace(res, estimates=dataclasses.replace(res.estimates, values=values),
                              statistics=dataclasses.replace(res.statistics, loss=off_loss))
    with pytest.warns(UserWarning, match="not at its optimum"):
        p = off.profile("C")
    (note,) = p.warnings
    assert f"{res.loss:.6g}" in note and f"{off_loss:.6g}" in note
    assert p.delta_loss.min() >= -1e-6 * p.threshold and p.value == pytest.approx(res.value("C"), rel=1e-7)
    assert p.threshold == pytest.approx(res.reduced_chi2 * stats.chi2.ppf(0.95, 1), rel=1e-7)
    for end in (p.interval.low, p.interval.high):
        assert _refit_loss(res, "C", end) - res.loss == pytest.approx(p.threshold, rel=2e-3)
    assert res.profile("C").warnings == ()  # at the optimum: no refit


# ---- the bootstrap --------------------------------------------------------------------

@pytest.fixture(scope="module")
def weak_spin():
    """One bed, 11 drops with 5 % noise: C = 0.03 +- 0.2, a weakly determined fit
    whose bootstrap refits need more than 10 steps (about half of them)."""
    return jaxpen.fit(columns(["A"], noise=0.05, seed=1))


@pytest.mark.slow  # 60 refits twice and 3 independent fits; tests/test_fit.py keeps a bootstrap fast
def test_bootstrap_refits_that_need_more_steps_get_them(weak_spin):
    """One round of 10 steps leaves more than 5 % of the refits not converged (a
    warning, with the count); the default rounds converge them, to the values of
    independent fits of the same resampled data (jaxpen.fit from the full-data
    optimum), within what the fits' gradient tolerance leaves."""
    from jaxpen._fit.bootstrap import bootstrap, resample

    res, problem, L = weak_spin, weak_spin.problem, weak_spin.layout
    B = 60
    with pytest.warns(UserWarning, match="did not converge"):
        short = bootstrap(problem, res, B, seed=0, passes=1)
    failed = int(B - short.converged.sum())
    assert failed > 0.05 * B and short.warnings[0].startswith(f"{failed} of {B} bootstrap refits")
    full = bootstrap(problem, res, B, seed=0)
    assert full.converged.mean() >= 0.95 and full.warnings == ()
    np.testing.assert_array_equal(full.values[short.converged], short.values[short.converged])
    samples = resample(problem, res, B, seed=0)
    start = dict(zip(res.names, res.values))
    for b in np.flatnonzero(~short.converged)[:3]:
        delta = np.exp(samples.log_meas[b])
        cols = {**{k: res.data.columns[k] for k in ("d", "rho", "rho_g", "phi", "h", "omega")},
                "group": res.data.group, "delta": delta, "sigma": problem.rel * delta}
        ref = jaxpen.fit(cols, start=start)
        assert ref.converged
        # a parameter at a bound is there to within e^-10 of its range (`at_edge`)
        edge = np.r_[np.zeros(2 * L.n_groups), math.exp(-10) * (L.hi - L.lo)]
        assert np.all(np.abs(full.values[b] - ref.values) <= 1e-5 * np.abs(ref.values) + edge), (full.values[b], ref)


# ---- the warnings -----------------------------------------------------------------------

def test_a_spin_effect_within_its_error_of_zero_is_said_so(weak_spin, noisy_fit):
    res = weak_spin
    C = res.params["C"]
    assert C.stderr is not None and C.value < stats.norm.ppf(0.975) * C.stderr
    (note,) = [w for w in res.warnings if NOT_ZERO in w]
    assert note.startswith(f"C = {C.value:.3g} +- {C.stderr:.2g}") and "do not detect the effect of spin" in note
    assert not [w for w in noisy_fit.warnings if NOT_ZERO in w]


@pytest.fixture(scope="module")
def shipped():
    ds = jaxpen.load_example()
    return {law: jaxpen.fit(ds, fix=jaxpen.EXAMPLE_FIXED, spin_law=law) for law in ("linear", "saturating")}


def test_the_new_warnings_are_silent_on_the_shipped_data(shipped, noisy_fit):
    """The shipped data: the saturating fit warns of nothing but the fixed Kv[dem];
    the linear fit only of its misfit (p = 1e-8), which the curvature test
    locates in the spin dependence; the well-posed test fit warns of nothing."""
    fixed = "fixed (not fitted): Kv[dem] = 0.68"
    assert shipped["saturating"].warnings == (fixed,)
    lin = shipped["linear"].warnings
    assert len(lin) == 2 and lin[0] == fixed and lin[1].startswith("the model does not describe the data")
    assert CURVATURE in lin[1]
    assert noisy_fit.warnings == ()


@pytest.mark.slow  # 50 refits of the shipped data
def test_the_shipped_saturating_fits_bootstrap_is_silent(shipped):
    assert shipped["saturating"].bootstrap(50).warnings == ()


def _saturating_depths(shipped, seed):
    """The shipped drops with new depths from its saturating fit and lognormal noise
    of its stated relative errors."""
    sat = shipped["saturating"]
    c, L = sat.data.columns, sat.layout
    Kv = np.array([L.group_values(sat.values, g)[0] for g in sat.data.group])
    Kz0 = np.array([L.group_values(sat.values, g)[1] for g in sat.data.group])
    depth = np.asarray(jaxpen.penetration_depth(c["d"], c["rho"], c["rho_g"], c["phi"], c["h"], c["omega"], g=c["g"],
                                                Kv=Kv, Kz0=Kz0, spin_law="saturating", C=sat.value("C"),
                                                chi_max=sat.value("chi_max")))
    rel = c["sigma"] / c["delta"]
    depth = depth * np.exp(rel * np.random.default_rng(seed).standard_normal(depth.size))
    cols = {k: c[k] for k in ("d", "rho", "rho_g", "phi", "h", "omega", "g")} | {"group": sat.data.group}
    return cols | {"delta": depth, "sigma": rel * depth}


def test_the_linear_law_on_saturating_data_is_told_to_try_the_saturating_law(shipped):
    cols = _saturating_depths(shipped, seed=5)
    res = jaxpen.fit(cols, fix=jaxpen.EXAMPLE_FIXED)
    (note,) = [w for w in res.warnings if CURVATURE in w]
    assert 'spin_law="saturating"' in note and f"p = {_pvalue(res):.2g}" in note and _pvalue(res) < 1e-3
    bare = jaxpen.fit(_without_sigma(cols), fix=jaxpen.EXAMPLE_FIXED)  # no chi^2 scale: the score test alone
    (note,) = [w for w in bare.warnings if CURVATURE in w]
    assert note.startswith(CURVATURE) and _pvalue(bare) < 1e-3


R = 200  # replicas of the calibration below: ~0.1 s each


@pytest.mark.slow  # a simulation study
def test_the_curvature_test_is_calibrated_under_the_linear_law():
    """Linear-law data (the two-bed test design, 2 % noise, fresh noise each
    replica): the unscaled score statistic's p-values (stated sigmas) and the
    F-based ones (no sigma) are uniform (Kolmogorov-Smirnov, failing with
    probability 1e-3 when they are), the Birge-scaled ones at least as large, and
    the warning (p < 1e-3) fires no more often than Bin(R, 1e-3) allows at 1e-4."""
    pw, pw_scaled, pu, fired = [], [], [], 0
    for seed in range(R):
        cols = columns(["A", "B"], noise=0.02, seed=1000 + seed)
        res = jaxpen.fit(cols)
        bare = jaxpen.fit(_without_sigma(cols))
        pw.append(_pvalue(res, s2=1.0))
        pw_scaled.append(_pvalue(res))
        pu.append(_pvalue(bare))
        fired += any(CURVATURE in w for w in res.warnings) + any(CURVATURE in w for w in bare.warnings)
    assert stats.kstest(pw, "uniform").pvalue > 1e-3
    assert stats.kstest(pu, "uniform").pvalue > 1e-3
    assert np.all(np.array(pw_scaled) >= np.array(pw))
    assert fired <= stats.binom.ppf(1 - 1e-4, 2 * R, 1e-3)


def test_a_stepwise_fit_that_did_not_converge_says_so(noisy_csv, monkeypatch):
    import jaxpen._fit.stepwise

    assert not [w for w in jaxpen.fit_stepwise(noisy_csv).warnings if "did not converge" in w]
    real = jaxpen._fit.stepwise.minimize

    def stopped_short(*args, **kw):  # an optimiser that stops where it is not converged
        theta, its, gnorm, _, ev = real(*args, **kw)
        return theta, its, gnorm, False, ev

    monkeypatch.setattr(jaxpen._fit.stepwise, "minimize", stopped_short)
    step = jaxpen.fit_stepwise(noisy_csv)
    assert not step.converged
    (note,) = [w for w in step.warnings if "did not converge" in w]
    assert note.startswith("the stepwise fit did not converge") and f"{step.grad_norm:.3g}" in note
