"""Command line: `jaxpen fit`, `jaxpen sample`, `jaxpen compare`, `jaxpen predict`, `jaxpen design`,
`jaxpen plan`."""

import argparse
import contextlib
import functools
import os
import sys
import time
import warnings
from pathlib import Path

from .._files.io import write_text
from .._files.outdir import MANIFEST, output_folder
from .predict import add_predict_parser, check_predict_args, law_params, predict_main
from .sample import add_sample_parser, sample_main


def _use_compilation_cache():
    """XLA's persistent cache on, and a context manager for the export cache's
    (`_runtime.cache.use`): a second run of the command line neither traces (exported
    kernels) nor compiles (XLA's persistent cache) what the first one did."""
    import jax

    from .._runtime import cache as _cache

    root = os.environ.get("JAXPEN_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "jaxpen"))
    jax.config.update("jax_compilation_cache_dir", os.path.join(root, "xla"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    if os.environ.get("JAXPEN_EXPORT_CACHE", "1") != "0":
        return _cache.use(os.path.join(root, "export"))
    return contextlib.nullcontext()


def _parse_fixed(items, flag="--fix", example="Kv[dem]=0.68"):
    fixed = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            fixed[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"{flag} expects NAME=VALUE, e.g. '{example}', got {item!r}") from None
        if not sep:
            raise ValueError(f"{flag} expects NAME=VALUE, got {item!r}")
    return fixed


def _dataset(a):
    """(Dataset, fixed parameters) for `fit` and `compare`."""
    import jaxpen

    ds = jaxpen.load_example() if a.csv is None else jaxpen.load_csv(a.csv, spin_law=getattr(a, "spin_law", "linear"))
    fixed = _parse_fixed(a.fix) if a.fix is not None else (dict(jaxpen.EXAMPLE_FIXED) if a.csv is None else {})
    return ds, fixed


def _command(a):
    """The command line of a run, for its manifest."""
    return " ".join(["jaxpen"] + sys.argv[1:]) if a.argv is None else " ".join(["jaxpen", *a.argv])


def _compare(a):
    import jaxpen

    with output_folder(a.out, _command(a)) as stage:  # checked (and locked) before any work
        ds, fixed = _dataset(a)
        # search="ode": a process that fits once pays more for the closed-form kernel's
        # compile than its search saves (a new data set compiles anew, so cold is the rule)
        comp = jaxpen.compare(ds, fix=fixed, folds=a.folds, objective=a.objective, search="ode", progress=True)
        text = str(comp)
        write_text(stage / "compare.txt", text + "\n")
        comp.to_json(stage / "compare.json")
        written = ["compare.txt", "compare.json"]
        if not a.no_figures:
            from .._files import style as _style

            written += [Path(f).name for f in _style.save({"compare_laws.png": comp.figure()}, stage,
                                                          formats=a.format)]
    print(text)
    print("\nwrote " + ", ".join(str(Path(a.out) / f) for f in written) + f", {Path(a.out) / MANIFEST}")


_FORMATS = ("png", "pdf", "svg")  # those of jaxpen._files.style.save, named here without importing matplotlib


def _formats(text):
    """--format 'png,pdf' -> ("png", "pdf"), checked."""
    fmts = tuple(t.strip().lower() for t in str(text).split(","))
    bad = [f for f in fmts if f not in _FORMATS]
    if bad:
        raise ValueError(f"--format expects a comma list of {', '.join(_FORMATS)} (e.g. png,pdf), got {text!r}")
    return tuple(dict.fromkeys(fmts))  # each once, in the order given


def _show_warning(cmd, message, category, filename, lineno, file=None, line=None):
    """A warning on stderr as the command's other messages: "jaxpen fit: warning: ..."."""
    print(f"jaxpen {cmd}: warning: {message}", file=sys.stderr if file is None else file)


def _joint_fit(a, ds, fixed):
    """The joint fit of `fit` and `sample`."""
    import jaxpen

    # search="ode": a process that fits once or twice (fit's stepwise fit) pays more for the closed-form search
    # kernel's compile than its search saves
    return jaxpen.fit(ds, spin_law=a.spin_law, decay=a.decay, fix=fixed, objective=a.objective, search="ode",
                      progress=True)


def _fit(a):
    with output_folder(a.out, _command(a)) as stage:  # checked (and locked) before any work
        figures = _fit_into(a, stage)
    out = Path(a.out)
    print(f"\nwrote {out / 'fit.json'}, {out / 'predictions.csv'}, {out / 'report.txt'}"
          + "".join(f", {Path(f).name}" for f in figures) + f", {MANIFEST}")


def _fit_into(a, out):
    """The fit's outputs, written into the folder `out`, the report printed before
    the figures are drawn; returns the figures' paths."""
    import jaxpen

    from .._data.csvfile import write_predictions

    clock = [time.monotonic()]
    timing = {}

    def lap(stage):  # the seconds since the last lap, as the report's timing line shows them
        clock.append(time.monotonic())
        timing[stage] = clock[-1] - clock[-2]

    ds, fixed = _dataset(a)
    lap("reading the data")
    print(f"fitting {ds.n} drops from {ds.path} ...", flush=True)
    joint = _joint_fit(a, ds, fixed)
    lap("joint fit")
    stepwise = None
    if a.spin_law == "linear" and not a.decay and joint.problem.has_ref.any():
        stepwise = jaxpen.fit_stepwise(ds, fix=fixed, objective=a.objective, search="ode")
        lap("stepwise fit")
    boot = joint.bootstrap(a.bootstrap, scheme=a.bootstrap_scheme) if a.bootstrap else None
    if boot is not None:
        lap("bootstrap")
    if not a.no_intervals:
        joint.conf_interval()  # kept on the fit: fit.json and the report show them
        lap("profile intervals")
    sections = {}
    if stepwise is not None:
        sections["stepwise"] = {k: v for k, v in stepwise.to_dict().items() if k != "data"}
    if boot is not None:
        sections["bootstrap"] = boot.to_dict()
    joint.to_json(out / "fit.json", **sections)
    write_predictions(out / "predictions.csv", ds, joint.predicted, ds.columns["delta"] - joint.predicted,
                      {"delta_stderr": joint.predicted_stderr, "weighted_residual": joint.residuals})
    lap("fit.json and predictions")
    text = joint.report(baseline=stepwise, bootstrap=boot, timing=timing)
    write_text(out / "report.txt", text + "\n")
    print(text, flush=True)
    if a.no_figures:
        return []
    figures = joint.save_figures(out, baseline=stepwise, formats=a.format)
    lap("figures")
    print(f"figures: {timing['figures']:.2f} s")
    return figures


def _pairs(flag, text, names):
    """'a,b' -> tuple of floats, with the flag named in the error."""
    parts = [t.strip() for t in str(text).split(",")]
    try:
        vals = tuple(float(t) for t in parts)
    except ValueError:
        vals = ()
    if len(vals) != len(names):
        raise ValueError(f"{flag} expects {','.join(names)} (numbers, SI units), got {text!r}")
    return vals


def _criterion(a):
    """The plan criterion of --criterion D, A, discriminate (needs --against) or a
    parameter's name (takes --keep); ValueError for a flag the criterion does not use."""
    import jaxpen

    name = a.criterion
    if a.against is not None and name != "discriminate":
        raise ValueError(f"plan: --against applies to --criterion discriminate only, not --criterion {name}")
    if a.keep is not None and name in ("D", "A", "discriminate"):
        raise ValueError(f"plan: --keep applies to a one-parameter criterion (e.g. --criterion C), "
                         f"not --criterion {name}")
    if name == "discriminate":
        if a.against is None:
            raise ValueError("plan: --criterion discriminate needs --against, the rival spin law")
        return jaxpen.TOptimal(a.against)
    if name in ("D", "A"):
        return jaxpen.DOptimal() if name == "D" else jaxpen.AOptimal()
    return jaxpen.COptimal(name, **({} if a.keep is None else {"keep": a.keep}))


def _plan(a):
    import jaxpen

    if (a.params is None) == (a.values is None):
        raise ValueError("plan needs --params fit.json (from `jaxpen fit`) or --values 'Kv=..,Kz0=..,C=..' "
                         "with --noise")
    if a.params is not None:
        knowledge = jaxpen.FitResult.from_json(a.params)
    else:
        knowledge = _parse_fixed(a.values.split(","), "--values", "Kv=0.39,Kz0=7.2,C=0.08")
    limits = jaxpen.Limits(spheres=[_pairs("--sphere", s, ("d", "rho")) for s in a.sphere],
                           h=_pairs("--h-range", a.h_range, ("min", "max")),
                           omega=_pairs("--omega-range", a.omega_range, ("min", "max")),
                           bed=_pairs("--bed", a.bed, ("rho_g", "phi")) if a.bed else None,
                           chi_margin=a.chi_margin, grid=_pairs("--grid", a.grid, ("heights", "spins")), g=a.g,
                           bed_depth=a.bed_depth)
    p = jaxpen.plan(knowledge, a.n, limits, criterion=_criterion(a), noise=a.noise, group=a.group,
                    spin_law=a.spin_law, extrapolate=a.extrapolate)
    written = p.save(a.out, figure=not a.no_figures)
    print(p)
    print("\nwrote " + ", ".join(map(str, written)) + "; add a delta column of measured depths [m] to plan.csv "
          "and fit it")


def add_design_parser(subparsers):
    """Register `jaxpen design` on an argparse subparsers object; returns the parser."""
    p = subparsers.add_parser(
        "design", help="drop height (or spin) that gives a target depth",
        description="Inverse design: with --h, the spin omega that gives the target depth at that drop height; "
                    "otherwise the drop height h that gives it at spin --omega (default 0). SI units.")
    p.add_argument("--target-depth", type=float, required=True, help="wanted depth, m")
    for name, unit in [("d", "sphere diameter, m"), ("rho", "sphere density, kg/m^3"),
                       ("rho-g", "grain density, kg/m^3"), ("phi", "packing fraction")]:
        p.add_argument(f"--{name}", type=float, required=True, help=unit)
    which = p.add_mutually_exclusive_group()
    which.add_argument("--h", type=float, help="drop height, m: design the spin")
    which.add_argument("--omega", type=float, help="spin, rad/s: design the height (default 0)")
    p.add_argument("--params", help="fit.json from `jaxpen fit`: Kv, Kz0, the spin law and its parameters")
    p.add_argument("--group", help="group of fit.json to take Kv, Kz0 from (default: its only group)")
    p.add_argument("--Kv", type=float, help="drag coefficient Kv (overrides --params)")
    p.add_argument("--Kz0", type=float, help="friction coefficient Kz(0) (overrides --params)")
    p.add_argument("--spin-law", help="spin law chi(nu) (default: linear, or that of --params)")
    p.add_argument("--C", type=float, help="spin law slope (linear chi = C nu); no default: needed without "
                   "--params when the drop spins (--h, or --omega not 0); at omega = 0 the spin law has no effect "
                   "and it may be left out")
    p.add_argument("--chi-max", type=float, help="saturation of the saturating / rational laws (needed as --C is)")
    p.add_argument("--tau", type=float, help="spin decay: dimensionless torque stress (default: constant spin)")
    p.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2")
    p.add_argument("--root", choices=["smallest", "largest"], default="largest",
                   help="which height where several give the depth (default: largest, the ordinary drop)")
    return p


def _design_inputs(a, spinning):
    """(Kv, Kz0, spin_law, spin_params, stood-in params, tau) from the flags and
    --params (flags win). spinning: the designed drop spins (a spin is designed,
    or --omega is not 0), so that the spin law's parameters must be given."""
    import jaxpen

    law_name, shared, Kv, Kz0 = "linear", {}, None, None
    if a.params:
        fit = jaxpen.FitResult.from_json(a.params)
        law_name = fit.spin_law or "linear"
        value = {name: p.value for name, p in fit.params.items()}
        groups = {g: (value[f"Kv[{g}]"], value[f"Kz0[{g}]"]) for g in fit.groups}
        shared = {name: v for name, v in value.items() if "[" not in name}  # the spin law's, and tau
        if a.group is None and len(groups) != 1:
            raise ValueError(f"{a.params} has groups {', '.join(groups)}: choose one with --group")
        group = a.group if a.group is not None else next(iter(groups))
        if group not in groups:
            raise ValueError(f"{a.params} has no group {group!r} (groups: {', '.join(groups)})")
        Kv, Kz0 = groups[group]
    elif a.group is not None:
        raise ValueError("--group needs --params fit.json")
    law_name = a.spin_law or law_name
    law = jaxpen.model.get_spin_law(law_name)
    Kv = a.Kv if a.Kv is not None else Kv
    Kz0 = a.Kz0 if a.Kz0 is not None else Kz0
    if Kv is None or Kz0 is None:
        raise ValueError("design needs --Kv and --Kz0, or --params fit.json")
    params, stand_in = law_params(law, {"C": a.C, "chi_max": a.chi_max}, spinning, "design",
                                   fallback=shared, alternative="; or --params fit.json")
    tau = a.tau if a.tau is not None else shared.get("tau")  # a fit with spin decay
    return float(Kv), float(Kz0), law.name, params, stand_in, tau


def design_main(a):
    """`jaxpen design`: print the designed height or spin and its check.

    Returns 0 on success, 2 (message on stderr) for an unreachable target or bad input."""
    import jaxpen

    from .._data.plausible import fmt_h, fmt_len

    try:
        spin = a.h is not None
        omega = 0.0 if a.omega is None else a.omega
        Kv, Kz0, law, params, stand_in, tau = _design_inputs(a, spin or omega != 0)
        common = dict(Kv=Kv, Kz0=Kz0, g=a.g, spin_law=law, tau=tau, root=a.root, **params)
        design = jaxpen.design_spin if spin else jaxpen.design_height
        args = (a.target_depth, a.d, a.rho, a.rho_g, a.phi, a.h if spin else omega)
        with warnings.catch_warnings():  # its warnings are printed below, with the result
            warnings.simplefilter("ignore")
            r = design(*args, check=False, **common)
        if int(r.status):
            design(*args, **common)  # raises the ValueError that names the reachable range
        value = float(r.value)
        h, om = (a.h, value) if spin else (value, omega)
        kw = {k: v for k, v in common.items() if k != "root"}
        check = jaxpen.penetration(a.d, a.rho, a.rho_g, a.phi, h, om, **kw)
    except ValueError as e:
        print(f"jaxpen design: error: {e}", file=sys.stderr)
        return 2
    depth = float(check.depth)
    law_txt = law + "".join(f", {k} = {v:g}" for k, v in params.items() if k not in stand_in)
    if stand_in:
        law_txt += f", {', '.join(stand_in)} not needed at omega = 0"
    if spin:
        print(f"designed spin     omega = {value:.9g} rad/s  (at h = {fmt_h(a.h)})")
    else:
        print(f"designed height   h     = {1e3 * value:.9g} mm  (at omega = {omega:g} rad/s)")
    print(f"spin ratio        nu    = {float(check.nu):.6g}  (Kz(nu) = {float(check.Kz):.6g}; {law_txt})")
    print(f"check: predicted depth  = {1e3 * depth:.9f} mm  (target {1e3 * a.target_depth:.9g} mm, "
          f"relative error {(depth - a.target_depth) / a.target_depth:.2e})")

    def unit(v):
        return f"omega = {v:.6g} rad/s" if spin else f"h = {fmt_h(v)}"

    bounded = spin and law in ("saturating", "rational")  # deepest only as omega -> infinity
    hi_at = "the limit omega -> infinity" if bounded else f"at {unit(float(r.hi_at))}"
    print(f"reachable depths        {fmt_len(float(r.reach_lo))} (at {unit(float(r.lo_at))}) to "
          f"{fmt_len(float(r.reach_hi))} ({hi_at})")
    if int(r.n_roots) > 1:
        other = "largest" if a.root == "smallest" else "smallest"
        what = "h" if not spin else "omega"
        print(f"note: the depth is not monotone in {what} here: {int(r.n_roots)} values of {what} give this depth; "
              f"this is the {a.root} (--root {other} for the other)")
    for w in r.warnings:
        print(f"warning: {w}")
    return 0


def _add_plan_parser(sub):
    pl = sub.add_parser("plan", help="choose the next drops by the model's Fisher information",
                        description="Plan n drops within the apparatus limits that shrink the parameters' errors "
                                    "(D, A, one parameter) or tell two spin laws apart. SI units.")
    pl.add_argument("--n", type=int, required=True, help="number of drops to plan")
    pl.add_argument("--params", help="fit.json from `jaxpen fit`: build on that fit and its data")
    pl.add_argument("--values", help="parameter values instead, e.g. 'Kv=0.39,Kz0=7.2,C=0.08' (needs --noise)")
    pl.add_argument("--noise", type=float, help="relative noise of a measured depth (default: the fit's)")
    pl.add_argument("--sphere", action="append", required=True, metavar="D,RHO",
                    help="an available sphere: diameter m, density kg/m^3 (repeatable)")
    pl.add_argument("--bed", metavar="RHO_G,PHI", help="grain density kg/m^3, packing fraction (default: the fit's)")
    pl.add_argument("--h-range", required=True, metavar="MIN,MAX", help="drop heights, m")
    pl.add_argument("--omega-range", required=True, metavar="MIN,MAX",
                    help="spins, rad/s (0,0 for drops without spin)")
    pl.add_argument("--criterion", default="D",
                    help="D (default), A, a parameter name such as C, or discriminate (with --against)")
    pl.add_argument("--against", help="the rival spin law for --criterion discriminate")
    pl.add_argument("--keep", type=float,
                    help="one-parameter criterion: others' stderr within KEEP x their D-optimal value (default 2)")
    pl.add_argument("--chi-margin", type=float, default=0.9, help="valid drops have |chi(nu)| <= this (default 0.9)")
    pl.add_argument("--grid", default="16,11", metavar="NH,NW", help="candidate heights, spins per sphere")
    pl.add_argument("--group", help="the fit's group (bed) to plan for")
    pl.add_argument("--spin-law", default="linear", help="spin law of --values (default linear)")
    pl.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2")
    pl.add_argument("--bed-depth", type=float, help="the bed's depth, m: no planned drop reaches its floor")
    pl.add_argument("--out", default="plan", help="output folder (default: plan)")
    pl.add_argument("--no-figures", action="store_true", help="skip plan.png")
    pl.add_argument("--extrapolate", action="store_true",
                    help="with --params: also plan drops outside the fit's data range in (H~0, nu), each flagged "
                         "(default: only drops within it)")


def main(argv=None):
    p = argparse.ArgumentParser(prog="jaxpen", description="Penetration of (spinning) spheres into granular beds.")
    sub = p.add_subparsers(dest="cmd", required=True)
    fi = sub.add_parser("fit", help="fit Kv, Kz0 (per group) and the spin law to a CSV data set")
    fi.add_argument("csv", nargs="?", help="data file (default: the shipped reconstructed data set)")
    fi.add_argument("--out", default="out", help="output folder (default: out)")
    fi.add_argument("--spin-law", default="linear", help="spin law chi(nu) (default: linear)")
    fi.add_argument("--fix", action="append", metavar="NAME=VALUE",
                    help="hold a parameter fixed, e.g. --fix 'Kv[dem]=0.68' (repeatable; for the shipped "
                         "data the default is Kv[dem]=0.68)")
    fi.add_argument("--decay", action="store_true", help="let the spin decay (fits the torque stress tau)")
    fi.add_argument("--bootstrap", type=int, default=0, metavar="B",
                    help="refit B resampled data sets (vmapped blocks) for percentile intervals")
    fi.add_argument("--bootstrap-scheme", choices=["parametric", "bayesian", "cases"], default="parametric",
                    help="parametric (default: new data from the fit with the stated errors), Bayesian "
                         "bootstrap weights, or case resampling")
    fi.add_argument("--no-figures", action="store_true", help="skip the figures")
    fi.add_argument("--no-intervals", action="store_true",
                    help="skip the profile-likelihood intervals in fit.json and the report (they take a second or so)")
    sa = add_sample_parser(sub)
    co = sub.add_parser("compare", help="fit every spin law, with and without spin decay, and compare them")
    co.add_argument("csv", nargs="?", help="data file (default: the shipped reconstructed data set)")
    co.add_argument("--out", default="out", help="output folder (default: out)")
    co.add_argument("--folds", type=int, default=5, help="folds of the cross-validated prediction error")
    co.add_argument("--fix", action="append", metavar="NAME=VALUE", help="hold a parameter fixed (as for fit)")
    co.add_argument("--no-figures", action="store_true", help="skip compare_laws.png")
    for q in (fi, co, sa):
        q.add_argument("--format", default="png", metavar="FMT[,FMT]",
                       help=f"figure file formats, a comma list of {', '.join(_FORMATS)} (default: png)")
        q.add_argument("--objective", choices=["depths", "ratios"], default="depths",
                       help="depths (default): one log-depth residual per drop, the exact likelihood; ratios: "
                            "spinning drops as delta/delta0 ratios treated as independent (the paper's framing)")
    add_design_parser(sub)
    _add_plan_parser(sub)
    pr = add_predict_parser(sub)
    a = p.parse_args(argv)
    a.argv = None if argv is None else [str(v) for v in argv]
    if a.cmd == "predict":
        check_predict_args(pr, a)
    with _use_compilation_cache(), warnings.catch_warnings():  # main() from Python leaves the library as it was
        warnings.showwarning = functools.partial(_show_warning, a.cmd)
        try:
            if a.cmd in ("fit", "compare", "sample"):
                a.format = _formats(a.format)
            if a.cmd == "fit":
                _fit(a)
            elif a.cmd == "sample":
                return sample_main(a, _dataset, _joint_fit)
            elif a.cmd == "compare":
                _compare(a)
            elif a.cmd == "design":
                return design_main(a)
            elif a.cmd == "plan":
                _plan(a)
            else:
                predict_main(a)
        except (ValueError, TypeError) as e:  # bad input or bad spin-law parameters: a message, not a traceback
            print(f"jaxpen {a.cmd}: error: {e}", file=sys.stderr)
            return 2
        except OSError as e:  # an output that cannot be written (a full disk, no permission)
            print(f"jaxpen {a.cmd}: error: cannot write {e.filename or 'an output'}: {e.strerror or e}",
                  file=sys.stderr)
            return 2
        except KeyboardInterrupt:  # every file is written atomically: what exists is complete
            print(f"jaxpen {a.cmd}: interrupted; its output folder is as the last complete run left it (files are "
                  "published together at the end: manifest.json)", file=sys.stderr)
            return 130
    return 0


def run():
    """The `jaxpen` command: main() in a process of its own, whose XLA settings it
    may choose (`_runtime.xla`) before JAX starts its backend."""
    from .._runtime.xla import with_fast_compile

    os.environ["XLA_FLAGS"] = with_fast_compile(os.environ.get("XLA_FLAGS", ""))
    sys.exit(main())


if __name__ == "__main__":
    run()
