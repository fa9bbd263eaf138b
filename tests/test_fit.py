"""Inverse fitting: recovery of known parameters, uncertainties, the stepwise
baseline, the command line's outputs."""

import csv
import json

import numpy as np
import pytest

import jaxpen
from jaxpen import _fit
from jaxpen._data import load_csv

TRUTH = {"A": (0.39, 7.2), "B": (0.68, 26.84)}
C_TRUE = 0.06
FAR = {"A": (2.5, 1.5), "B": (0.1, 90.0)}  # starting values far from the truth


def _design(groups):
    rows = []
    beds = {"A": (0.025, 8160.0, 2500.0, 0.6, [0.005, 0.02, 0.08, 0.3, 1.0], [(0.02, [3.0, 6.0, 9.0]), (0.3, [4.0, 8.0, 10.0])]),
            "B": (0.015, 7865.0, 2600.0, 0.554, [0.005, 0.01, 0.05, 0.2, 0.6], [(0.01, [50.0, 100.0, 200.0, 300.0])])}
    for g in groups:
        d, rho, rho_g, phi, hs, spins = beds[g]
        rows += [(g, d, rho, rho_g, phi, h, 0.0) for h in hs]
        rows += [(g, d, rho, rho_g, phi, h, w) for h, ws in spins for w in ws]
    return rows


def _write(path, groups, noise=0.0, seed=0):
    rows = _design(groups)
    g, d, rho, rho_g, phi, h, w = (np.array(c) for c in zip(*rows))
    Kv = np.array([TRUTH[x][0] for x in g])
    Kz0 = np.array([TRUTH[x][1] for x in g])
    delta = np.asarray(jaxpen.penetration_depth(d, rho, rho_g, phi, h, w, Kv=Kv, Kz0=Kz0, C=C_TRUE))
    rng = np.random.default_rng(seed)
    header = ["group", "d", "rho", "rho_g", "phi", "h", "omega", "delta", "note"]
    if noise:
        delta = delta * np.exp(noise * rng.standard_normal(delta.shape))
        header.insert(8, "sigma")
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(header)
        for i in range(len(g)):
            vals = [g[i], d[i], rho[i], rho_g[i], phi[i], h[i], w[i], repr(float(delta[i]))]
            if noise:
                vals.append(repr(float(noise * delta[i])))
            wr.writerow(vals + [f"row{i}"])
    return path


def _truth_vector(problem):
    return np.array([TRUTH[n[n.index("[") + 1:-1]][0 if n.startswith("Kv") else 1] if "[" in n else C_TRUE
                     for n in problem.names])


def _far_start(problem):
    return (np.array([FAR[g][0] for g in problem.groups]), np.array([FAR[g][1] for g in problem.groups]),
            np.array([0.9 * float(problem.data.hi[0])]))


@pytest.fixture(scope="module")
def noisy(tmp_path_factory):
    path = _write(tmp_path_factory.mktemp("d") / "noisy.csv", ["A", "B"], noise=0.01, seed=3)
    problem = _fit.prepare(load_csv(path))
    return path, problem, _fit.fit_joint(problem, _far_start(problem))


@pytest.mark.parametrize("groups", [["A"], ["A", "B"]])
def test_noise_free_data_are_recovered_from_far_start(tmp_path, groups):
    problem = _fit.prepare(load_csv(_write(tmp_path / "exact.csv", groups)))
    fit = _fit.fit_joint(problem, _far_start(problem))
    assert fit.converged, fit.iterations
    np.testing.assert_allclose(fit.values, _truth_vector(problem), rtol=1e-6)
    assert fit.loss < 1e-16


def test_noisy_data_recovered_within_three_standard_errors(noisy):
    _, problem, fit = noisy
    assert fit.converged and fit.weighted
    z = (fit.values - _truth_vector(problem)) / fit.stderr
    assert np.all(np.abs(z) < 3), dict(zip(fit.names, z))
    assert 0.3 < fit.reduced_chi2 < 3
    np.testing.assert_allclose(np.diag(fit.corr), 1.0)


def test_standard_errors_match_finite_difference_hessian(noisy):
    _, problem, fit = noisy
    theta = _fit.theta_of(problem, fit.values)
    ev = _fit._Evaluator(problem, np.ones(problem.ds.n), np.ones(len(theta), bool))
    k, eps = len(theta), 1e-4
    H = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            def f(si, sj):
                t = theta.copy()
                t[i] += si * eps
                t[j] += sj * eps
                return ev.loss(t)
            H[i, j] = (f(1, 1) - f(1, -1) - f(-1, 1) + f(-1, -1)) / (4 * eps * eps)
    # loss = sum r^2 has Hessian ~ 2 J^T J, so cov = s^2 (J^T J)^-1 = 2 s^2 H^-1.
    s2 = fit.loss / (fit.n_points - fit.n_params)
    cov_theta = 2 * s2 * np.linalg.inv(H)
    dnat = np.concatenate([fit.values[:4], [fit.values[4] * (1 - fit.values[4] / float(problem.data.hi[0]))]])
    se_hessian = dnat * np.sqrt(np.diag(cov_theta))
    np.testing.assert_allclose(fit.stderr, se_hessian, rtol=0.05)


def test_joint_loss_is_at_most_stepwise_loss(noisy):
    _, problem, fit = noisy
    step = _fit.fit_stepwise(problem)
    assert step.method == "stepwise" and np.isfinite(step.loss)
    assert fit.loss <= step.loss
    assert len(step.extra["chi"]) == int(np.sum(problem.ds.columns["omega"] != 0))


def test_fixed_parameter_is_held(noisy):
    _, problem, _ = noisy
    fit = _fit.fit_joint(problem, fixed={"Kv[B]": 0.7})
    assert fit.value("Kv[B]") == pytest.approx(0.7, rel=1e-14) and np.isnan(fit.stderr[problem.names.index("Kv[B]")])
    with pytest.raises(ValueError, match="cannot fix"):
        _fit.fit_joint(problem, fixed={"Kv[Z]": 0.7})


def test_cli_fit_and_predict_keep_every_row(noisy, tmp_path, capsys):
    from jaxpen._cli import main

    path, problem, _ = noisy
    out = tmp_path / "out"
    assert main(["fit", str(path), "--out", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "Joint fit" in text and "Stepwise fit" in text and "Excluded rows" in text
    fit = json.loads((out / "fit.json").read_text())
    assert fit["method"] == "joint" and fit["spin_law"] == "linear" and fit["converged"] is True
    assert set(fit["groups"]) == {"A", "B"} and set(fit["groups"]["A"]) == {"Kv", "Kz0"}
    assert set(fit["shared"]["C"]) == {"value", "stderr"} and fit["n_points"] == problem.ds.n
    for key in ("loss", "iterations", "reduced_chi2", "aic", "bic"):
        assert key in fit and key in fit["stepwise"]
    with open(out / "predictions.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == problem.ds.n and rows[3]["note"] == "row3" and "delta_pred" in rows[0]
    assert main(["predict", str(path), "--params", str(out / "fit.json"), "--out", str(tmp_path / "p.csv")]) == 0
    with open(tmp_path / "p.csv") as f:
        pred = list(csv.DictReader(f))
    assert len(pred) == problem.ds.n
    np.testing.assert_allclose([float(r["delta_pred"]) for r in pred], [float(r["delta_pred"]) for r in rows], rtol=1e-12)
    # Prediction errors: the fit's (theta space, from the fit's Jacobian) and
    # predict's (natural parameters, a separate Jacobian) are the same delta method.
    se_fit = np.array([float(r["delta_stderr"]) for r in rows])
    se_pred = np.array([float(r["delta_stderr"]) for r in pred])
    assert np.all(se_fit > 0)
    np.testing.assert_allclose(se_pred, se_fit, rtol=1e-8)


def test_bootstrap_intervals_cover_the_truth(noisy):
    _, problem, fit = noisy
    boot = _fit.bootstrap(problem, fit, _fit.resample(problem, fit, 100, seed=0))
    assert boot["converged"].all()
    truth = _truth_vector(problem)
    assert np.all((boot["low"] <= truth) & (truth <= boot["high"])), (boot["low"], truth, boot["high"])
    assert np.all(boot["low"] < fit.values) and np.all(fit.values < boot["high"])


def test_vmapped_bootstrap_equals_a_loop_on_the_same_resamples(noisy):
    _, problem, fit = noisy
    for scheme in ("parametric", "bayesian"):
        samples = _fit.resample(problem, fit, 3, seed=1, scheme=scheme)
        vm = _fit.bootstrap(problem, fit, samples)["values"]
        loop = _fit.bootstrap(problem, fit, samples, vmapped=False)["values"]
        np.testing.assert_allclose(vm, loop, rtol=1e-6)


def test_resampling_schemes(noisy):
    _, problem, fit = noisy
    n = problem.ds.n
    w = _fit.resample(problem, fit, 5, scheme="cases").weights
    assert w.shape == (5, n) and np.all(w.sum(axis=1) == n) and np.all(w == np.round(w))
    b = _fit.resample(problem, fit, 5, scheme="bayesian").weights
    assert np.all(b > 0) and np.allclose(b.sum(axis=1), n)
    p = _fit.resample(problem, fit, 2000, scheme="parametric")
    ratio = np.asarray(problem.data.is_ratio)
    # New measurements scatter around the model with the stated relative errors,
    # and each ratio row's reference is the new omega = 0 measurement.
    z = (p.log_meas - np.log(fit.predicted)) / problem.rel
    assert abs(z.std() - 1) < 0.05 and abs(z.mean()) < 0.05
    ref_rows = problem.ref_matrix[ratio].argmax(axis=1)
    np.testing.assert_allclose(p.log_ref[:, ratio], p.log_meas[:, ref_rows])
    with pytest.raises(ValueError, match="scheme"):
        _fit.resample(problem, fit, 5, scheme="jackknife")


def test_compare_ranks_the_generating_law_and_writes_its_table(noisy, tmp_path):
    from jaxpen import _compare

    path, problem, fit = noisy
    rows = _compare.run(problem.ds, tmp_path, folds=2, figures=False)
    assert [r["model"] for r in rows] == ["linear", "linear + decay", "saturating", "saturating + decay",
                                          "rational", "rational + decay"]
    linear = rows[0]
    # The data were made with the linear law: its joint fit is the one above, and
    # no law with more parameters beats it by more than their AIC penalty allows.
    assert linear["loss"] == pytest.approx(fit.loss, rel=1e-9) and linear["k"] == fit.n_params
    assert all(r["aic"] >= linear["aic"] - 2 * (r["k"] - linear["k"]) - 1e-6 for r in rows)
    assert all(np.isfinite(r["cv_rmse"]) and r["cv_rmse"] > 0 for r in rows)
    text = (tmp_path / "compare.txt").read_text()
    assert "CV-RMS(2-fold)" in text and "Lowest AIC" in text
    assert len(json.loads((tmp_path / "compare.json").read_text())) == 6
