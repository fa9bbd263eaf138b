"""The command line's `jaxpen sample`: the joint fit that `jaxpen fit` makes, then its
posterior by NUTS (`JointFit.sample`), with priors given as
--prior NAME=KIND:A,B[:internal]."""

import sys
from pathlib import Path

from .._files.io import write_text

_PRIOR_FORM = ("NAME=KIND:A,B[:internal] with KIND one of uniform, loguniform (A, B: the interval), normal "
               "(A: mean, B: sd), lognormal (A: median, B: sd of log), e.g. 'chi_max=uniform:0.2,1' or "
               "'Kz0[lab]=lognormal:8,0.5'")


def parse_priors(items):
    """--prior items -> {name: jaxpen.priors.Prior}; ValueError naming the flag, the
    item and the form (with an example) for a malformed one."""
    from .. import priors
    from .._inference.priors import KINDS

    out = {}
    for item in items or []:
        name, sep, spec = (t.strip() for t in str(item).partition("="))
        parts = [t.strip() for t in spec.split(":")]
        numbers = parts[1].split(",") if len(parts) > 1 else []
        internal = len(parts) == 3 and parts[2].lower() == "internal"
        if not (sep and name and parts[0] in KINDS and len(numbers) == 2 and (len(parts) == 2 or internal)):
            raise ValueError(f"--prior expects {_PRIOR_FORM}; add ':internal' for a density of the fit's internal "
                             f"scale; got {item!r}")
        try:
            a, b = (float(t) for t in numbers)
        except ValueError:
            raise ValueError(f"--prior {item!r}: A and B must be numbers ({_PRIOR_FORM})") from None
        if name in out:
            raise ValueError(f"--prior: {name} is given twice ({out[name]} and {item!r})")
        try:
            out[name] = getattr(priors, parts[0])(a, b, internal=internal)
        except ValueError as e:  # the distribution's own check (a < b, a positive spread, ...)
            raise ValueError(f"--prior {item!r}: {e}") from None
    return out


def sample_main(a, dataset, joint_fit):
    """`jaxpen sample` after its arguments were parsed (`--format` checked): the
    data and fixed values from `dataset(a)` and the fit from `joint_fit(a, ds,
    fixed)`, those of `jaxpen fit`; then fit.json, the posterior's summary
    (posterior.txt), posterior.json and its figures in --out. The flags, the
    counts and blackjax are checked before the fit, the priors' names after it
    (before anything is written). Returns 0, or 2 (message on stderr) where
    blackjax is missing."""
    from .._fit.posterior import _check_counts
    from .._inference.priors import resolve
    from .._inference.sample import blackjax

    priors = parse_priors(a.prior)
    _check_counts(a.draws, a.chains, a.warmup, a.target_accept)
    try:
        blackjax()
    except ImportError as e:
        print(f"jaxpen sample: error: {e}", file=sys.stderr)
        return 2
    ds, fixed = dataset(a)
    print(f"fitting {ds.n} drops from {ds.path} ...", flush=True)
    fit = joint_fit(a, ds, fixed)
    resolve(fit.layout, fit.weighted, priors)  # an unknown or fixed name: refused before sampling
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    fit.to_json(out / "fit.json")
    print(f"sampling: {a.chains} chains x {a.draws} draws after {a.warmup} warm-up steps ...", flush=True)
    post = fit.sample(a.draws, a.chains, priors=priors, seed=a.seed, warmup=a.warmup, target_accept=a.target_accept)
    text = post.summary()
    write_text(out / "posterior.txt", text + "\n")
    post.to_json(out / "posterior.json")
    figures = [] if a.no_figures else post.save_figures(out, formats=a.format)
    print(text)
    print(f"\nwrote {out / 'fit.json'}, {out / 'posterior.txt'}, {out / 'posterior.json'}"
          + "".join(f", {Path(f).name}" for f in figures))
    return 0


def add_sample_parser(sub):
    """Register `jaxpen sample` on an argparse subparsers object; returns the parser
    (`jaxpen._cli.main` adds --format and --objective, as for fit)."""
    sa = sub.add_parser(
        "sample", help="fit as `jaxpen fit` does, then sample the posterior by NUTS (needs blackjax)",
        description="The joint fit of `jaxpen fit`, then the posterior of its parameters and noise scale by NUTS "
                    "(blackjax: pip install 'jaxpen[bayes]') on the fit's likelihood. Writes fit.json, "
                    "posterior.txt (the summary), posterior.json and the corner and trace figures to --out.")
    sa.add_argument("csv", nargs="?", help="data file (default: the shipped reconstructed data set)")
    sa.add_argument("--out", default="posterior", help="output folder (default: posterior)")
    sa.add_argument("--spin-law", default="linear", help="spin law chi(nu) (default: linear)")
    sa.add_argument("--decay", action="store_true", help="let the spin decay (fits the torque stress tau)")
    sa.add_argument("--fix", action="append", metavar="NAME=VALUE", help="hold a parameter fixed (as for fit)")
    sa.add_argument("--draws", type=int, default=1000, help="draws kept per chain (default 1000)")
    sa.add_argument("--chains", type=int, default=4, help="chains, run side by side (default 4)")
    sa.add_argument("--warmup", type=int, default=1000, help="warm-up (adaptation) steps per chain (default 1000)")
    sa.add_argument("--target-accept", type=float, default=0.95,
                    help="the mean acceptance rate the warm-up tunes the step size to, in (0, 1) (default 0.95); "
                         "higher: smaller steps, fewer divergent transitions")
    sa.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sa.add_argument("--prior", action="append", metavar="NAME=KIND:A,B[:internal]",
                    help="prior of a sampled parameter (Kv[GROUP], Kz0[GROUP], C, chi_max, tau or noise), "
                         "e.g. 'chi_max=uniform:0.2,1' or 'Kz0[lab]=lognormal:8,0.5'; KIND: uniform or loguniform "
                         "(A,B the interval), normal (A mean, B sd), lognormal (A median, B sd of log). On the "
                         "natural scale; a suffix ':internal' puts it on the fit's internal one (log Kv, log Kz0, "
                         "log tau, log noise, the logit of a bounded parameter's place in its range), e.g. "
                         "'Kv[lab]=normal:0,1:internal'. Repeatable; the others keep jaxpen.priors.default_priors")
    sa.add_argument("--no-figures", action="store_true", help="skip posterior_corner.png and posterior_trace.png")
    return sa
