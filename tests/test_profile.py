"""Profile-likelihood intervals, against independent oracles: SciPy's
least_squares refitting the other parameters at the interval's ends, SciPy's
distribution quantiles, and the Wald interval where the likelihood is quadratic."""

import math

import numpy as np
import pytest
from scipy import stats
from scipy.optimize import least_squares

import jaxpen
from jaxpen._inference.objective import Evaluator
from jaxpen._inference.special import chi2_1_ppf, chi2_sf, f_1_ppf


def test_distribution_functions_match_scipy():
    for k in (1, 2, 5, 50, 88, 300):
        for x in (0.1, 1.0, 5.0, 50.0, 88.0, 200.0, 400.0):
            assert chi2_sf(x, k) == pytest.approx(stats.chi2.sf(x, k), rel=1e-11, abs=1e-300)
    for level in (0.68, 0.9, 0.95, 0.99):
        assert chi2_1_ppf(level) == pytest.approx(stats.chi2.ppf(level, 1), rel=1e-12)
        for m in (1, 3, 10, 88, 1000):
            assert f_1_ppf(level, m) == pytest.approx(stats.f.ppf(level, 1, m), rel=1e-10)


def _refit_loss(res, name, value):
    """The least loss with `name` held at `value`, by SciPy's least_squares over the
    other free parameters (in the fit's internal scale) from the fit's optimum."""
    L, problem = res.layout, res.problem
    j = L.index(name)
    theta = L.to_internal(res.values)
    theta[j] = L.to_internal(np.where(np.arange(L.size) == j, value, res.values))[j]
    free = L.free.copy()
    free[j] = False
    ev = Evaluator(problem, np.ones(problem.ds.n), free)

    def residuals(x):
        t = theta.copy()
        t[free] = x
        return ev(t).r

    sol = least_squares(residuals, theta[free], jac=lambda x: ev(np.where(free, 0, theta) + _put(free, x)).J,
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    return 2 * sol.cost


def _put(mask, x):
    out = np.zeros(mask.size)
    out[mask] = x
    return out


def test_interval_ends_are_where_the_refitted_loss_crosses_the_threshold(noisy_fit):
    res = noisy_fit
    dof = res.n_points - res.n_params
    s2 = max(1.0, res.loss / dof)  # with a sigma column: the Birge ratio squared, never below 1
    ci = res.conf_interval(level=0.95)
    assert set(ci) == {n for n, f in zip(res.names, res.vary) if f}
    for name in ("C", "Kv[A]"):
        p = res.profile(name, level=0.95)
        assert p.method == "chi2" and p.threshold == pytest.approx(s2 * stats.chi2.ppf(0.95, 1), rel=1e-12)
        for end in (p.interval.low, p.interval.high):
            assert _refit_loss(res, name, end) - res.loss == pytest.approx(p.threshold, rel=2e-3)
        # a well-determined parameter: the profile interval is the Wald one
        se = res.params[name].stderr
        z = stats.norm.ppf(0.975)
        assert p.interval.low == pytest.approx(res.value(name) - z * se, rel=0.02)
        assert p.interval.high == pytest.approx(res.value(name) + z * se, rel=0.02)
        assert not (p.interval.open_low or p.interval.open_high) and p.converged.all() and p.warnings == ()
    assert "Profile-likelihood intervals" in res.report()
    assert {d["parameter"] for d in res.to_dict()["intervals"]} >= {"C", "Kv[A]"}


def test_without_sigma_the_threshold_is_f_based(noisy_csv):
    ds = jaxpen.load_csv(noisy_csv)
    cols = {k: ds.columns[k] for k in ("d", "rho", "rho_g", "phi", "h", "omega", "delta")}
    res = jaxpen.fit({**cols, "group": ds.group})
    p = res.profile("C", level=0.9)
    dof = res.n_points - res.n_params
    assert p.method == "F" and p.threshold == pytest.approx(res.loss / dof * stats.f.ppf(0.9, 1, dof), rel=1e-10)
    assert _refit_loss(res, "C", p.interval.high) - res.loss == pytest.approx(p.threshold, rel=2e-3)


@pytest.mark.slow  # a fit of its own (a bounded law); the fast tier keeps the intervals' oracle above
def test_a_weakly_determined_parameter_gets_an_open_end_at_its_bound():
    """Saturating data with nu <= 1 and 3 % noise: chi_max is barely seen, and its
    profile stays below the threshold up to chi_max = 1, where the interval ends,
    flagged open; value +- 1.96 stderr there leaves the law's range."""
    rng = np.random.default_rng(2)
    h = np.repeat(np.geomspace(0.01, 0.3, 6), 4)
    d, rho = 0.025, 8160.0
    nu = np.tile([0.0, 1 / 3, 2 / 3, 1.0], 6)
    omega = nu * np.sqrt(2 * 9.81 * h) / d
    delta = np.asarray(jaxpen.penetration_depth(d, rho, 2500.0, 0.6, h, omega, Kv=0.39, Kz0=7.2,
                                                spin_law="saturating", C=0.3, chi_max=0.7))
    delta = delta * np.exp(0.03 * rng.standard_normal(delta.size))
    res = jaxpen.fit(dict(d=np.full(h.size, d), rho=np.full(h.size, rho), rho_g=np.full(h.size, 2500.0),
                          phi=np.full(h.size, 0.6), h=h, omega=omega, delta=delta, sigma=0.03 * delta),
                     spin_law="saturating")
    iv = res.conf_interval(["chi_max"])["chi_max"]
    assert iv.open_high and iv.high == 1.0 and not iv.open_low and 0 < iv.low < res.value("chi_max")
    se = res.params["chi_max"].stderr
    assert res.value("chi_max") + 1.96 * se > 1.0 and res.value("chi_max") - 1.96 * se < 0.0  # Wald: outside (0, 1)
    assert "*" in str(iv)


def test_profile_needs_a_free_parameter_and_a_valid_level(noisy_csv, noisy_fit):
    with pytest.raises(ValueError, match="not fitted"):
        jaxpen.fit(noisy_csv, fix={"C": 0.06}).profile("C")
    with pytest.raises(ValueError, match="unknown parameter"):
        noisy_fit.profile("Kv[nope]")
    with pytest.raises(ValueError, match="level"):
        noisy_fit.profile("C", level=1.5)
    assert math.isfinite(noisy_fit.profile("C").figure().axes[0].get_ylim()[1])


def test_fit_json_keeps_the_intervals(noisy_fit, tmp_path):
    res = noisy_fit
    ci = res.conf_interval()
    res.to_json(tmp_path / "fit.json")
    back = jaxpen.FitResult.from_json(tmp_path / "fit.json")
    assert back.conf_interval() == ci and "Profile-likelihood intervals" in back.report()


def test_a_misfit_with_stated_errors_is_flagged_and_none_without_them(noisy_csv):
    """The linear law fitted to saturating depths with their errors stated: chi^2
    far above its degrees of freedom (p < 1e-3) gets a warning naming compare and
    the Birge ratio its errors are scaled up by; the same drops without a sigma
    column get none (chi^2 has no scale then)."""
    ds = jaxpen.load_csv(noisy_csv)
    cols = {k: ds.columns[k] for k in ("d", "rho", "rho_g", "phi", "h", "omega")} | {"group": ds.group}
    depth = jaxpen.penetration_depth(cols["d"], cols["rho"], cols["rho_g"], cols["phi"], cols["h"], cols["omega"],
                                     Kv=0.39, Kz0=7.2, spin_law="saturating", C=0.3, chi_max=0.3)
    depth = np.asarray(depth) * np.exp(0.003 * np.random.default_rng(1).standard_normal(depth.shape))
    res = jaxpen.fit({**cols, "delta": depth, "sigma": 0.003 * depth})
    p = stats.chi2.sf(res.loss, res.n_points - res.n_params)
    assert p < 1e-3
    (note,) = [w for w in res.warnings if "within their stated errors" in w]
    assert "jaxpen.compare" in note and f"p = {p:.2g}" in note
    assert f"Birge ratio sqrt(reduced chi^2) = {np.sqrt(res.reduced_chi2):.3g}" in note
    bare = jaxpen.fit({**cols, "delta": depth})
    assert not [w for w in bare.warnings if "stated errors" in w]
    good = jaxpen.fit(noisy_csv)  # the linear law on linear data: no warning
    assert stats.chi2.sf(good.loss, good.n_points - good.n_params) > 1e-3
    assert not [w for w in good.warnings if "stated errors" in w]


def test_no_standard_error_is_zero_at_a_bound():
    """Spinning drops 3 % shallower than without spin (spin deepens in every law):
    C runs to its bound 0, where a standard error means nothing: None (with the
    bound's warning), never 0."""
    h = np.repeat(np.geomspace(0.01, 0.3, 4), 3)
    omega = np.tile([0.0, 5.0, 10.0], 4)
    delta = np.asarray(jaxpen.penetration_depth(0.025, 8160.0, 2500.0, 0.6, h, 0.0, Kv=0.39, Kz0=7.2, C=0.0))
    delta = delta * np.where(omega > 0, 0.97, 1.0) * np.exp(0.01 * np.random.default_rng(2).standard_normal(h.size))
    ones = np.ones(h.size)
    res = jaxpen.fit(dict(d=0.025 * ones, rho=8160.0 * ones, rho_g=2500.0 * ones, phi=0.6 * ones, h=h, omega=omega,
                          delta=delta, sigma=0.01 * delta))
    C = res.params["C"]
    assert C.value < 1e-4 * res.layout.hi[0] and C.stderr is None
    assert any("C = " in w and "edge of its allowed range" in w for w in res.warnings)
    assert all(p.stderr is None or p.stderr > 0 for p in res.params.values())
