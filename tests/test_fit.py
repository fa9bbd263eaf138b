"""The fitting library: recovery of known parameters, the exact likelihood against an
independent generalised least-squares fit, uncertainties, the stepwise baseline, the
result object (report, JSON, prediction under jit/vmap), the command line."""

import csv
import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import C_TRUE, TRUTH, columns, far_start
from scipy.optimize import least_squares
from scipy.special import lambertw

import jaxpen
from jaxpen._inference.objective import Evaluator


def truth(res):
    return np.array([TRUTH[n[n.index("[") + 1:-1]][0 if n.startswith("Kv") else 1] if "[" in n else C_TRUE
                     for n in res.names])


@pytest.fixture(scope="module")
def noisy(noisy_csv, noisy_fit):
    return noisy_csv, noisy_fit


@pytest.mark.parametrize("groups", [["A"], ["A", "B"]])
def test_noise_free_data_are_recovered_from_far_start(groups):
    res = jaxpen.fit(columns(groups), start=far_start(groups))
    assert res.converged, res.iterations
    np.testing.assert_allclose(res.values, truth(res), rtol=1e-6)
    assert res.loss < 1e-16


def test_noisy_data_recovered_within_three_standard_errors(noisy):
    _, res = noisy
    assert res.converged and res.weighted and res.objective == "depths"
    z = (res.values - truth(res)) / res.stderr
    assert np.all(np.abs(z) < 3), dict(zip(res.names, z))
    assert 0.3 < res.reduced_chi2 < 3
    np.testing.assert_allclose(np.diag(res.correlation), 1.0)
    assert {n: p.value for n, p in res.params.items()} == dict(zip(res.names, res.values))


# ---- the exact likelihood against an independent GLS fit ------------------------

def _exact_depth(cols, Kv, Kz0, C):
    """Closed-form depth [m] (Lambert W0, docs/physics.md), Kz = Kz0 (1 - C nu)."""
    L = np.pi * cols["rho"] * cols["d"] / (6 * cols["rho_g"] * cols["phi"])
    nu = cols["omega"] * cols["d"] / np.sqrt(2 * 9.81 * cols["h"])
    Kz = Kz0 * (1 - C * nu)
    r = 2 * Kv / Kz
    xi = -(1 + r - r * Kv * 2 * cols["h"] / L) * np.exp(-(1 + r))
    return L * (1 / Kz + (1 + lambertw(xi, 0).real) / (2 * Kv))


def test_depth_objective_is_the_gls_fit_of_delta0_and_ratios(noisy):
    """The README's claim: fitting every log depth with its own sigma is the
    generalised least-squares fit of the delta0 points and the delta/delta0 ratios
    with the covariance a shared reference induces. The oracle builds that GLS fit
    from scratch (transform, covariance, whitening) on scipy and the closed form."""
    path, res = noisy
    cols = columns(["A", "B"], noise=0.01, seed=3)
    n, s = len(cols["d"]), 0.01
    still = cols["omega"] == 0
    # T maps log depths to (log delta0 rows; log delta - log delta0 of the spun rows).
    T = np.eye(n)
    for i in np.flatnonzero(~still):
        j = np.flatnonzero(still & (cols["group"] == cols["group"][i]) & (cols["h"] == cols["h"][i]))
        assert j.size == 1
        T[i, j[0]] = -1.0
    W = np.linalg.cholesky(np.linalg.inv(T @ (s**2 * np.eye(n)) @ T.T)).T  # whitening: W^T W = Sigma^-1
    y = T @ np.log(cols["delta"])
    gi = (cols["group"] == "B").astype(int)

    def resid(p):
        Kv, Kz0 = np.exp(p[:2]), np.exp(p[2:4])
        return W @ (T @ np.log(_exact_depth(cols, Kv[gi], Kz0[gi], p[4])) - y)

    p0 = np.array([np.log(0.5), np.log(0.5), np.log(10.0), np.log(10.0), 0.03])
    gls = least_squares(resid, p0, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    want = np.concatenate([np.exp(gls.x[:4]), gls.x[4:]])  # names: Kv[A], Kv[B], Kz0[A], Kz0[B], C
    np.testing.assert_allclose(res.values, want, rtol=1e-7)
    assert res.loss == pytest.approx(2 * gls.cost, rel=1e-7)


def test_ratio_objective_is_the_papers_framing(noisy):
    """The "ratios" objective fits each spun drop's log(delta/delta0) as independent:
    its loss at the "depths" optimum is recomputed here from the closed form."""
    path, res = noisy
    ratios = jaxpen.fit(path, objective="ratios", start=dict(zip(res.names, res.values)))
    assert ratios.converged and ratios.objective == "ratios"
    cols = columns(["A", "B"], noise=0.01, seed=3)
    still = cols["omega"] == 0
    gi = (cols["group"] == "B").astype(int)
    v = ratios.values
    lp = np.log(_exact_depth(cols, v[:2][gi], v[2:4][gi], v[4]))
    lm = np.log(cols["delta"])
    ref = np.array([i if still[i] else np.flatnonzero(still & (cols["group"] == cols["group"][i])
                                                        & (cols["h"] == cols["h"][i]))[0] for i in range(len(lm))])
    r = np.where(still, lp - lm, (lp - lp[ref]) - (lm - lm[ref])) / np.where(still, 0.01, 0.01 * np.sqrt(2))
    assert ratios.loss == pytest.approx(r @ r, rel=1e-7)
    assert ratios.loss >= 0 and not np.allclose(ratios.values, res.values, rtol=1e-4)


def test_standard_errors_match_finite_difference_hessian(noisy):
    _, res = noisy
    problem = res.problem
    theta = res.layout.to_internal(res.values)
    ev = Evaluator(problem, np.ones(problem.ds.n), np.ones(len(theta), bool))
    k, eps = len(theta), 1e-4
    H = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            def f(si, sj, i=i, j=j):
                t = theta.copy()
                t[i] += si * eps
                t[j] += sj * eps
                return ev.loss(t)
            H[i, j] = (f(1, 1) - f(1, -1) - f(-1, 1) + f(-1, -1)) / (4 * eps * eps)
    # loss = sum r^2 has Hessian ~ 2 J^T J, so cov = s^2 (J^T J)^-1 = 2 s^2 H^-1,
    # s^2 = max(1, reduced chi^2) with a sigma column (the Birge ratio squared)
    s2 = max(1.0, res.loss / (res.n_points - res.n_params))
    cov_theta = 2 * s2 * np.linalg.inv(H)
    v = res.values
    dnat = np.concatenate([v[:4], [v[4] * (1 - v[4] / float(problem.data.hi[0]))]])
    np.testing.assert_allclose(res.stderr, dnat * np.sqrt(np.diag(cov_theta)), rtol=0.05)


@pytest.mark.parametrize("kv, kz0", [(1e3, None), (None, 0.01)])
def test_a_costly_theta_is_evaluated_by_the_closed_form_of_the_same_model(noisy, kv, kz0, monkeypatch):
    """Where the explicit solve is stiff (a large Kv) or long (a small Kz0), as a
    search or a profile walked to a bound meets them, the fit's evaluator runs the
    closed form: its depths are the public ODE solve's to its tolerance."""
    from jaxpen._inference import objective
    from jaxpen._inference.objective import KV_COSTLY, KZ0_COSTLY

    methods = []
    call = objective._cache.call

    def spy(name, f, static, *args, **kw):
        if name == "fit kernel":
            methods.append(static.get("method"))
        return call(name, f, static, *args, **kw)

    monkeypatch.setattr(objective._cache, "call", spy)

    _, res = noisy
    assert kv is None or kv > KV_COSTLY
    assert kz0 is None or kz0 < KZ0_COSTLY
    problem, values = res.problem, dict(zip(res.names, res.values))
    values["Kv[A]"] = kv or values["Kv[A]"]
    values["Kz0[B]"] = kz0 or values["Kz0[B]"]
    ev = Evaluator(problem, np.ones(problem.ds.n), problem.layout.free)(
        problem.layout.to_internal(np.array([values[n] for n in res.names])))
    c, g = problem.ds.columns, problem.ds.group
    ode = jaxpen.penetration(d=c["d"], rho=c["rho"], rho_g=c["rho_g"], phi=c["phi"], h=c["h"], omega=c["omega"],
                             Kv=np.array([values[f"Kv[{x}]"] for x in g]),
                             Kz0=np.array([values[f"Kz0[{x}]"] for x in g]), C=values["C"], method="ode").depth
    assert set(methods) == {"exact"}, methods
    np.testing.assert_allclose(ev.depth, ode, rtol=1e-9)  # the ODE's rtol


def test_levenberg_marquardt_polish_finishes_what_lbfgs_leaves(noisy):
    """L-BFGS stops on a relative loss change; the LM polish then reaches the
    quadratic convergence L-BFGS lacks: a far smaller gradient, few steps."""
    from jaxpen._inference.levenberg_marquardt import levenberg_marquardt
    from jaxpen._inference.optimize import _lbfgs

    _, res = noisy
    problem = res.problem
    theta0, free = problem.layout.start(far_start(["A", "B"])), problem.layout.free
    ev = Evaluator(problem, np.ones(problem.ds.n), free)
    theta, _ = _lbfgs(ev, theta0)
    g_lbfgs = np.linalg.norm(ev.grad(theta))
    polished, steps, ok = levenberg_marquardt(ev, theta)
    assert ok and steps <= 10
    assert np.linalg.norm(ev.grad(polished)) < 1e-3 * g_lbfgs
    # an independent optimiser from the L-BFGS point on the same residuals: scipy's
    # Levenberg-Marquardt (MINPACK) reaches the same optimum
    from scipy.optimize import least_squares

    def at(tf):
        t = theta.copy()
        t[free] = tf
        return ev(t)

    sol = least_squares(lambda tf: at(tf).r, theta[free], jac=lambda tf: at(tf).J, method="lm",
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    np.testing.assert_allclose(polished[free], sol.x, rtol=0, atol=1e-7)  # theta: log K, so 1e-7 relative


@pytest.mark.slow  # compiles the shared-law kernel; the fast tier fits each law through its own
def test_laws_sharing_one_kernel_give_the_static_laws_numbers(noisy):
    """The fit kernel takes the law as data for laws whose parameters are among
    C, chi_max (one compile for all of them): residuals and Jacobian equal those of
    the kernel compiled for the law itself."""
    from jaxpen._inference.objective import _kernel, prepare

    path, _ = noisy
    problem = prepare(jaxpen.load_csv(path), "saturating")
    theta = problem.layout.to_internal([0.4, 0.7, 7.0, 26.0, 0.08, 0.6])
    ev = Evaluator(problem, np.ones(problem.ds.n), np.ones(len(theta), bool))(theta)
    assert ev.static["law"] is not problem.law  # the shared law
    r, J, J_logd, depth, _ = _kernel(jnp.asarray(theta), problem.data, jnp.ones(problem.ds.n), law=problem.law,
                                     n_groups=2, decay=False)
    for got, want in ((ev.r, r), (ev.J, J), (ev.J_logd, J_logd), (ev.depth, depth)):
        np.testing.assert_allclose(got, np.asarray(want), rtol=1e-13, atol=1e-300)


def test_bad_columns_are_refused_by_fit_naming_column_and_index():
    cols = columns(["A"])
    cols["h"] = cols["h"].copy()
    cols["h"][2] = -0.01
    with pytest.raises(jaxpen.DataError, match=r"<columns>, index 2, column 'h': -0.01 is not >= 0"):
        jaxpen.fit(cols)


def test_joint_loss_is_at_most_stepwise_loss(noisy):
    path, res = noisy
    step = jaxpen.fit_stepwise(path)
    assert step.method == "stepwise" and np.isfinite(step.loss)
    assert res.loss <= step.loss
    assert len(step.chi.chi) == 10  # every spun drop has a reference
    assert "Stepwise fit" in res.report(baseline=step)


def test_joint_and_stepwise_are_two_types(noisy):
    """Each kind of fit is its own type, of records, and fit.json gives each back as
    its own kind; only the joint fit refits itself."""
    from dataclasses import fields

    path, res = noisy
    step = jaxpen.fit_stepwise(path)
    assert type(res) is jaxpen.JointFit and type(step) is jaxpen.StepwiseFit
    assert isinstance(res, jaxpen.FitResult) and isinstance(step, jaxpen.FitResult)
    assert len(fields(jaxpen.JointFit)) <= 12 and len(fields(jaxpen.StepwiseFit)) <= 12
    assert not any(hasattr(step, m) for m in ("bootstrap", "profile", "conf_interval", "sample"))
    # the views read the records
    assert res.loss is res.statistics.loss and res.values is res.estimates.values
    assert res.predicted is res.per_drop.predicted and res.converged is res.convergence.converged
    # the step-2 chi points are the drops' chi: chi = C nu through the origin is their slope
    nu, chi = step.chi.nu, step.chi.chi
    assert step.value("C") == pytest.approx(np.sum(nu * chi) / np.sum(nu**2), rel=1e-12)
    back = jaxpen.FitResult.from_dict(step.to_dict())
    assert type(back) is jaxpen.StepwiseFit
    np.testing.assert_array_equal(back.chi.chi, step.chi.chi)
    np.testing.assert_array_equal(back.chi.group, step.chi.group)
    with pytest.raises(ValueError, match="holds a 'stepwise' fit, not one of \\['joint'\\]"):
        jaxpen.JointFit.from_dict(step.to_dict())
    with pytest.raises(TypeError, match="build a JointFit or a StepwiseFit"):
        jaxpen.FitResult(**{f.name: getattr(res, f.name) for f in fields(res)})


def test_fixed_parameters_and_bad_starts(noisy):
    path, _ = noisy
    res = jaxpen.fit(path, fix={"Kv[B]": 0.7})
    p = res.params["Kv[B]"]
    assert p.value == pytest.approx(0.7, rel=1e-14) and p.stderr is None and not p.vary
    assert not res.covariance[res.names.index("Kv[B]")].any() and res.n_params == 4  # no variance
    assert np.isnan(res.stderr[res.names.index("Kv[B]")]) and res.identified
    with pytest.raises(ValueError, match=r"unknown parameter 'Kv\[Z\]'"):
        jaxpen.fit(path, fix={"Kv[Z]": 0.7})
    with pytest.raises(ValueError, match=r"C = 0.5 is outside its allowed range \(0, 0.0984"):
        jaxpen.fit(path, start={"C": 0.5})
    with pytest.raises(ValueError, match="objective must be one of"):
        jaxpen.fit(path, objective="ratio")


# ---- underdetermined and degenerate data --------------------------------------------

def _subset(cols, keep):
    return {k: v[keep] for k, v in cols.items()}


def test_fewer_drops_than_parameters_is_refused_naming_what_to_fix():
    cols = columns(["A"])
    one = _subset(cols, [0])  # one omega = 0 drop: Kv and Kz0 (no spin, so C is not fitted)
    with pytest.raises(ValueError, match=r"1 drop\(s\) for 2 free parameters \(Kv\[A\], Kz0\[A\]\): the fit is "
                                         r"underdetermined\. Fix 1 of them, e.g. --fix 'Kv\[A\]=VALUE'"):
        jaxpen.fit(one)
    jaxpen.fit(one, fix={"Kv[A]": 0.39})  # determined once Kv is fixed


def test_a_group_with_one_height_has_undetermined_kv_and_kz0():
    """Group B has a single omega = 0 drop height and no spin: only one combination
    of its Kv and Kz0 is determined. Their stderr are undetermined (never 0), the
    report and the warnings say which combination and why, group A is unaffected."""
    cols = columns(["A", "B"], noise=0.01, seed=4)
    b = np.flatnonzero(cols["group"] == "B")
    keep = np.concatenate([np.flatnonzero(cols["group"] == "A"), b[[0, 0]]])  # B: one height, twice
    res = jaxpen.fit(_subset(cols, keep))
    assert not res.identified
    for name in ("Kv[B]", "Kz0[B]"):
        assert res.params[name].stderr is None and np.isnan(res.covariance[res.names.index(name)]).all()
    assert all(res.params[n].stderr > 0 for n in ("Kv[A]", "Kz0[A]", "C"))
    note = next(w for w in res.warnings if w.startswith("not determined"))
    assert "Kv[B] and Kz0[B]" in note and "group B has only one omega = 0 drop height" in note
    assert "undetermined" in res.report()
    pred = res.predict()
    assert np.all(np.isnan(pred.stderr[cols["group"][keep] == "B"]))  # depends on the undetermined pair
    assert np.all(np.isfinite(pred.stderr[cols["group"][keep] == "A"]))
    d = json.loads(json.dumps(res.to_dict()))
    assert d["shared"]["C"]["stderr"] > 0 and d["groups"]["B"]["Kv"]["stderr"] is None and d["identified"] is False


def test_exact_fit_without_sigma_has_no_finite_aic():
    cols = columns(["A"])  # noise-free, no sigma column
    res = jaxpen.fit(cols)
    assert res.converged and res.identified and res.loss < 1e-16
    assert np.isnan(res.aic) and np.isnan(res.bic)
    assert "AIC = -   BIC = -" in res.report() and any("AIC and BIC, are undefined" in w for w in res.warnings)


def test_the_force_law_in_katsuragi_durians_terms_is_what_the_trajectory_feels(noisy):
    """d1 and k of each sphere and bed, read off jaxpen.trajectory's motion: at two
    times of a drop without spin, a = g - v^2 / d1 - (k / m) z is two linear
    equations in 1 / d1 and k / m (m = rho pi d^3 / 6). Each standard error is its
    parameter's, relative; a fixed Kv has none."""
    _, res = noisy
    rows = res.force_law()
    c = res.data.columns
    assert len(rows) == len({(g, d, r) for g, d, r in zip(res.data.group, c["d"], c["rho"])})
    for r in rows:
        Kv, Kz0 = res.layout.group_values(res.values, r.group)
        tr = jaxpen.trajectory(r.d, r.rho, r.rho_g, r.phi, 0.1, 0.0, np.array([0.0]), Kv=Kv, Kz0=Kz0, C=0.0, g=r.g)
        t = float(np.ravel(tr.t_stop)[0]) * np.array([0.3, 0.7])
        tr = jaxpen.trajectory(r.d, r.rho, r.rho_g, r.phi, 0.1, 0.0, t, Kv=Kv, Kz0=Kz0, C=0.0, g=r.g)
        z, v, a = (np.asarray(x).ravel() for x in (tr.z, tr.v, tr.a))
        inv_d1, k_over_m = np.linalg.solve(np.column_stack([v**2, z]), r.g - a)
        m = r.rho * np.pi * r.d**3 / 6
        assert r.d1 == pytest.approx(1 / inv_d1, rel=1e-8) and r.k == pytest.approx(m * k_over_m, rel=1e-8)
        for value, se, name in ((r.d1, r.d1_stderr, "Kv"), (r.k, r.k_stderr, "Kz0")):
            p = res.params[f"{name}[{r.group}]"]
            assert se / value == pytest.approx(p.stderr / p.value, rel=1e-12)
    text = res.report()
    assert "Katsuragi-Durian force law" in text and f"{1e3 * rows[0].d1:.5g}" in text and f"{rows[-1].k:.5g}" in text
    fixed = jaxpen.fit(res.data, fix={"Kv[A]": float(res.value("Kv[A]"))})
    assert all(np.isnan(r.d1_stderr) == (r.group == "A") for r in fixed.force_law())


def test_report_without_sigma_gives_the_relative_scatter():
    cols = columns(["A"], noise=0.02, seed=5)
    del cols["sigma"]
    res = jaxpen.fit(cols)
    text = str(res)
    scatter = np.sqrt(res.loss / (res.n_points - res.n_params))
    assert f"residual scatter = {100 * scatter:.3g} % RMS" in text and "reduced chi^2" not in text
    assert "objective: depths" in text and "unweighted" in text
    assert 0.01 < scatter < 0.04  # 2 % noise


# ---- the result object ------------------------------------------------------------

def test_json_round_trip(noisy, tmp_path):
    _, res = noisy
    res.to_json(tmp_path / "fit.json")
    back = jaxpen.FitResult.from_json(tmp_path / "fit.json")
    assert back.names == res.names and back.fixed == res.fixed and back.objective == res.objective
    for key in ("values", "stderr", "covariance", "residuals", "predicted", "predicted_stderr"):
        np.testing.assert_array_equal(getattr(back, key), getattr(res, key))
    assert back.report() == res.report()
    np.testing.assert_array_equal(back.data.columns["delta"], res.data.columns["delta"])
    (tmp_path / "bad.json").write_text('{"spin_law": "linear"}')
    with pytest.raises(ValueError, match="bad.json: not a complete jaxpen fit.json"):
        jaxpen.FitResult.from_json(tmp_path / "bad.json")


@pytest.mark.slow  # compiles the prediction under each transformation
def test_predict_matches_the_fit_and_composes_with_jit_and_vmap(noisy):
    _, res = noisy
    pred = res.predict()
    np.testing.assert_allclose(pred.depth, res.predicted, rtol=1e-12)
    # The fit's errors come from its theta-space Jacobian, predict's from the
    # natural parameters: the same delta method, two computations.
    np.testing.assert_allclose(pred.stderr, res.predicted_stderr, rtol=1e-8)
    c = res.data.columns
    drop = dict(d=c["d"][0], rho=c["rho"][0], rho_g=c["rho_g"][0], phi=c["phi"][0], omega=0.0, group="A")
    h = jnp.array([0.01, 0.1, 0.5])
    eager = res.predict({**drop, "h": h})
    jit_depth = jax.jit(lambda hh: res.predict({**drop, "h": hh}).depth)  # one program for both calls
    jitted = jit_depth(h)
    mapped = jax.vmap(lambda hh: res.predict({**drop, "h": hh}).stderr)(h)
    np.testing.assert_allclose(jitted, eager.depth, rtol=1e-12)
    np.testing.assert_allclose(mapped, eager.stderr, rtol=1e-10)
    with pytest.raises(ValueError, match=r"group\(s\) 'Z' are not groups of this fit"):
        res.predict({**drop, "h": 0.1, "group": "Z"})
    with pytest.raises(ValueError, match="give a 'group' column"):
        res.predict({k: v for k, v in drop.items() if k != "group"} | {"h": 0.1})
    with pytest.raises(jaxpen.DataError, match=r"index 1, column 'h'"):
        res.predict({**drop, "h": np.array([0.1, -0.1])})
    with pytest.raises(Exception, match="h \\(drop height"):
        jit_depth(jnp.array([0.1, -0.1, 0.5])).block_until_ready()


def test_cli_fit_and_predict_keep_every_row(noisy, tmp_path, capsys):
    from jaxpen._cli.main import main

    path, res = noisy
    out = tmp_path / "out"
    assert main(["fit", str(path), "--out", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "Joint fit" in text and "Stepwise fit" in text and "Excluded rows" in text and "objective: depths" in text
    fit = json.loads((out / "fit.json").read_text())
    assert fit["method"] == "joint" and fit["spin_law"] == "linear" and fit["converged"] is True
    assert set(fit["groups"]) == {"A", "B"} and set(fit["groups"]["A"]) == {"Kv", "Kz0"}
    assert set(fit["shared"]["C"]) == {"value", "stderr"} and fit["n_points"] == res.n_points
    for key in ("loss", "iterations", "reduced_chi2", "aic", "bic"):
        assert key in fit and key in fit["stepwise"]
    np.testing.assert_allclose(fit["values"], res.values, rtol=1e-8)
    with open(out / "predictions.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == res.n_points and rows[3]["note"] == "row3" and "delta_pred" in rows[0]
    assert main(["predict", str(path), "--params", str(out / "fit.json"), "--out", str(tmp_path / "p.csv")]) == 0
    with open(tmp_path / "p.csv") as f:
        pred = list(csv.DictReader(f))
    assert len(pred) == res.n_points
    for key in ("delta_pred", "delta_stderr"):
        np.testing.assert_allclose([float(r[key]) for r in pred], [float(r[key]) for r in rows], rtol=1e-8)
    assert main(["fit", str(path), "--out", str(out), "--no-figures", "--objective", "ratios"]) == 0
    assert json.loads((out / "fit.json").read_text())["objective"] == "ratios"


# ---- bootstrap and compare ----------------------------------------------------------

@pytest.mark.slow  # a simulation study
def test_bootstrap_intervals_cover_the_truth(noisy):
    _, res = noisy
    boot = res.bootstrap(100, seed=0)
    assert boot.converged.all() and boot.values.shape == (100, 5)
    t = truth(res)
    assert np.all((boot.low <= t) & (t <= boot.high)), (boot.low, t, boot.high)
    assert np.all(boot.low < res.values) and np.all(res.values < boot.high)
    # the parametric bootstrap's spread and the Gauss-Newton errors agree
    np.testing.assert_allclose(boot.sd, res.stderr, rtol=0.3)
    assert "Bootstrap: 100 resampled data sets (parametric)" in res.report(bootstrap=boot)


@pytest.mark.slow  # compiles the refit twice, vmapped and one by one; fits/paper_analysis.py runs a bootstrap fast
def test_vmapped_bootstrap_equals_a_loop_on_the_same_resamples(noisy, progress_bars):
    from jaxpen._fit.bootstrap import bootstrap

    _, res = noisy
    for scheme in ("parametric", "bayesian"):
        vm = bootstrap(res.problem, res, 3, seed=1, scheme=scheme).values
        loop = bootstrap(res.problem, res, 3, seed=1, scheme=scheme, vmapped=False).values
        np.testing.assert_allclose(vm, loop, rtol=1e-6)
    # each bar counts every refit of every round: the 3, then those not converged yet
    assert len(progress_bars) == 4 and all(d == "jaxpen bootstrap" and n == t >= 3 for d, n, t in progress_bars)


def test_resampling_schemes(noisy):
    from jaxpen._fit.bootstrap import resample

    _, res = noisy
    problem = res.problem
    n = problem.ds.n
    w = resample(problem, res, 5, scheme="cases").weights
    assert w.shape == (5, n) and np.all(w.sum(axis=1) == n) and np.all(w == np.round(w))
    b = resample(problem, res, 5, scheme="bayesian").weights
    assert np.all(b > 0) and np.allclose(b.sum(axis=1), n)
    p = resample(problem, res, 2000, scheme="parametric")
    # New measurements scatter around the model with the stated relative errors
    # times the Birge ratio max(1, sqrt(reduced chi^2)), the scale of the
    # Gauss-Newton errors, and each spun row's reference is the new omega = 0
    # measurement.
    z = (p.log_meas - np.log(res.predicted)) / (problem.rel * max(1.0, np.sqrt(res.reduced_chi2)))
    assert abs(z.std() - 1) < 0.05 and abs(z.mean()) < 0.05
    ref_rows = np.asarray(problem.data.ref)[problem.has_ref]  # each spun row's first reference
    np.testing.assert_allclose(p.log_ref[:, problem.has_ref], p.log_meas[:, ref_rows])
    with pytest.raises(ValueError, match="scheme"):
        res.bootstrap(5, scheme="jackknife")


def test_compare_ranks_the_generating_law_and_writes_its_table(noisy, tmp_path, progress_bars):
    path, res = noisy
    comp = jaxpen.compare(path, folds=2)
    assert progress_bars == [("jaxpen.compare", 18, 18)]  # each of 6 models' fit and its 2 folds' refits
    rows = comp.rows
    assert [r["model"] for r in rows] == ["linear", "linear + decay", "saturating", "saturating + decay",
                                          "rational", "rational + decay"]
    linear = rows[0]
    # The data were made with the linear law: its fit is the one above, and no law
    # with more parameters beats it by more than their AIC penalty allows.
    assert linear["loss"] == pytest.approx(res.loss, rel=1e-9) and linear["k"] == res.n_params
    assert all(r["aic"] >= linear["aic"] - 2 * (r["k"] - linear["k"]) - 1e-6 for r in rows)
    assert all(np.isfinite(r["cv_rmse"]) and r["cv_rmse"] > 0 for r in rows)
    assert comp.best is comp.fits[min(rows, key=lambda r: r["aic"])["model"]]
    text = str(comp)
    assert "CV-RMS(2-fold)" in text and "Lowest AIC" in text
    # the published closed forms, fitted to the same depths, beside the ODE's laws: on
    # data of the ODE they fall behind, and are never the best
    assert [r["model"] for r in comp.baselines] == ["power law (paper)", "Uehara et al. 2003"]
    best = min(x["aic"] for x in rows)
    assert all(r["delta_aic"] == pytest.approx(r["aic"] - best) and r["delta_aic"] > 0 for r in comp.baselines)
    assert "Published laws" in text and comp.best in comp.fits.values()
    comp.to_json(tmp_path / "compare.json")
    written = json.loads((tmp_path / "compare.json").read_text())
    assert len(written) == 8 and [r.get("baseline", False) for r in written] == [False] * 6 + [True] * 2


def test_the_profiles_progress_bar_counts_them_and_progress_false_shows_none(noisy, progress_bars, capsys):
    _, res = noisy
    free = [n for n, f in zip(res.names, res.vary) if f]
    assert res.conf_interval(progress=False).keys() == set(free)
    assert progress_bars == [] and capsys.readouterr().err == ""
    res.conf_interval()  # the profiles kept: only the bar is new
    assert progress_bars == [("jaxpen profiles", len(free), len(free))] and "jaxpen profiles" in capsys.readouterr().err


# ---- outputs are never half-written ---------------------------------------------------

def test_a_failed_write_leaves_the_previous_file_intact(noisy, tmp_path, monkeypatch):
    import jaxpen._fit.result

    _, res = noisy
    path = tmp_path / "fit.json"
    res.to_json(path)
    before = path.read_bytes()

    def dump_half(obj, f, **kw):  # the disk fills up half-way
        f.write(json.dumps(obj)[:100])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(jaxpen._fit.result.json, "dump", dump_half)
    with pytest.raises(OSError):
        res.to_json(path)
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["fit.json"]
    (tmp_path / "cut.json").write_bytes(before[: len(before) // 2])
    with pytest.raises(ValueError, match="cut.json: not a complete jaxpen fit.json"):
        jaxpen.FitResult.from_json(tmp_path / "cut.json")


def test_cli_interrupted_mid_write_keeps_complete_files(noisy, tmp_path, capsys, monkeypatch):
    import jaxpen._files.io
    from jaxpen._cli.main import main

    path, _ = noisy
    out = tmp_path / "out"
    assert main(["fit", str(path), "--out", str(out), "--no-figures"]) == 0
    old = {p.name: p.read_bytes() for p in out.iterdir()}

    class Interrupting:  # Ctrl-C while predictions.csv is being written
        def __init__(self, f, **kw):
            self.rows = 0

        def writerow(self, row):
            self.rows += 1
            if self.rows > 3:
                raise KeyboardInterrupt

    monkeypatch.setattr(jaxpen._files.io.csv, "writer", Interrupting)
    capsys.readouterr()
    assert main(["fit", str(path), "--out", str(out), "--no-figures", "--objective", "ratios"]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted" in err and "Traceback" not in err
    # nothing of the interrupted run is published: the folder is the first run's, whole
    assert {p.name: p.read_bytes() for p in out.iterdir()} == old
    assert jaxpen.FitResult.from_json(out / "fit.json").objective == "depths"
    (out / "cut.json").write_text(old["fit.json"].decode()[:500])
    assert main(["predict", str(path), "--params", str(out / "cut.json")]) == 2
    assert "not a complete jaxpen fit.json" in capsys.readouterr().err


def test_a_notebook_shows_the_fit_as_a_table_with_its_intervals_and_warnings(noisy):
    """`_repr_html_`: a row per parameter with its value, stderr and the profile
    intervals computed so far, as the fit holds them; the warnings and report escaped."""
    from conftest import html_rows

    _, res = noisy
    prof = res.profile("C")
    rows, text = html_rows(res._repr_html_())
    assert rows[0][:4] == ["parameter", "value", "stderr", "rel. err"]
    col = rows[0].index("95% profile interval")
    assert [r[0] for r in rows[1:]] == list(res.names)
    for r, v, se in zip(rows[1:], res.values, res.stderr):
        assert float(r[1]) == pytest.approx(v, rel=1e-4) and float(r[2]) == pytest.approx(se, rel=1e-4)
        assert float(r[3].rstrip("%")) == pytest.approx(100 * se / abs(v), rel=1e-2)
    assert res.profiles[("C", 0.95)] is prof
    for r in rows[1:]:  # the profiles computed so far (C's here; other tests may have computed more)
        p = res.profiles.get((r[0], 0.95))
        if p is None:
            assert r[col] == "-"
        else:
            lo, hi = (float(x) for x in r[col].strip("[]").split(","))
            assert (lo, hi) == (pytest.approx(p.interval.low, rel=1e-4), pytest.approx(p.interval.high, rel=1e-4))
    assert f"chi^2 = {res.loss:.5g}" in text and res.report().splitlines()[0] in text


def test_a_notebook_shows_a_comparison_as_a_table_of_its_rows(noisy):
    from conftest import html_rows

    from jaxpen._studies.compare import Comparison

    _, res = noisy
    row = dict(model="linear", k=res.n_params, loss=res.loss, reduced_chi2=res.reduced_chi2, aic=res.aic,
               delta_aic=0.0, bic=res.bic, cv_rmse=1.25, converged=True, parameters={}, warnings=[])
    comp = Comparison(rows=[row], fits={"linear": res}, folds=3, fixed={}, warnings=("a <tie> & more",))
    rows, text = html_rows(comp._repr_html_())
    assert rows[0][:3] == ["model", "k", "AIC"] and rows[0][6] == "3-fold CV RMS"
    assert rows[1][:3] == ["linear", str(res.n_params), f"{res.aic:.1f}"] and rows[1][6] == "1.25"
    assert "a <tie> & more" in text  # escaped in the HTML, read back as written
    assert repr(comp) == f"<Comparison of 1 models (3-fold CV): lowest AIC linear ({res.aic:.1f}), 1 warnings>"


def test_a_prediction_past_the_beds_floor_warns_naming_the_first_such_drop(noisy):
    _, res = noisy
    c = {k: np.asarray(v) for k, v in res.data.columns.items() if v is not None and k not in ("delta", "sigma")}
    depth = np.asarray(res.predict().depth)
    floor = np.median(depth)  # half the drops reach it
    ds = jaxpen.Dataset.from_columns({**c, "group": res.data.group, "bed_depth": np.full(len(depth), floor)},
                                     measured=False)
    with pytest.warns(UserWarning, match="reaches the bed's floor") as seen:
        pred = res.predict(ds)
    first = int(np.argmax(depth >= floor))
    note = [str(w.message) for w in seen if "floor" in str(w.message)][0]
    assert note.startswith(f"<columns>, index {first}: the model's depth {depth[first]:.4g} m")
    assert note in pred.warnings
    assert f"as {int((depth >= floor).sum())} of {len(depth)} drops do" in note


def test_a_fit_and_its_prediction_as_dataframes(noisy, monkeypatch):
    """to_dataframe holds the fit's own numbers; without pandas, an ImportError names the extra."""
    pd = pytest.importorskip("pandas")
    _, res = noisy
    prof = res.profile("C")
    df = res.to_dataframe()
    assert list(df.index) == list(res.names) and list(df.columns)[:3] == ["value", "stderr", "fitted"]
    np.testing.assert_array_equal(df["value"].to_numpy(), res.values)
    np.testing.assert_array_equal(df["stderr"].to_numpy(), res.stderr)
    assert (df.loc["C", "low_0.95"], df.loc["C", "high_0.95"]) == (prof.interval.low, prof.interval.high)
    assert all(np.isnan(df.loc[n, "low_0.95"]) == ((n, 0.95) not in res.profiles) for n in res.names)
    pred = res.predict()
    pf = pred.to_dataframe()
    assert isinstance(pf, pd.DataFrame) and len(pf) == res.data.n
    np.testing.assert_array_equal(pf["depth"].to_numpy(), np.asarray(pred.depth))
    np.testing.assert_array_equal(pf["extrapolated"].to_numpy(), np.asarray(pred.extrapolated))
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if not installed
    with pytest.raises(ImportError, match=r"jaxpen\[pandas\]"):
        res.to_dataframe()


def test_a_posterior_in_arviz_holds_the_likelihood_and_diagnostics_jaxpen_computes(noisy_fit, monkeypatch):
    """to_arviz of draws made up around the fit (no sampler): the pointwise
    log-likelihood against scipy's normal density of ln delta about the public
    penetration_depth, the sampler's record under ArviZ's names, and ArviZ's R-hat
    and ESS against jaxpen's. Both implement Vehtari et al. (2021) on the same
    numbers: they agree to rounding, not to a statistical tolerance."""
    az = pytest.importorskip("arviz")
    from scipy import stats

    from jaxpen._inference.priors import resolve

    res = noisy_fit
    pri = resolve(res.layout, res.weighted, None)
    rng = np.random.default_rng(5)
    chains, draws = 3, 40
    free = res.layout.free
    z_fit = np.append(res.layout.to_internal(res.values)[free], np.log(1.1))
    internal = z_fit + 0.02 * rng.standard_normal((chains, draws, z_fit.size))
    info = {"steps": rng.integers(1, 16, (chains, draws)), "divergent": rng.random((chains, draws)) < 0.05,
            "acceptance": rng.random((chains, draws)), "tree_depth": rng.integers(1, 5, (chains, draws)),
            "energy": rng.standard_normal((chains, draws)), "step_size": rng.random(chains),
            "warmup": 10, "target_accept": 0.9, "seed": 0, "seconds": 0.0}
    post = jaxpen.Posterior(res, tuple(pri), internal, pri, info)
    idata = post.to_arviz()
    ds = res.data
    cols = ds.columns
    ll = idata.log_likelihood["ln_y"].values
    assert ll.shape == (chains, draws, ds.n)
    for c, k in [(0, 0), (2, 39)]:
        s = {n: post.samples[n][c, k] for n in post.names}
        Kv = np.array([s[f"Kv[{g}]"] for g in ds.group])
        Kz0 = np.array([s[f"Kz0[{g}]"] for g in ds.group])
        model = np.asarray(jaxpen.penetration_depth(cols["d"], cols["rho"], cols["rho_g"], cols["phi"], cols["h"],
                                                    cols["omega"], Kv=Kv, Kz0=Kz0, C=s["C"]))
        sd = s["noise"] * cols["sigma"] / cols["delta"]  # noise in units of the stated errors, on ln delta
        np.testing.assert_allclose(ll[c, k], stats.norm.logpdf(np.log(cols["delta"]), np.log(model), sd),
                                   rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(idata.observed_data["ln_y"].values, np.log(cols["delta"]))
    np.testing.assert_array_equal(idata.constant_data["h"].values, cols["h"])
    stats_ = idata.sample_stats
    np.testing.assert_array_equal(stats_["diverging"].values, info["divergent"])
    np.testing.assert_array_equal(stats_["tree_depth"].values, info["tree_depth"])
    np.testing.assert_array_equal(stats_["step_size"].values[:, 0], info["step_size"])
    for name in post.names:
        np.testing.assert_array_equal(idata.posterior[name].values, post.samples[name])
    rhat, bulk, tail = az.rhat(idata), az.ess(idata, method="bulk"), az.ess(idata, method="tail")
    for name in post.names:
        assert float(rhat[name]) == pytest.approx(post.rhat[name], rel=1e-9)
        assert float(bulk[name]) == pytest.approx(post.ess[name], rel=1e-9)
        assert float(tail[name]) == pytest.approx(post.ess_tail[name], rel=1e-9)
    monkeypatch.setitem(sys.modules, "arviz", None)  # as if not installed
    with pytest.raises(ImportError, match=r"jaxpen\[bayes\]"):
        post.to_arviz()
