"""Experiment planning: the information matrix against finite differences of the
closed form (scipy's Lambert W), D-optimality by the Kiefer-Wolfowitz equivalence
theorem, a fit's information carried over, law discrimination against a fit of the
rival law, the plan CSV fitted back, errors for bad limits, the command line, and a
small simulation of the predicted errors."""

import csv
import itertools

import numpy as np
import pytest
from scipy import stats
from scipy.special import lambertw, polygamma

import jaxpen
from jaxpen._cli.main import main
from jaxpen._studies.criteria import _Information

SPHERES = [(0.02, 14920.0), (0.08, 1150.0)]
BED = (2500.0, 0.6)
LIMITS = jaxpen.Limits(spheres=SPHERES, bed=BED, h=(0.002, 0.412), omega=(0.0, 10.0), grid=(8, 5))
TRUTH = {"Kv": 0.39, "Kz0": 7.2, "C": 0.08}
NOISE = 0.02


def log_depth_oracle(cols, Kv, Kz0, C, g=9.81):
    """log depth [m] from the Lambert-W closed form of docs/physics.md (scipy), chi = C nu."""
    d, rho, rho_g, phi, h, w = (np.asarray(cols[k], float) for k in ("d", "rho", "rho_g", "phi", "h", "omega"))
    L = np.pi * rho * d / (6 * rho_g * phi)
    Kz = Kz0 * (1 - C * w * d / np.sqrt(2 * g * h))
    r, u0 = 2 * Kv / Kz, 2 * h / L
    xi = -(1 + r - r * Kv * u0) * np.exp(-(1 + r))
    return np.log(L * (1 / Kz + (1 + lambertw(xi, 0).real) / (2 * Kv)))


def oracle_rows(cols, p=(0.39, 7.2, 0.08), step=1e-6):
    """d log depth / d log p (N, 3) by central differences in float64."""
    p = np.asarray(p, float)
    out = []
    for k in range(3):
        hi, lo = p.copy(), p.copy()
        hi[k] *= 1 + step
        lo[k] *= 1 - step
        out.append((log_depth_oracle(cols, *hi) - log_depth_oracle(cols, *lo)) / (2 * step))
    return np.array(out).T


def grid_columns(grid=(8, 5)):
    """The candidate grid as a user would write it: spheres x log h x linear omega."""
    rows = [(d, rho, h, w) for d, rho in SPHERES for h in np.geomspace(0.002, 0.412, grid[0])
            for w in np.linspace(0, 10, grid[1])]
    a = np.array(rows)
    return dict(group=np.full(len(a), "plan"), d=a[:, 0], rho=a[:, 1], rho_g=np.full(len(a), BED[0]),
                phi=np.full(len(a), BED[1]), h=a[:, 2], omega=a[:, 3])


def oracle_stderr(cols, noise=NOISE, p=(0.39, 7.2, 0.08)):
    U = oracle_rows(cols, p) / noise
    return np.sqrt(np.diag(np.linalg.inv(U.T @ U))) * np.asarray(p)


@pytest.fixture(scope="module")
def d_plan():
    return jaxpen.plan(TRUTH, 30, LIMITS, noise=NOISE, criterion=jaxpen.DOptimal())


def test_predicted_stderr_matches_finite_differences_of_the_closed_form():
    cols = {k: v[::7] for k, v in grid_columns().items()}  # 12 drops of both spheres, every spin
    got = jaxpen.predicted_stderr(TRUTH, cols, noise=NOISE)
    assert list(got) == ["Kv[plan]", "Kz0[plan]", "C"]
    np.testing.assert_allclose(list(got.values()), oracle_stderr(cols), rtol=1e-6)


def test_d_optimal_plan_meets_the_equivalence_theorem(d_plan):
    cols = d_plan.columns
    np.testing.assert_allclose(d_plan.stderr_after, oracle_stderr(cols), rtol=1e-6)
    # Kiefer-Wolfowitz: under the D-optimal design measure M, max_x u(x)^T M^-1 u(x) = P
    # over the candidates (attained at the support). An exact n-drop design is within rounding of the weights.
    U = oracle_rows(grid_columns())
    Un = oracle_rows(cols)
    M = Un.T @ Un / len(Un)
    sens = np.einsum("ij,jk,ik->i", U, np.linalg.inv(M), U)
    assert 3.0 - 1e-6 <= sens.max() <= 3.0 * 1.02, sens.max()
    # and it beats random designs of the same size drawn from the same grid
    rng = np.random.default_rng(0)
    logdet = np.linalg.slogdet(Un.T @ Un)[1]
    for _ in range(50):
        Ur = U[rng.integers(len(U), size=len(Un))]
        assert np.linalg.slogdet(Ur.T @ Ur)[1] < logdet


def test_one_parameter_plan_shrinks_it_and_keeps_the_others(d_plan):
    p = jaxpen.plan(TRUTH, 30, LIMITS, noise=NOISE, criterion=jaxpen.COptimal("C", keep=1.5))
    se_c, se_d = oracle_stderr(p.columns), oracle_stderr(d_plan.columns)
    assert se_c[2] < 0.95 * se_d[2]
    assert np.all(se_c[:2] <= 1.5 * se_d[:2] * (1 + 1e-9))
    np.testing.assert_allclose(p.stderr_after, se_c, rtol=1e-6)
    a = jaxpen.plan(TRUTH, 30, LIMITS, noise=NOISE, criterion=jaxpen.AOptimal())
    rel = lambda se: np.sum((se / np.array([0.39, 7.2, 0.08])) ** 2)
    assert rel(oracle_stderr(a.columns)) <= rel(se_d) * (1 + 1e-9)


def test_plan_from_a_fit_holds_its_information(noisy_fit):
    res = noisy_fit
    limits = jaxpen.Limits(spheres=[(0.025, 8160.0)], h=(0.005, 1.0), omega=(0.0, 60.0), grid=(6, 4))
    kw = dict(group="A", criterion=jaxpen.COptimal("C"))
    inside = jaxpen.plan(res, 6, limits, **kw)  # by default within the data's range in (H~0, nu)
    assert not inside.drops["extrapolated"].any()
    assert not res.predict({**{k: inside.drops[k] for k in ("d", "rho", "rho_g", "phi", "h", "omega", "g")},
                            "group": "A"}).extrapolated.any()
    with pytest.warns(UserWarning, match="planned drops lie outside the fitted data's range"):
        p = jaxpen.plan(res, 6, limits, extrapolate=True, **kw)  # nu up to 4, the data's reach 0.36
    assert p.drops["extrapolated"].any() and "extrapolated" in p.report()
    assert p.names == res.names and p.group == "A"
    assert p.limits.bed == (2500.0, 0.6) and limits.bed is None  # the group's bed, from the data
    np.testing.assert_allclose(p.stderr_before, res.stderr, rtol=1e-5)
    assert np.all(p.stderr_after <= p.stderr_before * (1 + 1e-12))
    assert p.stderr_after[res.names.index("C")] < 0.95 * p.stderr_before[res.names.index("C")]
    # group B's parameters gain only through the shared C
    for nm in ("Kv[B]", "Kz0[B]"):
        assert p.stderr_after[res.names.index(nm)] >= 0.5 * p.stderr_before[res.names.index(nm)]
    labels = [c.get_label() for c in p.figure().axes[0].collections]
    assert labels[0] == "existing data, group A (11)" and labels[1] == f"valid candidates ({p.n_valid})"
    rel = res.data.columns["sigma"] / res.data.columns["delta"]
    assert p.noise == pytest.approx(np.median(rel) * np.sqrt(res.reduced_chi2))
    with pytest.raises(ValueError, match=r"groups \['A', 'B'\]; say which bed"):
        jaxpen.plan(res, 4, jaxpen.Limits(spheres=[(0.025, 8160.0)], h=(0.005, 1.0), omega=(0.0, 10.0)))


@pytest.fixture(scope="module")
def disc_plan():
    truth = {**TRUTH, "chi_max": 0.4}
    return truth, jaxpen.plan(truth, 8, LIMITS, spin_law="saturating", noise=NOISE,
                              criterion=jaxpen.TOptimal("linear"))


@pytest.mark.slow  # a plan and a fit of the saturating law of their own; the D, A and C criteria stay fast
def test_discrimination_statistic_is_the_rival_laws_best_fit(disc_plan):
    truth, p = disc_plan

    def statistic(cols):
        depth = jaxpen.penetration_depth(cols["d"], cols["rho"], cols["rho_g"], cols["phi"], cols["h"],
                                         cols["omega"], Kv=0.39, Kz0=7.2, spin_law="saturating", C=0.08,
                                         chi_max=0.4)
        rival = jaxpen.fit({**cols, "delta": np.asarray(depth)}, spin_law="linear",
                           start={"Kv[plan]": 0.39, "Kz0[plan]": 7.2, "C": 0.05})
        return rival.loss / NOISE**2

    assert p.discrimination == pytest.approx(statistic(p.columns), rel=1e-6)
    # far more telling than the same number of drops spread like the paper's (omega 0..10 at fixed heights)
    paper = grid_columns()
    pick = np.isin(paper["h"], np.geomspace(0.002, 0.412, 8)[[0, 7]]) & (paper["omega"] > 0)
    assert pick.sum() == 16
    spread = {k: v[pick][::2] for k, v in paper.items()}
    assert p.discrimination > 3 * statistic(spread)


def test_plan_csv_is_filled_in_and_fitted(tmp_path):
    p = jaxpen.plan(TRUTH, 8, LIMITS, noise=NOISE)
    p.to_csv(tmp_path / "plan.csv")
    rows = list(csv.DictReader(open(tmp_path / "plan.csv")))
    assert len(rows) == 8 and "delta" not in rows[0]
    rng = np.random.default_rng(5)
    for r in rows:
        r["delta"] = float(r["delta_pred"]) * np.exp(NOISE * rng.standard_normal())
    with open(tmp_path / "measured.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    res = jaxpen.fit(jaxpen.load_csv(tmp_path / "measured.csv"))
    # each error ~ N(0, stderr_after^2) to first order: all three within z = 3.59 of it but with
    # chance 1e-3 (two-sided, Bonferroni over the three)
    z = stats.norm.isf(1e-3 / 6)
    for nm, true in zip(res.names, (0.39, 7.2, 0.08)):
        assert abs(res.value(nm) - true) < z * p.stderr_after[p.names.index(nm)]
    # the predicted depths are the ODE's
    depth = jaxpen.penetration_depth(p.drops["d"], p.drops["rho"], BED[0], BED[1], p.drops["h"], p.drops["omega"],
                                     Kv=0.39, Kz0=7.2, C=0.08)
    np.testing.assert_allclose(p.drops["delta_pred"], depth, rtol=1e-12)


def test_validity_is_a_hard_constraint():
    limits = jaxpen.Limits(**LIMITS._asdict() | dict(omega=(0.0, 60.0), chi_margin=0.5))
    p = jaxpen.plan(TRUTH, 10, limits, noise=NOISE, criterion=jaxpen.COptimal("C"))
    assert p.n_valid < p.n_candidates
    assert np.all(np.abs(0.08 * p.drops["nu"]) <= 0.5) and np.all(np.abs(p.drops["chi"]) <= 0.5)


def test_a_plan_on_a_fit_of_data_with_a_bed_depth_keeps_above_its_floor(noisy_fit):
    c = {k: np.asarray(v) for k, v in noisy_fit.data.columns.items() if v is not None}
    floor = 1.5 * float(c["delta"].max())  # the deepest drop inside the bed
    ds = jaxpen.Dataset.from_columns({**c, "group": noisy_fit.data.group, "bed_depth": np.full(len(c["d"]), floor)})
    res = jaxpen.fit(ds, start={p.name: p.value for p in noisy_fit.params.values() if p.vary})
    limits = jaxpen.Limits(spheres=[(0.025, 8160.0)], h=(0.005, 1.0), omega=(0.0, 10.0), grid=(6, 4))
    p = jaxpen.plan(res, 4, limits, group="A")
    assert limits.bed_depth is None and p.limits.bed_depth == floor and np.all(p.drops["delta_pred"] < floor)


def test_the_beds_floor_is_a_hard_constraint(d_plan):
    """With a floor between the candidates' depths (the Lambert-W oracle), below the
    deepest drops of the unbounded plan, every planned drop and every candidate kept
    stops above it, and the candidates kept are those whose depth lies above it."""
    depths = np.sort(np.exp(log_depth_oracle(LIMITS.candidates("plan"), **TRUTH)))
    k = np.searchsorted(depths, np.median(d_plan.drops["delta_pred"]))
    floor = float(0.5 * (depths[k - 1] + depths[k]))
    limits = jaxpen.Limits(**LIMITS._asdict() | dict(bed_depth=floor))
    p = jaxpen.plan(TRUTH, 30, limits, noise=NOISE, criterion=jaxpen.DOptimal())
    above = np.exp(log_depth_oracle(limits.candidates("plan"), **TRUTH)) < floor
    assert 0 < p.n_valid == int(above.sum()) < p.n_candidates
    assert np.all(p.drops["delta_pred"] < floor)
    assert np.all(np.exp(log_depth_oracle(p.candidates, **TRUTH)) < floor)
    with pytest.raises(ValueError, match=r"every candidate's model depth reaches the floor \(bed_depth = 0.001 m\)"):
        jaxpen.plan(TRUTH, 5, jaxpen.Limits(**LIMITS._asdict() | dict(bed_depth=0.001)), noise=NOISE)


@pytest.mark.parametrize("change, message", [
    ({"h": (0.4, 0.01)}, r"h = \(0.4, 0.01\) is an empty range"),
    ({"h": (0.0, 0.1)}, r"h = \(0, 0.1\) must be > 0"),
    ({"omega": (-1.0, 10.0)}, "must be >= 0"),
    ({"spheres": []}, "spheres is empty"),
    ({"spheres": [(0.02, -1.0)]}, "must have d > 0 and rho > 0"),
    ({"bed": (2500.0, 1.2)}, "0 < phi < 1"),
    ({"chi_margin": 1.0}, r"chi_margin = 1.0 must be in \(0, 1\)"),
    ({"grid": (8, 0)}, "must be two counts >= 1"),
    ({"g": -9.81}, "must be a positive acceleration"),
    ({"bed_depth": 0.0}, r"bed_depth = 0.0 must be a positive depth \[m\]"),
])
def test_bad_limits_are_refused_by_name(change, message):
    with pytest.raises(ValueError, match=message):
        jaxpen.Limits(**LIMITS._asdict() | dict(**change))


@pytest.mark.parametrize("change, error, message", [
    ({"n": 0}, ValueError, "n must be an integer >= 1"),
    ({"n": 2.5}, ValueError, "n must be an integer >= 1"),
    ({"limits": jaxpen.Limits(**LIMITS._asdict() | dict(omega=(2000.0, 3000.0)))}, ValueError,
     r"no valid drop within the limits: \|chi\(nu\)\| > 0.9"),
    ({"limits": dict(spheres=SPHERES, bed=BED, h=(0.002, 0.412), omega=(0.0, 10.0))}, TypeError,
     "limits must be a jaxpen.Limits"),
    ({"criterion": "D"}, TypeError, r"criterion must be DOptimal\(\), AOptimal\(\), COptimal\(parameter\) or "
                                    r"TOptimal\(against\), got 'D'"),
    ({"criterion": jaxpen.COptimal("E")}, ValueError,
     r"COptimal\('E'\) names no parameter planned for; choose one of \['Kv\[plan\]', 'Kz0\[plan\]', 'C'\]"),
    ({"criterion": jaxpen.TOptimal("linear")}, ValueError, "against = 'linear' is the law planned for"),
    ({"noise": None}, ValueError, "give noise="),
    ({"knowledge": {"Kv": 0.39, "C": 0.08}}, ValueError, r"needs values of \['Kv', 'Kz0', 'C'\]"),
])
def test_bad_plans_are_refused_by_name(change, error, message):
    kw = {"knowledge": TRUTH, "n": 5, "limits": LIMITS, "noise": NOISE, **change}
    with pytest.raises(error, match=message):
        jaxpen.plan(kw.pop("knowledge"), kw.pop("n"), kw.pop("limits"), **kw)


@pytest.mark.parametrize("make, error, message", [
    (lambda: jaxpen.COptimal("C", keep=0.5), ValueError, "COptimal: keep = 0.5 must be >= 1"),
    (lambda: jaxpen.COptimal("C", keep="two"), ValueError, "must be a number >= 1"),
    (lambda: jaxpen.COptimal(""), ValueError, "parameter is empty"),
    (lambda: jaxpen.COptimal(2), TypeError, "must be a parameter name"),
    (lambda: jaxpen.TOptimal("quadratic"), ValueError, "unknown spin_law 'quadratic'"),
])
def test_bad_criteria_are_refused_when_made(make, error, message):
    with pytest.raises(error, match=message):
        make()


def test_cli_plan_writes_csv_report_and_figure(tmp_path, capsys):
    args = ["plan", "--n", "8", "--values", "Kv=0.39,Kz0=7.2,C=0.08", "--noise", "0.02", "--sphere", "0.02,14920",
            "--sphere", "0.08,1150", "--bed", "2500,0.6", "--h-range", "0.002,0.412", "--omega-range", "0,10",
            "--grid", "8,5", "--out", str(tmp_path / "p")]
    assert main(args) == 0
    assert {f.name for f in (tmp_path / "p").iterdir()} == {"plan.csv", "plan.txt", "plan.png"}
    assert "D-optimal" in capsys.readouterr().out
    assert main(args[:-6] + ["--h-range", "0.4,0.01", "--omega-range", "0,10", "--out", str(tmp_path / "q")]) == 2
    assert "empty range" in capsys.readouterr().err and not (tmp_path / "q").exists()
    assert main(args[:-2] + ["--sphere", "0.02", "--out", str(tmp_path / "q")]) == 2
    assert "--sphere expects d,rho" in capsys.readouterr().err


def inverse(F):
    """F^-1, or inf everywhere for a singular F (a design that cannot determine every parameter)."""
    return np.linalg.inv(F) if np.linalg.matrix_rank(F) == len(F) else np.full(F.shape, np.inf)


def brute_force(F0, U, n, value, feasible=lambda F: True):
    """The least value(F) over every multiset of n rows of U (repeats allowed) whose F is feasible."""
    designs = itertools.combinations_with_replacement(range(len(U)), n)
    return min(value(F) for F in (F0 + U[list(c)].T @ U[list(c)] for c in designs) if feasible(F))


def criteria_against_enumeration(seed, keep=1.2, k=1):
    """One random problem (4 drops from 7 candidates, P = 3; with prior information F0
    for an even seed): checks D and C, and says whether A and C found the optimum."""
    rng = np.random.default_rng(seed)
    U = rng.normal(size=(7, 3)) * rng.uniform(0.3, 3.0, size=3)
    F0 = np.zeros((3, 3)) if seed % 2 else (lambda R: R.T @ R)(0.5 * rng.normal(size=(2, 3)))
    info = _Information(F0=F0, U=U, n=4, planned=("a", "b", "c"))

    def F(design):
        return F0 + U[design].T @ U[design]

    def d_value(F):
        return -np.linalg.slogdet(F)[1]

    def a_value(F):
        return np.trace(inverse(F))

    d = jaxpen.DOptimal()._choose(info)[0]
    assert d_value(F(d)) == pytest.approx(brute_force(F0, U, 4, d_value), rel=1e-9)
    a = jaxpen.AOptimal()._choose(info)[0]
    a_hit = a_value(F(a)) == pytest.approx(brute_force(F0, U, 4, a_value), rel=1e-9)
    # C: least variance of parameter k, the others' within keep x their value under the D-optimal design
    # (the one found above: it is D-optimal, and where two designs tie for D their variances differ)
    limit = keep**2 * np.diag(inverse(F(d)))

    def feasible(F):
        return all(inverse(F)[j, j] <= limit[j] for j in range(3) if j != k)

    c = jaxpen.COptimal("b", keep=keep)._choose(info)[0]
    assert feasible(F(c)) and inverse(F(c))[k, k] <= inverse(F(d))[k, k]  # the search starts at d
    c_hit = inverse(F(c))[k, k] == pytest.approx(brute_force(F0, U, 4, lambda F: inverse(F)[k, k], feasible),
                                                 rel=1e-9)
    return a_hit, c_hit


def test_criteria_find_the_optimum_of_a_small_information_matrix_by_enumeration():
    """D, A and C on 40 random problems against an enumeration of every design. The
    exchange search is local, so A and C may stop short of the optimum on a few (here
    A on 2, C on 3); D finds it on all."""
    hits = np.array([criteria_against_enumeration(seed) for seed in range(40)])
    assert np.all(hits.sum(axis=0) >= 36), hits.sum(axis=0)


def test_cli_maps_its_flags_to_a_criterion(monkeypatch, capsys):
    class StandIn:
        def save(self, out, figure=True):
            return []

    seen = []
    monkeypatch.setattr(jaxpen, "plan", lambda *a, **kw: seen.append(kw["criterion"]) or StandIn())
    args = ["plan", "--n", "3", "--values", "Kv=0.39,Kz0=7.2,C=0.08", "--noise", "0.02", "--sphere", "0.02,14920",
            "--bed", "2500,0.6", "--h-range", "0.01,0.4", "--omega-range", "0,10"]
    for flags, want in [([], jaxpen.DOptimal()), (["--criterion", "A"], jaxpen.AOptimal()),
                        (["--criterion", "C"], jaxpen.COptimal("C", keep=2.0)),
                        (["--criterion", "Kv", "--keep", "1.5"], jaxpen.COptimal("Kv", keep=1.5)),
                        (["--criterion", "discriminate", "--against", "saturating"], jaxpen.TOptimal("saturating"))]:
        seen.clear()
        assert main(args + flags) == 0 and seen == [want]
    for flags, message in [
        (["--against", "saturating"], "--against applies to --criterion discriminate only, not --criterion D"),
        (["--criterion", "A", "--keep", "1.5"], "--keep applies to a one-parameter criterion"),
        (["--criterion", "discriminate"], "--criterion discriminate needs --against"),
        (["--criterion", "discriminate", "--against", "linear"], "is the law planned for"),
        (["--criterion", "discriminate", "--against", "cubic"], "unknown spin_law 'cubic'"),
        (["--criterion", "C", "--keep", "0.5"], "keep = 0.5 must be >= 1"),
    ]:
        monkeypatch.undo()
        assert main(args + flags) == 2
        assert message in capsys.readouterr().err


REPLICAS = 64


@pytest.mark.slow  # a simulation study: 2 x 64 refits
def test_predicted_errors_hold_in_a_small_simulation(d_plan):
    """The benchmark (benchmarks/plan_validation.py) at small size: replicas of the
    D-optimal plan and of a paper-like design (omega 0..10 at fixed heights), refitted."""
    rng = np.random.default_rng(11)
    paper = grid_columns()
    pick = np.isin(paper["h"], np.geomspace(0.002, 0.412, 8)[[0, 3, 7]])
    paper = {k: v[pick] for k, v in paper.items()}  # 30 drops: 2 spheres x 3 heights x 5 spins
    R, truth = REPLICAS, np.array([0.39, 7.2, 0.08])
    err = {}
    for name, cols in (("plan", d_plan.columns), ("paper", paper)):
        depth = np.asarray(jaxpen.penetration_depth(cols["d"], cols["rho"], cols["rho_g"], cols["phi"], cols["h"],
                                                    cols["omega"], Kv=0.39, Kz0=7.2, C=0.08))
        err[name] = np.array([jaxpen.fit({**cols, "delta": depth * np.exp(NOISE * rng.standard_normal(depth.size))},
                                         start={"Kv[plan]": 0.39, "Kz0[plan]": 7.2, "C": 0.08}).values - truth
                              for _ in range(R)])
    # 7 checks below share a 1e-3 chance of failing when the predictions hold (Bonferroni)
    a = 1e-3 / 7
    # an error ~ N(0, s^2) (first order in the noise; its bias, < 0.15 s in 400 replicas, adds < 1.2 % to the RMS)
    # gives R RMS^2 / s^2 ~ chi2_R: RMS / s within 0.68 .. 1.35 for R = 64, each parameter and design
    lo, hi = np.sqrt(stats.chi2.ppf([a / 2, 1 - a / 2], R) / R)
    for name, se in (("plan", d_plan.stderr_after), ("paper", oracle_stderr(paper))):
        ratio = np.sqrt(np.mean(err[name] ** 2, axis=0)) / se
        assert np.all((lo < ratio) & (ratio < hi)), (name, ratio, lo, hi)
    # the plan beats the paper design on the D criterion, predicted and simulated: with S = E'E of
    # the R x 3 errors ~ Wishart_3(R, Sigma), det S / det Sigma is a product of independent chi2_R,
    # chi2_(R-1), chi2_(R-2) (Bartlett), so log(det S_paper / det S_plan) is the predicted
    # log(det Sigma_paper / det Sigma_plan) plus a difference of two such sums of log chi^2, of
    # variance 2 sum trigamma(nu / 2) (sd 0.44 for R = 64), about normal; predicted 2.16
    logdet = lambda cols: np.linalg.slogdet(oracle_rows(cols).T @ oracle_rows(cols))[1]
    gain = logdet(d_plan.columns) - logdet(paper)  # Sigma = noise^2 diag(p) (U'U)^-1 diag(p): p, noise cancel
    sd = np.sqrt(2 * np.sum(polygamma(1, (R - np.arange(3)) / 2)))
    z = stats.norm.isf(a / 2)
    assert gain > z * sd, (gain, sd)  # so a simulation of the predicted errors shows the plan ahead
    got = np.linalg.slogdet(err["paper"].T @ err["paper"])[1] - np.linalg.slogdet(err["plan"].T @ err["plan"])[1]
    assert 0 < got and abs(got - gain) < z * sd, (got, gain, sd)


def test_a_notebook_shows_the_plan_as_its_standard_errors_now_and_after(d_plan):
    from conftest import html_rows

    rows, text = html_rows(d_plan._repr_html_())
    assert rows[0] == ["parameter", "assumed value", "stderr now", f"stderr with the {len(d_plan.drops['d'])} drops"]
    for r, n, v, a in zip(rows[1:], d_plan.names, d_plan.values, d_plan.stderr_after):
        assert r[0] == n and float(r[1]) == pytest.approx(v, rel=1e-4) and float(r[3]) == pytest.approx(a, rel=1e-4)
    assert d_plan.report().splitlines()[0] in text
    n = len(d_plan.drops["d"])
    assert repr(d_plan).startswith(f"<Plan of {n} drops for group {d_plan.group} ({type(d_plan.criterion).__name__}")
