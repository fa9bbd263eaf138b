"""The posterior by NUTS against independent oracles: the diagnostics against an
AR(1) chain's known effective sample size, the priors against scipy.stats, the
log density's gradient against central differences, and a one-parameter
posterior against quadrature (the noise integrated out in closed form, the model
depths from the ODE solver rather than the sampler's closed form). Then the
`Posterior`'s views: agreement with the fit, predictions, figures, posterior.json
and the errors of bad input."""

import dataclasses
import json
import math
import sys
from statistics import NormalDist

import jax
import numpy as np
import pytest
from conftest import SAMPLE, columns
from scipy import stats
from scipy.special import gammaln, lambertw

import jaxpen
from jaxpen import priors
from jaxpen._inference.diagnostics import hpd_interval
from jaxpen._inference.priors import as_arrays, log_density

pytestmark = pytest.mark.slow  # full posteriors (NUTS compiles for some 40 s)

# ---- diagnostics -------------------------------------------------------------------


def ar1(rng, phi, chains, draws):
    x = np.empty((chains, draws))
    x[:, 0] = rng.standard_normal(chains) / math.sqrt(1 - phi**2)
    eps = rng.standard_normal((chains, draws))
    for t in range(1, draws):
        x[:, t] = phi * x[:, t - 1] + eps[:, t]
    return x


def tail_autocorrelation_time(phi, p=0.05):
    """The integrated autocorrelation time of the indicator x <= q_p of a Gaussian
    AR(1) chain: its lag-k covariance is the bivariate normal orthant probability
    P(x_0 <= q, x_k <= q; correlation phi^k) - p^2."""
    z, tau = stats.norm.ppf(p), 1.0
    for k in range(1, 10_000):
        r = phi**k
        if r < 1e-12:
            return tau
        tau += 2 * (stats.multivariate_normal([0, 0], [[1, r], [r, 1]]).cdf([z, z]) - p * p) / (p * (1 - p))
    raise AssertionError("the autocorrelation did not decay")


# The estimates' relative sd at this size over 40 seeds: bulk 0.022, 0.030, 0.072 and
# tail 0.018, 0.036, 0.081 (phi = 0, 0.5, 0.9); the tolerances are 4 of them, and the
# tail's 2.5 % low bias (the smaller of two estimates, at the 5 % and 95 % quantiles).
@pytest.mark.parametrize("phi, bulk_tol, tail_tol", [(0.0, 0.088, 0.097), (0.5, 0.12, 0.169), (0.9, 0.29, 0.35)])
def test_ess_of_an_ar1_chain_is_its_known_value(phi, bulk_tol, tail_tol):
    # an AR(1) chain's integrated autocorrelation time is (1 + phi) / (1 - phi)
    x = ar1(np.random.default_rng(1), phi, 4, 5000)
    assert jaxpen.model.ess(x) == pytest.approx(x.size * (1 - phi) / (1 + phi), rel=bulk_tol)
    assert jaxpen.model.ess_tail(x) == pytest.approx(x.size / tail_autocorrelation_time(phi), rel=tail_tol)
    assert jaxpen.model.rhat(x) < 1.01


def test_the_hpd_interval_of_a_monotone_density_starts_at_its_bound():
    # Exp(1): the 95 % HPD interval is [0, -log 0.05]; the equal-tailed one [-log 0.975, -log 0.025]
    x = np.random.default_rng(3).exponential(size=(4, 50_000))
    lo, hi = hpd_interval(x, 0.95)
    assert lo == pytest.approx(0.0, abs=1e-3) and hi == pytest.approx(-math.log(0.05), rel=0.02)
    # a symmetric density: the HPD and equal-tailed intervals agree
    z = np.random.default_rng(4).standard_normal(200_000)
    assert np.allclose(hpd_interval(z, 0.9), NormalDist().inv_cdf(0.95) * np.array([-1, 1]), atol=0.02)


def test_rhat_sees_chains_that_disagree():
    x = np.random.default_rng(2).standard_normal((4, 5000))
    x[0] += 1.0  # one chain 1 sd off: split chains' means (1, 1, 0 x 6) vary by 3/14, W = 1, so
    assert jaxpen.model.rhat(x) == pytest.approx(math.sqrt(1 + 3 / 14), abs=0.02)  # R-hat = sqrt(1 + B / (N W))
    y = np.random.default_rng(3).standard_normal((4, 5000))
    y[0] *= 3.0  # one chain wider: the folded (tail) R-hat sees it
    assert jaxpen.model.rhat(y) > 1.05
    assert math.isnan(jaxpen.model.rhat(np.ones((4, 100)))) and math.isnan(jaxpen.model.ess(np.ones((4, 100))))


# ---- priors --------------------------------------------------------------------------

PRIORS = [(priors.uniform(0.2, 1.5), stats.uniform(0.2, 1.3)),
          (priors.loguniform(1e-3, 10.0), stats.loguniform(1e-3, 10.0)),
          (priors.normal(-0.5, 2.0), stats.norm(-0.5, 2.0)),
          (priors.lognormal(8.0, 0.4), stats.lognorm(0.4, scale=8.0))]


def test_prior_densities_are_scipys():
    x = np.array([1e-4, 0.1, 0.5, 1.0, 7.0, 12.0, -0.3])
    for prior, ref in PRIORS:
        kind, a, b, _ = as_arrays([prior] * x.size)
        got = np.asarray(log_density(x, kind, a, b))
        want = ref.logpdf(x)
        assert np.allclose(got[np.isfinite(want)], want[np.isfinite(want)], rtol=1e-10), prior
        assert np.all(np.isneginf(got[~np.isfinite(want)])), prior
        draws = prior.sample(np.random.default_rng(0), 4000)
        assert stats.kstest(draws, ref.cdf).pvalue > 1e-3, prior


@pytest.mark.parametrize("args, message", [
    (("uniform", 1.0, 1.0), "needs a < b"),
    (("loguniform", 0.0, 1.0), "needs 0 < a"),
    (("normal", 0.0, -1.0), "positive spread"),
    (("lognormal", -1.0, 1.0), "positive median"),
    (("gamma", 1.0, 1.0), "prior kind must be one of"),
    (("normal", math.inf, 1.0), "must be finite"),
])
def test_a_bad_prior_is_refused(args, message):
    with pytest.raises(ValueError, match=message):
        priors.Prior(*args)


def test_the_defaults_respect_each_laws_range(noisy_fit):
    d = priors.default_priors(noisy_fit.layout, noisy_fit.weighted)
    assert list(d) == [n for n, f in zip(noisy_fit.names, noisy_fit.vary) if f] + ["noise"]
    lo, hi = noisy_fit.layout.ranges()["C"]
    assert (d["C"].kind, d["C"].a, d["C"].b) == ("uniform", lo, hi)  # C nu < 1 for every drop
    sat = jaxpen.fit(columns(["A"], noise=0.01, seed=1), spin_law="saturating", fix={"C": 0.06})
    ds = priors.default_priors(sat.layout, True)
    assert "C" not in ds and (ds["chi_max"].a, ds["chi_max"].b) == (0.0, 1.0)


@pytest.mark.parametrize("given, message", [
    ({"Kv[Z]": priors.normal(0, 1)}, r"unknown or unfitted parameter 'Kv\[Z\]'"),
    ({"C": 0.06}, "must be a jaxpen.priors distribution"),
    ({"C": priors.uniform(2.0, 3.0)}, r"puts no weight on its valid range \(0, "),
])
def test_bad_priors_are_refused_naming_the_parameter(noisy_fit, given, message):
    with pytest.raises(ValueError, match=message):
        noisy_fit.sample(**SAMPLE, priors=given)


def test_a_fixed_parameter_stays_fixed():
    fit = jaxpen.fit(columns(["A"], noise=0.01, seed=1), fix={"Kv[A]": 0.39})
    with pytest.raises(ValueError, match=r"Kv\[A\] is fixed \(= 0.39\) and stays fixed"):
        fit.sample(**SAMPLE, priors={"Kv[A]": priors.lognormal(0.4, 0.1)})


# ---- the log density ----------------------------------------------------------------

def test_the_log_density_gradient_is_central_differences(noisy_fit):
    lp = jaxpen.model.log_posterior(noisy_fit)
    z = lp.start + 0.05
    grad = np.asarray(jax.grad(lp.fn)(z))
    f = jax.jit(jax.vmap(lp.fn))
    h = 1e-5
    shifted = z + np.concatenate([np.eye(z.size), -np.eye(z.size)]) * h
    v = np.asarray(f(shifted))
    fd = (v[:z.size] - v[z.size:]) / (2 * h)
    assert np.allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.abs(grad).max())
    assert np.allclose(lp.to_natural(lp.start)[:-1], [noisy_fit.value(n) for n in lp.names[:-1]], rtol=1e-12)


def test_an_invalid_model_has_no_density(noisy_fit):
    lp = jaxpen.model.log_posterior(noisy_fit, priors={"C": priors.normal(0.06, 1.0, internal=True)})
    z = np.array(lp.start)
    assert np.isfinite(lp.fn(z))
    z[lp.names.index("noise")] = -np.inf  # a NaN likelihood: -inf, not NaN, not an error
    assert np.isneginf(lp.fn(z))


def closed_form_depth(cols, Kv, Kz0, C, g=9.81):
    """Depth [m] of the linear law by the Lambert-W closed form of docs/physics.md (scipy)."""
    d, rho, rho_g, phi, h, w = (np.asarray(cols[k], float) for k in ("d", "rho", "rho_g", "phi", "h", "omega"))
    L = np.pi * rho * d / (6 * rho_g * phi)
    Kz = Kz0 * (1 - C * w * d / np.sqrt(2 * g * h))
    r = 2 * Kv / Kz
    xi = -(1 + r - r * Kv * 2 * h / L) * np.exp(-(1 + r))
    return L * (1 / Kz + (1 + lambertw(xi, 0).real) / (2 * Kv))


# ---- a one-parameter posterior against quadrature ------------------------------------

N_REPLICAS = 4


def quadrature(fit):
    """Posterior mean and sd of C, and the mean of the noise, by quadrature: with
    the noise's prior flat in log (loguniform, truncation negligible), integrating
    it out leaves p(C | data) ~ p(C) RSS(C)^(-n/2), and given C, noise^2 is
    inverse-gamma((n)/2, RSS/2); the depths come from the ODE solver."""
    c = fit.data.columns
    lo, hi = fit.layout.ranges()["C"]
    grid = np.linspace(lo, hi, 801)[1:-1]
    Kv = np.where(fit.data.group == "A", fit.value("Kv[A]"), fit.value("Kv[B]"))
    Kz0 = np.where(fit.data.group == "A", fit.value("Kz0[A]"), fit.value("Kz0[B]"))
    n = c["d"].size
    args = [np.broadcast_to(c[k], (grid.size, n)).ravel() for k in ("d", "rho", "rho_g", "phi", "h", "omega")]
    depth = np.asarray(jaxpen.penetration_depth(*args, Kv=np.tile(Kv, grid.size), Kz0=np.tile(Kz0, grid.size),
                                                C=np.repeat(grid, n), method="ode")).reshape(grid.size, n)
    r = (np.log(depth) - np.log(c["delta"])) * c["delta"] / c["sigma"]
    rss = np.sum(r**2, axis=1)
    logp = -0.5 * n * np.log(rss)
    w = np.exp(logp - logp.max())
    w /= w.sum()
    mean = np.sum(w * grid)
    sd = math.sqrt(np.sum(w * (grid - mean) ** 2))
    # E[noise | C] = sqrt(RSS / 2) Gamma((n - 1) / 2) / Gamma(n / 2)
    noise = np.sum(w * np.sqrt(rss / 2) * np.exp(gammaln((n - 1) / 2) - gammaln(n / 2)))
    cdf = np.cumsum(w)
    equal = tuple(np.interp([0.025, 0.975], cdf, grid))
    # the highest-density region: the grid points of largest density holding 95 % (one interval: unimodal)
    order = np.argsort(w)[::-1]
    top = order[:np.searchsorted(np.cumsum(w[order]), 0.95) + 1]
    return mean, sd, noise, equal, (grid[top].min(), grid[top].max())


@pytest.fixture(scope="module")
def one_parameter():
    """N_REPLICAS data sets of the test design (1 % noise) with Kv, Kz0 fixed at the
    truth, C free, and their posteriors in one batch (sample_fits)."""
    from conftest import TRUTH
    fix = {f"Kv[{g}]": TRUTH[g][0] for g in "AB"} | {f"Kz0[{g}]": TRUTH[g][1] for g in "AB"}
    fits = [jaxpen.fit(columns(["A", "B"], noise=0.01, seed=10 + i), fix=fix) for i in range(N_REPLICAS)]
    return fits, jaxpen.model.sample_fits(fits, **SAMPLE, seed=4)


def test_a_one_parameter_posterior_is_the_quadratures(one_parameter):
    for fit, post in zip(*one_parameter):
        mean, sd, noise, equal, hpd = quadrature(fit)
        C = post.samples["C"].ravel()
        mc = sd / math.sqrt(post.ess["C"])  # the Monte Carlo error of the mean
        assert abs(C.mean() - mean) < 5 * mc, (C.mean(), mean, mc)
        assert C.std() == pytest.approx(sd, rel=0.08)
        # an interval end's Monte Carlo error is ~0.1 sd at this ESS
        assert np.allclose(post.interval("C", 0.95), equal, atol=0.3 * sd), (post.interval("C", 0.95), equal)
        assert np.allclose(post.interval("C", 0.95, kind="hpd"), hpd, atol=0.3 * sd), hpd
        assert post.samples["noise"].mean() == pytest.approx(noise, rel=0.03)
        assert not post.warnings and post.rhat["C"] < 1.01


# ---- the posterior of a fit ----------------------------------------------------------

def t_sd(stderr, fit):
    """The posterior sd that linear theory gives for a Wald standard error: with
    flat priors (the defaults are, to < 1 % of a standard error, over the
    posterior's width) and the noise's flat in log, integrating the noise out
    leaves a t_nu (nu = n - k) of scale s stderr / max(1, s) (the fit's errors are
    scaled by the Birge ratio max(1, s), s the residual scatter), of sd that
    times sqrt(nu / (nu - 2)). At the 1 % noise of these fits the model's
    curvature moves it by < 1 % (the ratio over 4 sampler seeds x 5 parameters: 1.004 +- 0.006)."""
    s, nu = fit.residual_scatter, fit.n_points - fit.n_params
    return stderr / max(1.0, s) * s * math.sqrt(nu / (nu - 2))


def mc_sd(x, nu):
    """Relative Monte Carlo sd of np.std(x) of draws x (chains, draws): the mean
    of (x - m)^2 has variance (2 + kappa) sd^4 / ESS, the ESS that of (x - m)^2
    and kappa = 6 / (nu - 4) the excess kurtosis of the t_nu of `t_sd`; half that
    relative error for the sd."""
    return math.sqrt((2 + 6 / (nu - 4)) / (4 * jaxpen.model.ess((x - x.mean()) ** 2)))


def test_the_posterior_converges_and_agrees_with_the_fit(noisy_posterior, noisy_fit):
    post = noisy_posterior
    assert post.names == tuple(n for n, f in zip(noisy_fit.names, noisy_fit.vary) if f) + ("noise",)
    assert post.samples["C"].shape == (SAMPLE["chains"], SAMPLE["draws"])
    for name in post.names:
        assert post.rhat[name] < 1.01 and post.ess[name] >= 400, name
    nu, s = noisy_fit.n_points - noisy_fit.n_params, noisy_fit.residual_scatter
    z = stats.norm.isf(1e-3 / (2 * len(post.names)))  # 6 checks (5 sds, the noise) at 1e-3 two-sided in all
    for name in post.names[:-1]:
        p = noisy_fit.params[name]
        assert abs(post.median(name) - p.value) < p.stderr, name
        x = post.samples[name]  # sd / t_sd within z = 3.76 Monte Carlo sds (2.4 %) of 1
        assert abs(np.std(x) / t_sd(p.stderr, noisy_fit) - 1) < z * mc_sd(x, nu), (name, np.std(x), p.stderr)
        lo, hi = post.interval(name, 0.95)
        assert lo < p.value < hi
    # the noise's posterior, by the same theory: nu s^2 / noise^2 ~ chi2_nu, median s sqrt(nu / m), m that of
    # chi2_nu; a sample median's Monte Carlo sd is 1 / (2 f sqrt(ESS)), f the density there: relative
    # 1 / (4 m chi2_nu.pdf(m) sqrt(ESS)) (0.7 %)
    m = stats.chi2.ppf(0.5, nu)
    mc = 1 / (4 * m * stats.chi2.pdf(m, nu) * math.sqrt(post.ess["noise"]))
    assert abs(post.median("noise") / (s * math.sqrt(nu / m)) - 1) < z * mc, (post.median("noise"), s, mc)
    assert post.warnings == () and int(np.sum(post.info["divergent"])) == 0
    text = str(post)
    assert "R-hat" in text and "Kz0[B]" in text and "uniform(0, " in text and "Warnings:\n  none" in text
    assert "pile against" not in text and "mean acceptance of 0.95" in text


def test_draws_piled_against_a_bound_get_their_hpd_interval(noisy_posterior):
    # C / C_max ~ Beta(5, 1) in (0, 1), C_max = 1 / nu_max: a density rising to the bound, so the 95 % HPD
    # interval is [0.05^(1/5), 1] C_max; C's internal coordinate is the logit of C / C_max
    post = noisy_posterior
    x = np.random.default_rng(0).beta(5.0, 1.0, post.internal.shape[:2])
    internal = post.internal.copy()
    internal[..., post.names.index("C")] = np.log(x) - np.log1p(-x)
    piled = dataclasses.replace(post, internal=internal)
    lo, hi = post.fit.layout.ranges()["C"]
    lo_hpd, hi_hpd = piled.interval("C", 0.95, kind="hpd")
    assert lo_hpd == pytest.approx(hi * 0.05 ** 0.2, rel=0.02) and hi_hpd == pytest.approx(hi, rel=0.01)
    assert piled.interval("C", 0.95)[1] < hi_hpd  # the equal-tailed interval stops short of the bound
    text = str(piled)
    assert f"C: the draws pile against its bound {hi:g}" in text and f"C > {lo_hpd:.5g}" in text
    assert text.count("pile against") == 1


def test_posterior_predictions(noisy_posterior, noisy_fit):
    cols = {"d": 0.025, "rho": 8160.0, "rho_g": 2500.0, "phi": 0.6, "h": [0.05, 0.2], "omega": [0.0, 20.0],
            "group": "A"}
    fitted = noisy_fit.predict(cols)
    pred = noisy_posterior.predict(cols)
    assert pred.depth.shape == (2,) and np.all(pred.status == 0) and pred.warnings == ()
    assert np.allclose(pred.depth, fitted.depth, rtol=5e-3)
    assert np.all((pred.low < fitted.depth) & (fitted.depth < pred.high))
    assert np.all((pred.predictive_low < pred.low) & (pred.high < pred.predictive_high))
    # the band: the 2.5, 50 and 97.5 % points of the model's depth over the draws (here every draw),
    # the depths from scipy's Lambert W of docs/physics.md
    full = noisy_posterior.predict(cols, max_draws=noisy_posterior.chains * noisy_posterior.draws)
    S = noisy_posterior.samples
    draws = closed_form_depth(cols, S["Kv[A]"][..., None], S["Kz0[A]"][..., None], S["C"][..., None])
    np.testing.assert_allclose([full.low, full.depth, full.high],
                               np.exp(np.quantile(np.log(draws), [0.025, 0.5, 0.975], axis=(0, 1))), rtol=1e-12)
    # their spread: the t of `t_sd` for the delta method's standard error, within z = 3.48 Monte
    # Carlo sds (2.5 %) (2 checks at 1e-3 two-sided in all)
    nu, z = noisy_fit.n_points - noisy_fit.n_params, stats.norm.isf(1e-3 / 4)
    for j in range(2):
        x = draws[..., j]
        assert abs(np.std(x) / t_sd(fitted.stderr[j], noisy_fit) - 1) < z * mc_sd(x, nu), (j, np.std(x), fitted.stderr)
    # a drop no posterior draw stops (C nu >= 1): NaN with its status, and said
    with pytest.warns(UserWarning, match="do not stop under some posterior draws"):
        far = noisy_posterior.predict({**cols, "h": 0.2, "omega": 2000.0})
    assert np.all(far.status != 0) and np.all(np.isnan(far.depth))
    assert any("do not stop" in w for w in far.warnings) and far.extrapolated.all()
    with pytest.raises(TypeError, match="takes concrete columns"):
        jax.jit(lambda h: noisy_posterior.predict({**cols, "h": h, "omega": 0.0}).depth)(0.1)


def test_posterior_json_round_trip(noisy_posterior, tmp_path):
    path = tmp_path / "posterior.json"
    noisy_posterior.to_json(path)
    back = jaxpen.Posterior.from_json(path)
    assert back.names == noisy_posterior.names
    for name in back.names:
        assert np.array_equal(back.samples[name], noisy_posterior.samples[name])
        assert back.rhat[name] == noisy_posterior.rhat[name]
    assert back.priors == noisy_posterior.priors and back.fit.values.tolist() == noisy_posterior.fit.values.tolist()
    d = json.loads(path.read_text())
    assert d["format"] == "jaxpen-posterior" and len(d["samples"]["C"]) == SAMPLE["chains"]
    d["internal"] = d["internal"][0]
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="posterior.json: not a complete jaxpen posterior.json"):
        jaxpen.Posterior.from_json(path)
    path.write_text("{}")
    with pytest.raises(ValueError, match="no \"format\""):
        jaxpen.Posterior.from_json(path)


def test_posterior_figures(noisy_posterior, tmp_path):
    figs = noisy_posterior.figures()
    K = len(noisy_posterior.names)
    assert sum(ax.get_visible() for ax in figs["posterior_corner"].axes) == K * (K + 1) // 2
    assert len(figs["posterior_trace"].axes) == K
    paths = noisy_posterior.save_figures(tmp_path, formats=("png", "pdf"))
    assert sorted(p.rsplit("/", 1)[1] for p in paths) == ["posterior_corner.pdf", "posterior_corner.png",
                                                           "posterior_trace.pdf", "posterior_trace.png"]


@pytest.mark.parametrize("kw, message", [
    ({"draws": 2}, "draws must be an integer >= 4"),
    ({"chains": 0}, "chains must be an integer >= 1"),
    ({"warmup": 10.5}, "warmup must be an integer >= 50"),
    ({"target_accept": 1.0}, r"target_accept must be a number in \(0, 1\)"),
    ({"target_accept": "0.9"}, "target_accept must be a number"),
])
def test_bad_sampler_arguments_are_refused(noisy_fit, kw, message):
    with pytest.raises(ValueError, match=message):
        noisy_fit.sample(**{**SAMPLE, **kw})


def test_sampling_needs_the_joint_fit_and_blackjax(noisy_fit, noisy_csv, monkeypatch):
    with pytest.raises(ValueError, match="the posterior uses the joint fit's likelihood"):
        jaxpen.model.sample_fits([jaxpen.fit_stepwise(noisy_csv)], **SAMPLE)
    monkeypatch.setitem(sys.modules, "blackjax", None)
    with pytest.raises(ImportError, match=r"pip install 'jaxpen\[bayes\]'"):
        jaxpen.model.sample_fits([noisy_fit], **{**SAMPLE, "draws": 7})  # a new shape: traced again


def test_a_notebook_shows_the_posterior_with_its_diagnostics(noisy_posterior):
    from conftest import html_rows

    post = noisy_posterior
    rows, _ = html_rows(post._repr_html_())
    assert rows[0] == ["parameter", "median", "sd", "95% interval", "R-hat", "ESS", "tail ESS"]
    for r, name in zip(rows[1:], post.names):
        v = post.samples[name].ravel()
        assert r[0] == name and float(r[1]) == pytest.approx(np.median(v), rel=1e-4)
        assert float(r[4]) == pytest.approx(post.rhat[name], abs=1e-3) and int(r[5]) == round(post.ess[name])


def test_the_posterior_draws_as_a_dataframe(noisy_posterior):
    pytest.importorskip("pandas")
    post = noisy_posterior
    df = post.to_dataframe()
    assert list(df.columns) == ["chain", "draw", *post.names] and len(df) == post.chains * post.draws
    for name in post.names:
        np.testing.assert_array_equal(df[name].to_numpy().reshape(post.chains, post.draws), post.samples[name])
    assert (df["chain"].to_numpy().reshape(post.chains, post.draws) == np.arange(post.chains)[:, None]).all()


def test_arviz_reads_the_sampler_as_jaxpen_does(noisy_posterior):
    """az.summary of a real run against jaxpen's R-hat and ESS (the issue's 1 %: the
    same estimator, they agree to az.summary's rounding), and NUTS's record: a tree
    of depth j has at most 2^j - 1 leapfrog steps, and at least 2^(j-1)."""
    az = pytest.importorskip("arviz")
    post = noisy_posterior
    idata = post.to_arviz()
    s = az.summary(idata, round_to="none")
    for name in post.names:
        assert s.loc[name, "r_hat"] == pytest.approx(post.rhat[name], rel=0.01)
        assert s.loc[name, "ess_bulk"] == pytest.approx(post.ess[name], rel=0.01)
        assert s.loc[name, "ess_tail"] == pytest.approx(post.ess_tail[name], rel=0.01)
    depth, steps = idata.sample_stats["tree_depth"].values, idata.sample_stats["n_steps"].values
    assert np.all(steps <= 2**depth - 1) and np.all(steps >= 2 ** (depth - 1))
    assert idata.sample_stats["energy"].shape == (post.chains, post.draws)
    assert int(idata.sample_stats["diverging"].sum()) == int(np.sum(post.info["divergent"]))
