"""Calibration of jaxpen's posterior sampler (`JointFit.sample`, run here in
batches by `jaxpen.model.sample_fits`): two simulation studies.

1. Simulation-based calibration (SBC; Talts et al. 2018, arXiv 1804.06788) on a
   small design of the linear law. One bed (d = 25 mm, rho = 8160 kg/m^3 into
   rho_g = 2500, phi = 0.6), 16 drops: 6 heights in 0.002-0.4 m at omega = 0 and,
   at 2 of them, 5 spins with nu evenly spaced up to nu_max = 4. Each simulation
   draws its truth from the prior

       Kv ~ lognormal(0.45, 0.3), Kz0 ~ lognormal(9, 0.3),
       C ~ uniform(0, 1 / nu_max) (the default: its whole valid range),
       noise ~ lognormal(1, 0.3),

   then depths = model depth x exp(noise x 0.02 x N(0, 1)) with a sigma column of
   0.02 x the depth (noise is the residual's standard deviation in units of the
   stated errors), fits them from the default start (as a user would), and
   samples with that same prior (priors= for every parameter). The draws are
   thinned to L evenly spaced ones (L < the ESS: nearly independent), and the
   rank of the truth among them (0..L) is recorded. If the sampler draws from
   the exact posterior the ranks are uniform: per parameter the script reports
   the rank histogram, the chi^2 uniformity test (target p > 0.01), and the
   fraction of simulations with sampler warnings (R-hat >= 1.01, ESS < 400,
   divergences). The histograms are drawn at docs/img/posterior_sbc.png, with
   the 99 % binomial band of a bin's count under uniformity shaded.

2. Frequentist coverage of the credible intervals at a fixed truth, on the drops
   of design A of benchmarks/profile_calibration.py (three spheres, 96 drops,
   nu <= 4, the saturating law; 1.5 % lognormal noise with a sigma column, so the
   true noise is 1) at two truths, Kv = 0.45 and Kz0 = 9 in both:
     A: C = 0.07, chi_max = 0.75 (the profile study's): chi(4) = 0.23 is nearly
        linear (C nu_max / chi_max = 0.37) and the data give chi_max little more
        than a lower bound (the profile interval is open at 1 in 89 % of its
        replicas);
     B: C = 0.08, chi_max = 0.5: chi(4) = 0.24 as in A, C nu_max / chi_max = 0.64,
        so the curvature is seen and chi_max is weakly but two-sidedly identified
        (the fit's stderr ~ 20 % of chi_max).
   Each replica is fitted and sampled with the DEFAULT priors; the script reports
   the fraction of replicas whose 95 % equal-tailed credible interval covers the
   truth (with its binomial standard error sqrt(p (1 - p) / R)), the median
   interval width, and (A) the profile-likelihood intervals' coverage and median
   width from benchmarks/results/profile_calibration.json where that file exists.
   A Bayesian interval need not have frequentist coverage at a fixed truth: where
   the data bound a parameter on one side only (chi_max in A) the interval is the
   prior's range cut by the data, and covers a truth inside it every time.

Every fit of a study shares one design, so its posteriors run as one compiled,
vmapped batch per --batch fits (the last batch padded with copies, so that it
compiles once).

Run:  PYTHONPATH=. python benchmarks/posterior_calibration.py [--only sbc A B] [--sims 200] [--replicas 200]
      [--seed 0] [--quick]

Cost (4 chains x 250 draws after 400 warm-up, 2 cores): the SBC about 5 min for
200 simulations; coverage about 14 s a replica at A (target acceptance 0.8) and 24 s
at B (0.95), 47 and 88 min for 200 with B's profile intervals (7 min): their
posteriors lie on a curved ridge of log C and logit chi_max, where the trees run deep
and a vmapped batch waits for its deepest one.
At B the study also computes every replica's profile-likelihood intervals
(`conf_interval`); at A it reads them from profile_calibration.json. Both studies
report the HPD intervals' coverage beside the equal-tailed ones'.
--quick runs one batch of each study as a smoke check (and a timing) and writes
nothing; otherwise each study's summary and every simulation's ranks and
intervals go under its key ("sbc", "coverage_A", "coverage_B") of
benchmarks/results/posterior_calibration.json (the other keys are kept, so the
studies can run apart), its printed summary to
benchmarks/results/posterior_calibration_<study>.txt, and the SBC figure to
docs/img/posterior_sbc.png. Seeded: the same arguments give the same numbers.
"""

import argparse
import contextlib
import io
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy import stats

import jaxpen
import jaxpen.model
import jaxpen.priors as jp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from profile_calibration import DESIGNS, NOISE, clean, design  # noqa: E402  (study 2 runs on its design A)

ROOT = Path(__file__).resolve().parent.parent
OUT_JSON = ROOT / "benchmarks" / "results" / "posterior_calibration.json"
OUT_TXT = ROOT / "benchmarks" / "results" / "posterior_calibration.txt"
OUT_FIG = ROOT / "docs" / "img" / "posterior_sbc.png"
PROFILE_JSON = ROOT / "benchmarks" / "results" / "profile_calibration.json"
G_ACC = 9.81
COLS0 = ("d", "rho", "rho_g", "phi", "h", "omega")

# ---- study 1: SBC -------------------------------------------------------------------
SBC_SPHERE = (0.025, 8160.0)  # (d [m], rho [kg/m^3])
SBC_HEIGHTS = np.geomspace(0.002, 0.4, 6)
SBC_SPIN_HEIGHTS = SBC_HEIGHTS[[1, 3]]
SBC_NU_MAX, SBC_N_SPIN = 4.0, 5
SBC_REL = 0.02  # stated relative error sigma / delta
SBC_PRIORS = {"Kv[all]": jp.lognormal(0.45, 0.3), "Kz0[all]": jp.lognormal(9.0, 0.3),
              jp.NOISE: jp.lognormal(1.0, 0.3)}  # C: the default uniform over its valid range (added in main)
L_DRAWS = 99  # thinned draws per simulation: ranks 0..99
BINS = 10
BAND = 0.99  # the figure's band: a bin count's central binomial interval under uniformity
P_TARGET = 0.01

# ---- study 2: coverage on design A of profile_calibration.py ------------------------
TRUTHS = {"A": {"Kv[all]": 0.45, "Kz0[all]": 9.0, "C": 0.07, "chi_max": 0.75, jp.NOISE: 1.0},
          "B": {"Kv[all]": 0.45, "Kz0[all]": 9.0, "C": 0.08, "chi_max": 0.5, jp.NOISE: 1.0}}
# NOISE (imported): the relative (lognormal) error of one depth; the sigma column says the same, so noise = 1
NU_MAX_A = DESIGNS["A"]
LEVEL = 0.95
COVER_TARGET = (0.92, 0.98)


def sbc_design():
    """Columns (no delta) of the SBC design: one sphere, omega = 0 at 6 heights, spins at 2."""
    d, rho = SBC_SPHERE
    rows = [(h, 0.0) for h in SBC_HEIGHTS]
    rows += [(h, nu * np.sqrt(2 * G_ACC * h) / d)
             for h in SBC_SPIN_HEIGHTS for nu in np.linspace(SBC_NU_MAX / SBC_N_SPIN, SBC_NU_MAX, SBC_N_SPIN)]
    h, omega = (np.array(c) for c in zip(*rows))
    n = h.size
    return {"d": np.full(n, d), "rho": np.full(n, rho), "rho_g": np.full(n, 2500.0), "phi": np.full(n, 0.6),
            "h": h, "omega": omega}


def model_depths(cols, law, params):
    """Model depths (S, N) of the drops `cols` at S parameter sets {name: (S,)} (one call)."""
    p = {k: np.asarray(v, float)[:, None] for k, v in params.items()}
    return np.asarray(jaxpen.penetration_depth(*(cols[k][None, :] for k in COLS0), spin_law=law, method="exact",
                                               **p))


def fit_quietly(cols, law):
    """jaxpen.fit from the default start, its warnings (misfit, bounds) kept, not printed."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = jaxpen.fit(cols, spin_law=law)
    return res, len(caught)


def batches(n, size):
    """Index arrays of consecutive batches of `size`; the last padded by repeating its first index."""
    for i in range(0, n, size):
        idx = np.arange(i, min(i + size, n))
        yield idx, np.concatenate([idx, np.full(size - idx.size, idx[0])])


def sample_batched(fits, size, sampler, seed, label):
    """Posteriors of `fits` (one design) by sample_fits in batches of `size`."""
    posts = []
    for b, (idx, padded) in enumerate(batches(len(fits), size)):
        t0 = time.perf_counter()
        out = jaxpen.model.sample_fits([fits[i] for i in padded], **sampler, seed=seed * 1_000_003 + b)
        posts += out[:idx.size]
        print(f"  {label} batch {b + 1}: {idx.size} fits x {sampler['chains']} chains "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)
    return posts


def diagnostics(post):
    """(warned, R-hat max, ESS min, divergent count) of one posterior."""
    return (bool(post.warnings), max(post.rhat.values()), min(post.ess.values()),
            int(np.sum(post.info["divergent"])))


def rate(mask):
    """(fraction, binomial standard error, count) of a boolean array."""
    n = mask.size
    p = float(mask.mean()) if n else float("nan")
    return p, float(np.sqrt(p * (1 - p) / n)) if n else float("nan"), n


def warning_record(posts):
    d = [diagnostics(p) for p in posts]
    warned, rh, es, div = (np.array(c) for c in zip(*d))
    return {"warned": warned, "rhat_max": rh, "ess_min": es, "divergent": div}


def warning_summary(rec, chains, draws):
    return {"any_warning": rate(rec["warned"]), "rhat_ge_1.01": rate(rec["rhat_max"] >= 1.01),
            "ess_lt_400": rate(rec["ess_min"] < 400), "divergent_any": rate(rec["divergent"] > 0),
            "divergent_fraction": float(rec["divergent"].sum() / (rec["divergent"].size * chains * draws)),
            "ess_min_median": float(np.median(rec["ess_min"])), "rhat_max_median": float(np.median(rec["rhat_max"]))}


# ---- study 1 ------------------------------------------------------------------------

def run_sbc(S, priors, sampler, batch, seed):
    cols = sbc_design()
    names = list(priors)
    rng = np.random.default_rng([seed, 1])
    truth = {n: priors[n].sample(rng, S) for n in names}
    depth = model_depths(cols, "linear", {"Kv": truth["Kv[all]"], "Kz0": truth["Kz0[all]"], "C": truth["C"]})
    meas = depth * np.exp(truth[jp.NOISE][:, None] * SBC_REL * rng.standard_normal(depth.shape))
    secs = {}
    t0 = time.perf_counter()
    fits, n_warn = zip(*(fit_quietly({**cols, "delta": m, "sigma": SBC_REL * m}, "linear") for m in meas))
    secs["fit"] = time.perf_counter() - t0
    posts = sample_batched(list(fits), batch, dict(sampler, priors=priors), seed * 10 + 1, "SBC")
    secs["sample"] = time.perf_counter() - t0 - secs["fit"]
    assert list(posts[0].names) == names, posts[0].names
    N = sampler["chains"] * sampler["draws"]
    take = np.round(np.linspace(0, N - 1, L_DRAWS)).astype(int)  # evenly spaced over the chains, chain by chain
    ranks = np.array([[int(np.sum(p.samples[n].ravel()[take] < truth[n][s])) for n in names]
                      for s, p in enumerate(posts)])
    rec = {"truth": np.column_stack([truth[n] for n in names]), "ranks": ranks,
           "fit_converged": np.array([f.converged for f in fits]), "fit_warnings": np.array(n_warn),
           **warning_record(posts)}
    return names, rec, secs, len(cols["d"])


def sbc_summary(names, rec, chains, draws):
    S = rec["ranks"].shape[0]
    expected = S / BINS
    out = {"simulations": S, "L": L_DRAWS, "bins": BINS, "expected_per_bin": expected,
           "fit_converged": rate(rec["fit_converged"]),
           "ess_min_below_L": rate(rec["ess_min"] < L_DRAWS),
           "warnings": warning_summary(rec, chains, draws), "params": {}}
    for j, n in enumerate(names):
        counts = np.bincount(rec["ranks"][:, j] * BINS // (L_DRAWS + 1), minlength=BINS)
        chi2 = float(np.sum((counts - expected) ** 2 / expected))
        warned = rec["warned"]
        out["params"][n] = {"histogram": counts.tolist(), "chi2": chi2, "dof": BINS - 1,
                            "p_value": float(stats.chi2.sf(chi2, BINS - 1)),
                            "mean_rank": float(rec["ranks"][:, j].mean() / L_DRAWS),
                            # the same test over the simulations without a warning: is a failure theirs?
                            "p_value_no_warning": _chi2_p(rec["ranks"][~warned, j])}
    return out


def _chi2_p(ranks):
    if ranks.size < 5 * BINS:
        return float("nan")
    counts = np.bincount(ranks * BINS // (L_DRAWS + 1), minlength=BINS)
    e = ranks.size / BINS
    return float(stats.chi2.sf(np.sum((counts - e) ** 2 / e), BINS - 1))


def sbc_figure(names, s, path):
    """The rank histograms, one panel a parameter, with the band a uniform histogram's bins fall in."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    S = s["simulations"]
    lo, hi = stats.binom.ppf([(1 - BAND) / 2, (1 + BAND) / 2], S, 1 / BINS)
    math_name = {"Kv[all]": r"$K_v$", "Kz0[all]": r"$K_{z0}$", "C": r"$C$", jp.NOISE: r"noise $s$"}
    fig = Figure(figsize=(7.0, 2.1), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(names), sharey=True)
    edges = np.arange(BINS + 1) * (L_DRAWS + 1) / BINS
    for ax, n in zip(axes, names):
        ax.axhspan(lo, hi, color="0.85", lw=0, zorder=0)
        ax.axhline(S / BINS, color="0.45", lw=0.8, zorder=1)
        ax.stairs(s["params"][n]["histogram"], edges, fill=True, color="#1f77b4", alpha=0.3, lw=0, zorder=2)
        ax.stairs(s["params"][n]["histogram"], edges, color="#1f77b4", lw=1.2, zorder=3)
        ax.set_xlim(0, L_DRAWS + 1)
        ax.set_xlabel(f"rank of {math_name.get(n, n)}", fontsize=9)
        ax.text(0.03, 0.97, f"p = {s['params'][n]['p_value']:.2f}", transform=ax.transAxes, ha="left", va="top",
                fontsize=7.5)
        ax.tick_params(labelsize=8)
    axes[0].set_ylabel("simulations", fontsize=9)
    axes[0].set_ylim(0, max(hi, max(max(p["histogram"]) for p in s["params"].values())) * 1.25)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=200)


def print_sbc(names, s, prior_text, sampler, n_drops):
    print(f"\nStudy 1, SBC: {s['simulations']} simulations of one bed ({n_drops} drops, nu <= {SBC_NU_MAX:g}, "
          f"linear law, sigma = {SBC_REL:g} x depth); {sampler['chains']} chains x {sampler['draws']} draws after "
          f"{sampler['warmup']} warm-up (target acceptance {sampler['target_accept']:g}), thinned to L = {L_DRAWS}")
    print("prior (truth and sampler): " + ", ".join(f"{n} ~ {prior_text[n]}" for n in names))
    print(f"rank histograms ({BINS} bins, {s['expected_per_bin']:g} expected per bin), chi^2 uniformity test "
          f"({BINS - 1} dof; target p > {P_TARGET}):")
    print(f"{'parameter':<10} {'chi2':>6} {'p':>7} {'p(no warn)':>10} {'mean rank':>9}  histogram")
    for n, p in s["params"].items():
        print(f"{n:<10} {p['chi2']:>6.1f} {p['p_value']:>7.3f} {p['p_value_no_warning']:>10.3f} "
              f"{p['mean_rank']:>9.3f}  {' '.join(f'{c:3d}' for c in p['histogram'])}")
    print_warnings(s["warnings"])
    print(f"fits converged: {s['fit_converged'][0]:.3f}; simulations with min ESS < L = {L_DRAWS}: "
          f"{s['ess_min_below_L'][0]:.3f}")


def print_warnings(w):
    f = lambda t: f"{t[0]:.3f}"
    print(f"sampler warnings: any {f(w['any_warning'])} (R-hat >= 1.01 {f(w['rhat_ge_1.01'])}, ESS < 400 "
          f"{f(w['ess_lt_400'])}, divergences {f(w['divergent_any'])}); divergent transitions "
          f"{w['divergent_fraction']:.2e} of all; median min ESS {w['ess_min_median']:.0f}, median max R-hat "
          f"{w['rhat_max_median']:.4f}")


# ---- study 2 ------------------------------------------------------------------------

def run_coverage(which, R, sampler, batch, seed):
    cols = design(NU_MAX_A)
    truth = TRUTHS[which]
    depth = model_depths(cols, "saturating", {"Kv": [truth["Kv[all]"]], "Kz0": [truth["Kz0[all]"]],
                                              "C": [truth["C"]], "chi_max": [truth["chi_max"]]})[0]
    # design A keeps the stream of the committed study; B gets its own
    rng = np.random.default_rng([seed, 2] if which == "A" else [seed, 2, ord(which)])
    meas = depth * np.exp(NOISE * rng.standard_normal((R, depth.size)))
    secs = {}
    t0 = time.perf_counter()
    fits, n_warn = zip(*(fit_quietly({**cols, "delta": m, "sigma": NOISE * m}, "saturating") for m in meas))
    secs["fit"] = time.perf_counter() - t0
    prof = {}
    if which != "A":  # A's profile intervals come from profile_calibration.py's study of the same replicas
        t1 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            iv = [f.conf_interval(level=LEVEL) for f in fits]
        fitted = [n for n in truth if n in iv[0]]  # every parameter but the noise
        prof = {key: np.array([[getattr(i[n], attr) for n in fitted] for i in iv])
                for key, attr in (("prof_lo", "low"), ("prof_hi", "high"), ("prof_open_hi", "open_high"))}
        secs["profile"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    posts = sample_batched(list(fits), batch, sampler, seed * 10 + 2 + 10_000 * (which != "A"), f"coverage {which}")
    secs["sample"] = time.perf_counter() - t1
    names = list(truth)
    assert list(posts[0].names) == names, posts[0].names
    iv = np.array([[p.interval(n, LEVEL) for n in names] for p in posts])  # (R, P, 2)
    hpd = np.array([[p.interval(n, LEVEL, kind="hpd") for n in names] for p in posts])
    rec = {"low": iv[..., 0], "high": iv[..., 1], "hpd_low": hpd[..., 0], "hpd_high": hpd[..., 1],
           "median": np.array([[p.median(n) for n in names] for p in posts]),
           "chi_max_above_0.95": np.array([float(np.mean(p.samples["chi_max"] > 0.95)) for p in posts]),
           "fit_value": np.array([[f.params[n].value for n in names[:-1]] for f in fits]),
           "fit_converged": np.array([f.converged for f in fits]), "fit_warnings": np.array(n_warn),
           **prof, **warning_record(posts)}
    return names, rec, secs, len(cols["d"])


def interval_stats(lo, hi, t, prefix=""):
    """Coverage of the truth t by the intervals (lo, hi) (R,), the misses on each side and the median width."""
    return {f"{prefix}coverage": rate((lo <= t) & (t <= hi)), f"{prefix}miss_low": rate(t < lo),
            f"{prefix}miss_high": rate(t > hi), f"{prefix}median_width": float(np.median(hi - lo))}


def own_profile(which, names, rec):
    """The profile intervals' coverage and median width per fitted parameter, from the study's own replicas."""
    return {n: {**interval_stats(rec["prof_lo"][:, j], rec["prof_hi"][:, j], TRUTHS[which][n]),
                "open_high": float(np.mean(rec["prof_open_hi"][:, j]))}
            for j, n in enumerate(names[:rec["prof_lo"].shape[1]])}


def profile_reference(names):
    """Design A's profile coverage and median width per parameter, from profile_calibration.json."""
    if not PROFILE_JSON.exists():
        return None
    A = json.loads(PROFILE_JSON.read_text())["designs"]["A"]
    lo, hi = (np.array(A["replicas"][k], float) for k in ("prof_lo", "prof_hi"))
    order = list(A["summary"]["params"])
    return {n: {"coverage": A["summary"]["params"][n]["profile"],
                "median_width": float(np.nanmedian(hi[:, order.index(n)] - lo[:, order.index(n)])),
                "open_high": A["summary"]["params"][n]["open_high"][0]}
            for n in names if n in order}


def coverage_summary(which, names, rec, chains, draws):
    truth = np.array([TRUTHS[which][n] for n in names])
    cover = (rec["low"] <= truth) & (truth <= rec["high"])
    warned = rec["warned"]
    chi = names.index("chi_max")
    out = {"replicas": int(cover.shape[0]), "level": LEVEL, "fit_converged": rate(rec["fit_converged"]),
           "warnings": warning_summary(rec, chains, draws), "params": {},
           "chi_max_high_above_0.99": rate(rec["high"][:, chi] > 0.99),
           "chi_max_posterior_above_0.95_mean": float(np.mean(rec["chi_max_above_0.95"])),
           "chi_max_low_quantiles": np.quantile(rec["low"][:, chi], [0.1, 0.5, 0.9]).tolist()}
    for j, n in enumerate(names):
        out["params"][n] = {"truth": TRUTHS[which][n], "coverage_no_warning": rate(cover[~warned, j]),
                            **interval_stats(rec["low"][:, j], rec["high"][:, j], truth[j]),
                            **interval_stats(rec["hpd_low"][:, j], rec["hpd_high"][:, j], truth[j], "hpd_"),
                            "median_of_medians": float(np.median(rec["median"][:, j]))}
    out["profile"] = profile_reference(names) if which == "A" else own_profile(which, names, rec)
    return out


def print_coverage(which, s, sampler, n_drops):
    fmt = lambda t: f"{t[0]:.3f}+-{t[1]:.3f}"
    t = TRUTHS[which]
    print(f"\nStudy 2, coverage at truth {which} (C = {t['C']:g}, chi_max = {t['chi_max']:g}): {s['replicas']} "
          f"replicas of design A's drops ({n_drops} drops, nu <= {NU_MAX_A:g}, saturating law, {NOISE:g} noise with "
          f"sigma column), default priors; {sampler['chains']} chains x {sampler['draws']} draws after "
          f"{sampler['warmup']} warm-up (target acceptance {sampler['target_accept']:g})")
    source = ("benchmarks/results/profile_calibration.json, design A" if which == "A" else
              "conf_interval of the same replicas' fits")
    print(f"{LEVEL:.0%} credible intervals, equal-tailed and highest-density (HPD): coverage +- binomial s.e. "
          f"(target {COVER_TARGET[0]}-{COVER_TARGET[1]}); profile-likelihood intervals: {source}")
    prof = s["profile"] or {}
    print(f"{'parameter':<10} {'truth':>6} {'coverage':>12} {'cov|no warn':>12} {'miss lo':>7} {'miss hi':>7} "
          f"{'width':>8} {'HPD cov':>12} {'HPD lo':>6} {'HPD hi':>6} {'HPD width':>9} {'profile cov':>12} "
          f"{'prof width':>10}")
    for n, p in s["params"].items():
        q = prof.get(n)
        pc = fmt(q["coverage"]) if q else "-"
        pw = f"{q['median_width']:.4g}" if q else "-"
        print(f"{n:<10} {p['truth']:>6g} {fmt(p['coverage']):>12} {fmt(p['coverage_no_warning']):>12} "
              f"{p['miss_low'][0]:>7.3f} {p['miss_high'][0]:>7.3f} {p['median_width']:>8.4g} "
              f"{fmt(p['hpd_coverage']):>12} {p['hpd_miss_low'][0]:>6.3f} {p['hpd_miss_high'][0]:>6.3f} "
              f"{p['hpd_median_width']:>9.4g} {pc:>12} {pw:>10}")
    lq = s["chi_max_low_quantiles"]
    print(f"chi_max: upper end > 0.99 in {s['chi_max_high_above_0.99'][0]:.3f} of the replicas; mean posterior mass "
          f"above 0.95 {s['chi_max_posterior_above_0.95_mean']:.3f}; lower end 10/50/90 % quantiles "
          f"{lq[0]:.3f} / {lq[1]:.3f} / {lq[2]:.3f}")
    if "chi_max" in prof:
        print(f"(the profile's chi_max interval is open at 1 in {prof['chi_max']['open_high']:.3f} of its replicas; "
              "its width there runs to the bound)")
    print_warnings(s["warnings"])
    print(f"fits converged: {s['fit_converged'][0]:.3f}")


class Tee(io.TextIOBase):
    """stdout, also kept."""

    def __init__(self, stream):
        self.stream, self.kept = stream, io.StringIO()

    def write(self, s):
        self.kept.write(s)
        return self.stream.write(s)

    def flush(self):
        self.stream.flush()


STUDIES = ("sbc", "A", "B")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", choices=STUDIES, default=list(STUDIES),
                    help="the studies to run: sbc (study 1), A and B (study 2 at each truth); default all")
    ap.add_argument("--sims", type=int, default=200, help="SBC simulations (study 1)")
    ap.add_argument("--replicas", type=int, default=200, help="coverage replicas (study 2, each truth)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", type=int, default=25, help="SBC fits per compiled sample_fits call")
    ap.add_argument("--coverage-batch", type=int, default=10, help="coverage fits per compiled sample_fits call")
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--draws", type=int, default=250, help="draws per chain after warm-up")
    ap.add_argument("--warmup", type=int, default=400)
    ap.add_argument("--target-accept", type=float, default=0.95,
                    help="the warm-up's target acceptance rate (default 0.95, JointFit.sample's)")
    ap.add_argument("--quick", action="store_true", help="one batch of each study as a smoke check; nothing written")
    a = ap.parse_args()
    if a.chains * a.draws < 2 * L_DRAWS:
        raise SystemExit(f"chains x draws must be at least {2 * L_DRAWS} to thin to L = {L_DRAWS}")
    out = json.loads(OUT_JSON.read_text()) if OUT_JSON.exists() and not a.quick else {}
    for study in (s for s in STUDIES if s in a.only):
        tee = Tee(sys.stdout)
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(tee):
            key, result = (run_sbc_study if study == "sbc" else run_coverage_study)(a, study)
            print(f"wall time {time.perf_counter() - t0:.0f} s")
        if a.quick:
            continue
        out[key] = {"seed": a.seed, **result}
        OUT_JSON.parent.mkdir(exist_ok=True)
        OUT_JSON.write_text(json.dumps(clean(out), indent=1, allow_nan=False) + "\n")
        txt = OUT_TXT.with_name(f"{OUT_TXT.stem}_{study}.txt")
        txt.write_text(tee.kept.getvalue())
        print(f"wrote {OUT_JSON} [{key}]\nwrote {txt}" + (f"\nwrote {OUT_FIG}" if study == "sbc" else ""))


def sampler_of(a):
    return {"chains": a.chains, "draws": a.draws, "warmup": a.warmup, "target_accept": a.target_accept}


def run_sbc_study(a, _):
    S = a.batch if a.quick else a.sims
    sampler = sampler_of(a)
    # C's prior: the default one, uniform over the linear law's valid range (0, 1 / nu_max) of this design
    cols = sbc_design()
    delta = model_depths(cols, "linear", {"Kv": [0.45], "Kz0": [9.0], "C": [0.1]})[0]
    pilot, _ = fit_quietly({**cols, "delta": delta, "sigma": SBC_REL * delta}, "linear")
    c_prior = jp.default_priors(pilot.layout, True)["C"]
    priors = {"Kv[all]": SBC_PRIORS["Kv[all]"], "Kz0[all]": SBC_PRIORS["Kz0[all]"], "C": c_prior,
              jp.NOISE: SBC_PRIORS[jp.NOISE]}
    t0 = time.perf_counter()
    names, rec, secs, n_drops = run_sbc(S, priors, sampler, a.batch, a.seed)
    s1 = sbc_summary(names, rec, a.chains, a.draws)
    secs["total"] = time.perf_counter() - t0
    print_sbc(names, s1, {n: str(p) for n, p in priors.items()}, sampler, n_drops)
    print(f"seconds: fit {secs['fit']:.0f}, sample {secs['sample']:.0f}, study 1 total {secs['total']:.0f}", flush=True)
    if not a.quick:
        sbc_figure(names, s1, OUT_FIG)
    return "sbc", {"sampler": sampler, "batch": a.batch,
                   "design": {"n_drops": n_drops, "nu_max": SBC_NU_MAX, "rel_sigma": SBC_REL,
                              "sphere": SBC_SPHERE, "heights": SBC_HEIGHTS.tolist(),
                              "spin_heights": SBC_SPIN_HEIGHTS.tolist()},
                   "priors": {n: p.to_dict() for n, p in priors.items()}, "names": names, "summary": s1,
                   "seconds": secs, "simulations": {k: np.asarray(v).tolist() for k, v in rec.items()}}


def run_coverage_study(a, which):
    R = a.coverage_batch if a.quick else a.replicas
    sampler = sampler_of(a)
    t0 = time.perf_counter()
    names, rec, secs, n_drops = run_coverage(which, R, sampler, a.coverage_batch, a.seed)
    s2 = coverage_summary(which, names, rec, a.chains, a.draws)
    secs["total"] = time.perf_counter() - t0
    print_coverage(which, s2, sampler, n_drops)
    print(f"seconds: fit {secs['fit']:.0f}, profile {secs.get('profile', 0):.0f}, sample {secs['sample']:.0f}, "
          f"study 2 total {secs['total']:.0f}", flush=True)
    return f"coverage_{which}", {"sampler": sampler, "batch": a.coverage_batch,
                                 "design": {"drops": "A", "n_drops": n_drops, "nu_max": NU_MAX_A, "noise": NOISE},
                                 "truth": TRUTHS[which], "names": names, "summary": s2, "seconds": secs,
                                 "replicas": {k: np.asarray(v).tolist() for k, v in rec.items()}}


if __name__ == "__main__":
    main()
