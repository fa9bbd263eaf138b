"""Benchmark: the posterior sampler (`JointFit.sample`: NUTS from blackjax, window
adaptation with a dense mass matrix, vmapped chains in one jitted program) against
emcee's affine-invariant ensemble on the same log density, at equal effective samples.

Run:  pip install -e '.[bayes,bench]'
      PYTHONPATH=. python benchmarks/bench_sample.py [--draws 1000] [--chains 4] [--warmup 1000]
                   [--repeats 2] [--walkers 32] [--burn 1000] [--pilot 5000] [--max-seconds 240]

(PYTHONPATH=. so that the tree's own jaxpen is imported; the header prints which.)

Data: the shipped example (`jaxpen.load_example()`, 92 drops, groups "dem" and
"experiment") with Kv[dem] fixed (`jaxpen.EXAMPLE_FIXED`); the posterior of the 4
free parameters and the noise scale (K = 5) under jaxpen's default priors.

NUTS: `fit.sample(draws, chains, warmup, seed)`: a first call (seed --seed) that
compiles, timed on its own, then --repeats calls with seeds --seed + 1, ... (the
same compiled program), each timed by `post.info["seconds"]` (the sampler call,
warm-up included). Its min ESS is the smallest rank-normalised bulk ESS over the
parameters (`post.ess`); the reference for the comparison is the fastest timed call.

emcee: `emcee.EnsembleSampler(vectorize=True)` on `jax.jit(jax.vmap(lp.fn))` of
`jaxpen.model.log_posterior(fit)` (the density `sample` runs on), called on a numpy
array of walkers and returning a numpy array; compiled for both batch shapes emcee
uses (all walkers at the start, half of them per stretch move) before any timing.
The walkers start in a ball of radius ~1e-3 around lp.start (the fit, internal
scale); --burn steps are discarded (timed, and counted in its time, as NUTS's
warm-up is in its); then
  pilot:  --pilot steps, timed; its ESS rate (min ESS per second of production);
  target: a fresh run (new seed): burn-in, then the steps the pilot's rate says
          reach the NUTS reference's min ESS (+5 %), extended by the shortfall
          while the measured min ESS is below it. Skipped, and the time
          extrapolated from the pilot, when the pilot predicts over --max-seconds.
The ESS of emcee is `jaxpen.model.ess` (NUTS's estimator) on the walkers taken as
chains. The walkers of an ensemble are not independent chains (each move uses the
others), so emcee's own estimate, n_walkers * n_steps / tau with tau from
`get_autocorr_time` (the walker-averaged autocorrelation), is reported beside it.

Agreement: the posterior median and sd of every parameter (natural scale) of the
NUTS reference and the emcee target run, their difference over its Monte Carlo
error (normal approximations: se(median) = sqrt(pi/2) sd / sqrt(ESS), se(sd) =
sd / sqrt(2 ESS), each sampler's per-parameter ESS, emcee's the smaller of its two
estimates); |z| <= 4 counts as agreeing.

Disturbance: beside each timing, the CPU the rest of the machine used meanwhile
(busy jiffies of /proc/stat less this process's own, in cores) and the load average;
a timing with other processes busy is flagged in the table.

Output: the table and the details, to stdout and benchmarks/results/bench_sample.txt;
the numbers to benchmarks/results/bench_sample.json.
"""

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import emcee
import jax
import numpy as np

import jaxpen
import jaxpen.model

TARGET_S = 30.0  # NUTS, 4 chains x 1000 draws (1000 warm-up steps), after compiling
AGREE_Z = 4.0
BUSY = 0.5  # other processes using more than this many cores during a timing: flagged
HERE = Path(__file__).resolve().parent
LINES = []


def say(text=""):
    print(text, flush=True)
    LINES.append(text)


class Clock:
    """Wall and CPU time of a section, and what the rest of the machine did meanwhile:
    `others` = average cores busy in other processes (Linux /proc; NaN elsewhere)."""

    @staticmethod
    def _busy():
        try:
            with open("/proc/stat") as f:
                v = [int(x) for x in f.readline().split()[1:]]
            total_busy = sum(v) - v[3] - (v[4] if len(v) > 4 else 0)  # all but idle and iowait
            with open("/proc/self/stat") as f:
                s = f.read().rsplit(")", 1)[1].split()
            return total_busy, int(s[11]) + int(s[12])  # utime + stime, all threads
        except (OSError, ValueError, IndexError):
            return math.nan, math.nan

    def __enter__(self):
        self.b0, self.m0 = self._busy()
        self.c0, self.t0 = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.t0
        self.cpu = time.process_time() - self.c0
        b1, m1 = self._busy()
        hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        self.others = max(0.0, ((b1 - self.b0) - (m1 - self.m0)) / hz / self.wall) if self.wall > 0 else math.nan
        self.load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
        return False

    @classmethod
    def merge(cls, clocks):
        """One Clock of several sections: their sums, the wall-weighted other cores, the last load."""
        c = cls()
        c.wall, c.cpu = sum(k.wall for k in clocks), sum(k.cpu for k in clocks)
        c.others = sum(k.others * k.wall for k in clocks) / c.wall
        c.load = clocks[-1].load
        return c

    def note(self):
        return f"cpu {self.cpu:.1f} s, other processes {self.others:.2f} cores, load {self.load:.2f}"

    def record(self):
        return {"wall_s": self.wall, "cpu_s": self.cpu, "other_cores": self.others, "load1": self.load}


def se_median_sd(x, ess):
    sd = float(np.std(x, ddof=1))
    return sd, math.sqrt(math.pi / 2) * sd / math.sqrt(ess), sd / math.sqrt(2 * ess)


def nuts_run(fit, a, seed):
    with Clock() as clk:
        post = fit.sample(draws=a.draws, chains=a.chains, warmup=a.warmup, seed=seed)
    ess = {n: float(v) for n, v in post.ess.items()}
    rhat = {n: float(v) for n, v in post.rhat.items()}
    steps = np.asarray(post.info["steps"])
    return {"seed": seed, "seconds": float(post.info["seconds"]), "clock": clk, "ess": ess, "rhat": rhat,
            "min_ess": min(ess.values()), "max_rhat": max(rhat.values()),
            "divergent": int(np.sum(post.info["divergent"])), "grad_evals": int(steps.sum()),
            "mean_steps": float(steps.mean()), "step_size": np.asarray(post.info["step_size"]).tolist(),
            "samples": post.samples, "names": post.names}


class Emcee:
    """emcee on the jitted, vmapped log density."""

    def __init__(self, lp, walkers):
        f = jax.jit(jax.vmap(lp.fn))
        self.logp = lambda z: np.asarray(f(z), dtype=float)
        self.lp, self.walkers, self.K = lp, walkers, len(lp.start)

    def compile(self, seed):
        p0 = self.ball(seed)
        with Clock() as clk:
            for n in sorted({self.walkers, self.walkers // 2, self.walkers - self.walkers // 2}):
                self.logp(p0[:n])
        return clk

    def ball(self, seed):
        rng = np.random.default_rng(seed)
        return self.lp.start + 1e-3 * rng.standard_normal((self.walkers, self.K))

    def start(self, seed, burn):
        s = emcee.EnsembleSampler(self.walkers, self.K, self.logp, vectorize=True)
        s.random_state = np.random.RandomState(seed).get_state()
        with Clock() as clk:
            state = s.run_mcmc(self.ball(seed), burn)
        tau_burn = s.get_autocorr_time(tol=0)
        s.reset()
        return s, state, clk, tau_burn

    def measure(self, s, thin):
        chain = s.get_chain(thin=thin)  # (steps, walkers, K)
        nat = np.asarray(self.lp.to_natural(chain))
        x = {n: nat[..., i].T for i, n in enumerate(self.lp.names)}  # (walkers, steps)
        ess = {n: float(jaxpen.model.ess(v)) for n, v in x.items()}
        rhat = {n: float(jaxpen.model.rhat(v)) for n, v in x.items()}
        steps = s.iteration
        tau = s.get_autocorr_time(tol=0)
        ess_tau = {n: float(self.walkers * steps / t) for n, t in zip(self.lp.names, tau)}
        return {"steps": int(steps), "thin": thin, "ess": ess, "rhat": rhat, "min_ess": min(ess.values()),
                "max_rhat": max(rhat.values()), "tau": dict(zip(self.lp.names, map(float, tau))),
                "ess_tau": ess_tau, "min_ess_tau": min(ess_tau.values()),
                "steps_over_50tau": float(steps / (50 * max(tau))),
                "acceptance": float(np.mean(s.acceptance_fraction)), "evals": int(self.walkers * steps),
                "samples": {n: v.ravel() for n, v in x.items()}}


def thin_for(walkers, steps, max_values):
    return max(1, math.ceil(walkers * steps / max_values))


def fmt_dict(d, spec=".0f"):
    return ", ".join(f"{n} {v:{spec}}" for n, v in d.items())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--warmup", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0, help="NUTS's compiling call; the timed ones take seed + 1, ...")
    ap.add_argument("--repeats", type=int, default=2, help="timed NUTS calls after the compiling one")
    ap.add_argument("--walkers", type=int, default=32, help="emcee walkers (2K to 4K for K parameters)")
    ap.add_argument("--burn", type=int, default=1000, help="emcee burn-in steps, discarded")
    ap.add_argument("--pilot", type=int, default=5000, help="emcee steps of the pilot run")
    ap.add_argument("--max-seconds", type=float, default=240.0,
                    help="run emcee to NUTS's ESS only if the pilot predicts at most this; else extrapolate")
    ap.add_argument("--max-values", type=int, default=2_000_000,
                    help="thin emcee's chain to at most this many values per parameter for its ESS")
    ap.add_argument("--out", default=str(HERE / "results" / "bench_sample.txt"),
                    help="the text report; the JSON goes beside it (.json)")
    a = ap.parse_args()

    t_all = time.perf_counter()
    say(f"bench_sample: jaxpen {jaxpen.__version__} ({Path(jaxpen.__file__).parent}), jax {jax.__version__}, "
        f"emcee {emcee.__version__}, python {platform.python_version()}, {os.cpu_count()} cores, "
        f"{jax.devices()[0].platform}, {time.strftime('%Y-%m-%d %H:%M')}")
    fit = jaxpen.fit(jaxpen.load_example(), fix=jaxpen.EXAMPLE_FIXED)
    lp = jaxpen.model.log_posterior(fit)
    K = len(lp.start)
    say(f"data: {fit.data.n} drops, fixed {jaxpen.EXAMPLE_FIXED}; sampled (K = {K}): {', '.join(lp.names)}")

    # ---- NUTS ----------------------------------------------------------------------
    say(f"\n== NUTS (JointFit.sample): {a.chains} chains x {a.draws} draws after {a.warmup} warm-up steps ==")
    first = nuts_run(fit, a, a.seed)
    say(f"first call, with compiling (seed {a.seed}): {first['seconds']:7.2f} s  ({first['clock'].note()})")
    timed = []
    for i in range(a.repeats):
        r = nuts_run(fit, a, a.seed + 1 + i)
        timed.append(r)
        say(f"after compiling (seed {r['seed']}):       {r['seconds']:7.2f} s  ({r['clock'].note()})")
        say(f"  min ESS {r['min_ess']:.0f} ({r['min_ess'] / r['seconds']:.0f} /s), max R-hat {r['max_rhat']:.4f}, "
            f"{r['divergent']} divergent, {r['mean_steps']:.2f} leapfrog steps per draw, "
            f"step sizes {', '.join(f'{s:.3f}' for s in r['step_size'])}")
        say(f"  ESS   {fmt_dict(r['ess'])}")
        say(f"  R-hat {fmt_dict(r['rhat'], '.4f')}")
    ref = min(timed, key=lambda r: r["seconds"])
    compile_s = first["seconds"] - ref["seconds"]
    say(f"reference: seed {ref['seed']} (the fastest timed call); compiling ~ {compile_s:.1f} s")
    nuts_rate = ref["min_ess"] / ref["seconds"]
    target_ess = ref["min_ess"]

    # ---- emcee ---------------------------------------------------------------------
    say(f"\n== emcee EnsembleSampler (vectorize=True, stretch move): {a.walkers} walkers, "
        f"burn-in {a.burn} steps ==")
    em = Emcee(lp, a.walkers)
    clk = em.compile(1)
    say(f"compiling jit(vmap(lp.fn)) for {sorted({a.walkers, a.walkers // 2})} walkers: {clk.wall:.2f} s "
        "(not counted)")

    sampler, _, burn_clk, tau_burn = em.start(1, a.burn)
    with Clock() as pilot_clk:
        sampler.run_mcmc(None, a.pilot)
    pilot = em.measure(sampler, thin_for(a.walkers, a.pilot, a.max_values))
    pilot_rate = pilot["min_ess"] / pilot_clk.wall
    say(f"pilot (seed 1): burn-in {burn_clk.wall:.2f} s (tau there {max(tau_burn):.0f} steps), "
        f"{a.pilot} steps {pilot_clk.wall:.2f} s ({pilot_clk.note()})")
    say(f"  min ESS {pilot['min_ess']:.0f} ({pilot_rate:.0f} /s of production); by tau: min "
        f"{pilot['min_ess_tau']:.0f}; max tau {max(pilot['tau'].values()):.1f} steps; acceptance "
        f"{pilot['acceptance']:.3f}; max R-hat (walkers as chains) {pilot['max_rhat']:.4f}; "
        f"steps / (50 tau) {pilot['steps_over_50tau']:.2f}")
    per_step = pilot_clk.wall / a.pilot
    need_steps = math.ceil(1.05 * a.pilot * target_ess / pilot["min_ess"])
    predicted = burn_clk.wall + need_steps * per_step
    say(f"  to NUTS's min ESS {target_ess:.0f}: {need_steps} steps, predicted {predicted:.1f} s with burn-in")

    run = None
    if predicted <= a.max_seconds:
        sampler, _, burn2, _ = em.start(2, a.burn)
        clocks, steps_goal = [], need_steps
        while True:
            with Clock() as c:
                sampler.run_mcmc(None, steps_goal - sampler.iteration)
            clocks.append(c)
            prod, tries = sum(c.wall for c in clocks), len(clocks)
            m = em.measure(sampler, thin_for(a.walkers, steps_goal, a.max_values))
            if m["min_ess"] >= target_ess or tries >= 4 or burn2.wall + prod * 1.5 > a.max_seconds:
                break
            steps_goal = math.ceil(steps_goal * 1.05 * target_ess / m["min_ess"])
        c = Clock.merge(clocks)
        run = {"burn_s": burn2.wall, "prod_s": prod, "seconds": burn2.wall + prod, "runs": tries, "clock": c, **m}
        say(f"target run (seed 2): burn-in {burn2.wall:.2f} s + {m['steps']} steps {prod:.2f} s "
            f"= {run['seconds']:.2f} s, in {tries} stretch(es) ({c.note()})")
        say(f"  min ESS {m['min_ess']:.0f} ({'reached' if m['min_ess'] >= target_ess else 'SHORT of'} "
            f"{target_ess:.0f}); by tau: min {m['min_ess_tau']:.0f}; max R-hat {m['max_rhat']:.4f}; "
            f"acceptance {m['acceptance']:.3f}; thin {m['thin']}")
        say(f"  ESS     {fmt_dict(m['ess'])}")
        say(f"  ESS tau {fmt_dict(m['ess_tau'])}")
        say(f"  tau     {fmt_dict(m['tau'], '.1f')} steps")
    else:
        say(f"  over --max-seconds {a.max_seconds:.0f} s: not run; emcee's time at NUTS's ESS is the "
            "pilot's extrapolation")

    # ---- agreement -----------------------------------------------------------------
    other = run if run is not None else pilot
    say(f"\n== agreement: NUTS seed {ref['seed']} against emcee {'target' if run else 'pilot'} run "
        f"(natural scale; z = difference / its Monte Carlo error) ==")
    say(f"  {'parameter':16s} {'median NUTS':>12s} {'emcee':>12s} {'z':>6s}   {'sd NUTS':>10s} {'emcee':>10s} "
        f"{'z':>6s}")
    agree, worst = {}, 0.0
    for n in lp.names:
        xn, xe = np.ravel(ref["samples"][n]), other["samples"][n]
        e_e = min(other["ess"][n], other["ess_tau"][n])
        sd_n, sm_n, ss_n = se_median_sd(xn, ref["ess"][n])
        sd_e, sm_e, ss_e = se_median_sd(xe, e_e)
        med_n, med_e = float(np.median(xn)), float(np.median(xe))
        z_med = (med_e - med_n) / math.hypot(sm_n, sm_e)
        z_sd = (sd_e - sd_n) / math.hypot(ss_n, ss_e)
        worst = max(worst, abs(z_med), abs(z_sd))
        agree[n] = {"median": [med_n, med_e], "sd": [sd_n, sd_e], "z_median": z_med, "z_sd": z_sd}
        say(f"  {n:16s} {med_n:12.6g} {med_e:12.6g} {z_med:6.2f}   {sd_n:10.4g} {sd_e:10.4g} {z_sd:6.2f}")
    agrees = worst <= AGREE_Z
    say(f"  largest |z| {worst:.2f}: {'agree' if agrees else 'DISAGREE'} (|z| <= {AGREE_Z:g})")

    # ---- table ---------------------------------------------------------------------
    def flag(clock):
        return " *" if clock.others > BUSY else ""

    # "s at NUTS ESS": the seconds scaled to the reference's min ESS (NUTS: the whole call; emcee: the
    # production steps, the burn-in kept as it is); none for the call that compiles
    rows = [("NUTS, first call, with compiling", first["seconds"], first["min_ess"], None, first["clock"])]
    rows += [(f"NUTS, after compiling (seed {r['seed']})" + (" [ref]" if r is ref else ""), r["seconds"],
              r["min_ess"], r["seconds"] * target_ess / r["min_ess"], r["clock"]) for r in timed]
    rows.append((f"emcee pilot ({a.pilot} steps + {a.burn} burn-in)", burn_clk.wall + pilot_clk.wall,
                 pilot["min_ess"], burn_clk.wall + target_ess / pilot_rate, Clock.merge([burn_clk, pilot_clk])))
    if run is not None:
        em_time, em_ess = run["seconds"], run["min_ess"]
        em_at = run["burn_s"] + run["prod_s"] * target_ess / run["min_ess"]  # scaled to exactly NUTS's ESS
        rows.append((f"emcee to NUTS's ESS ({run['steps']} steps + burn-in)", run["seconds"], run["min_ess"],
                     em_at, Clock.merge([burn2, run["clock"]])))
    else:
        em_time, em_ess = predicted, target_ess
        em_at = burn_clk.wall + target_ess / pilot_rate
    say("\n== summary (ESS: min over the parameters of jaxpen.model.ess; ESS/s: that over the seconds, "
        "warm-up / burn-in included) ==")
    say(f"  {'sampler':46s} {'seconds':>8s} {'min ESS':>8s} {'ESS/s':>7s} {'s at NUTS ESS':>14s} "
        f"{'x NUTS':>7s}")
    for name, sec, e, at, c in rows:
        cols = f"{'-':>14s} {'-':>7s}" if at is None else f"{at:14.2f} {at / ref['seconds']:7.2f}"
        say(f"  {name:46s} {sec:8.2f} {e:8.0f} {e / sec:7.0f} {cols}{flag(c)}")
    if run is None:
        say(f"  {'emcee to NUTS ESS (extrapolated from the pilot)':46s} {predicted:8.2f} {target_ess:8.0f} "
            f"{target_ess / predicted:7.0f} {em_at:14.2f} {em_at / ref['seconds']:7.2f}")
    if any(c.others > BUSY for *_, c in rows):
        say(f"  * other processes used over {BUSY} cores on average during this timing: it may be slow")
    ratio = em_at / ref["seconds"]
    met = ref["seconds"] <= TARGET_S
    say(f"\n  emcee's time at NUTS's min ESS over NUTS's: {ratio:.2f}x ({em_at:.2f} s against "
        f"{ref['seconds']:.2f} s); ESS/s: NUTS {nuts_rate:.0f}, emcee {em_ess / em_time:.0f}")
    say(f"  target: NUTS {a.chains} chains x {a.draws} draws after compiling <= {TARGET_S:g} s: "
        f"{ref['seconds']:.2f} s, {'met' if met else 'MISSED'}"
        + ("" if (a.chains, a.draws, a.warmup) == (4, 1000, 1000) else " (not the target's 4 x 1000 / 1000 run)"))
    say(f"  posteriors agree (|z| <= {AGREE_Z:g}): {'yes' if agrees else 'NO'} (largest {worst:.2f})")
    say(f"  NUTS gradient evaluations per ESS {ref['grad_evals'] / ref['min_ess']:.1f} (draws only; warm-up "
        f"not recorded); emcee density evaluations per ESS "
        f"{other['evals'] / other['min_ess']:.1f} (production only)")
    say(f"\nwall time {time.perf_counter() - t_all:.0f} s")

    # ---- files ---------------------------------------------------------------------
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    say(f"wrote {out} and {out.with_suffix('.json')}")
    out.write_text("\n".join(LINES) + "\n")
    strip = lambda r: {k: (v.record() if isinstance(v, Clock) else v) for k, v in r.items()
                       if k not in ("samples", "names")}
    doc = {"args": vars(a), "names": list(lp.names), "nuts_first": strip(first), "nuts": [strip(r) for r in timed],
           "nuts_reference_seed": ref["seed"], "compile_s": compile_s,
           "emcee_compile": clk.record(), "emcee_pilot": {"burn": burn_clk.record(), "production": pilot_clk.record(),
                                                          "predicted_s": predicted, "need_steps": need_steps,
                                                          **strip(pilot)},
           "emcee_target": None if run is None else strip(run), "emcee_extrapolated": run is None,
           "emcee_s_at_nuts_ess": em_at, "ratio_emcee_over_nuts": ratio, "target_s": TARGET_S, "target_met": met,
           "agreement": agree, "agree": agrees}
    out.with_suffix(".json").write_text(json.dumps(doc, indent=1, allow_nan=True) + "\n")


if __name__ == "__main__":
    main()
