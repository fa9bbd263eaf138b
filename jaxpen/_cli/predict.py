"""The command line's `jaxpen predict`: one drop under a fit.json or under given
parameters, or every row of a CSV under a fit.json; and the spin-law flags that
`jaxpen design` shares (no spin-law parameter has a silent default)."""

import warnings
from pathlib import Path

# The spin law's parameters: the flag that gives each, and what it is.
_LAW_FLAGS = {"C": ("--C", "slope C"), "chi_max": ("--chi-max", "saturation chi_max")}
# Values that stand in for a spin law's parameters not given at omega = 0, where
# chi(0) = 0 for every law: they change no number (valid, so that the checks pass).
_NO_SPIN = {"C": 0.0, "chi_max": 0.5}


def law_params(law, flags, spinning, what, fallback=None, alternative=""):
    """({name: value} of `law`'s parameters, the names of those stood in for).

    flags: {name: value or None} from the command line; fallback: values to take
    where a flag is not given (a fit.json's). A parameter given by neither is an
    error naming its flag when a drop spins (`spinning`); at omega = 0 the law has
    no effect and it is stood in for by a value that changes no number. what: the
    command, and alternative: another way to give it, for the message. Refuses
    flags the law does not take."""
    unused = [_LAW_FLAGS[k][0] for k, v in flags.items() if v is not None and k not in law.params]
    if unused:
        raise ValueError(f"spin law {law.name!r} takes no {', '.join(unused)}")
    params, stand_in = {}, []
    for k in law.params:
        v = flags.get(k)
        if v is None:
            v = (fallback or {}).get(k)
        if v is None:
            if spinning:
                flag, text = _LAW_FLAGS[k]
                flags_text = " and ".join(_LAW_FLAGS[p][0] for p in law.params)
                raise ValueError(f"{what} needs {flag} (the {law.name} spin law's {text}{alternative}) when the drop "
                                 f"spins (omega != 0): no spin-law parameter has a default (at omega = 0 the spin "
                                 f"law has no effect and {flags_text} may be left out)")
            v, stand_in = _NO_SPIN[k], stand_in + [k]
        params[k] = float(v)
    return params, stand_in


def _warn_implausible_flags(a):
    """Warn (UnitWarning) of a one-drop flag outside the plausible SI ranges of
    `jaxpen._data.plausible.PLAUSIBLE`, naming the flag."""
    import numpy as np

    from .._data.drops import UnitWarning
    from .._data.plausible import plausibility

    cols = {k: np.array([float(getattr(a, k))]) for k in ("d", "rho", "rho_g", "phi", "h", "omega", "g")}
    for c, _, text in plausibility({**cols, "delta": None, "sigma": None}, 1):
        text = (text.replace("(1 of 1 rows ", "(").replace("the whole column is plausible", "plausible")
                .replace("makes them plausible: check these values", "makes it plausible: check the value"))
        warnings.warn(f"--{c.replace('_', '-')} {getattr(a, c):g} {text}", UnitWarning, stacklevel=2)


def _predict_one(a):
    import numpy as np

    import jaxpen

    _warn_implausible_flags(a)
    law = jaxpen.model.get_spin_law(a.spin_law or "linear")
    spin, _ = law_params(law, {"C": a.C, "chi_max": a.chi_max}, a.omega != 0, "predict")
    out = jaxpen.penetration(a.d, a.rho, a.rho_g, a.phi, a.h, a.omega, Kv=a.Kv, Kz0=a.Kz0, g=a.g,
                             method=a.method or "ode", spin_law=law.name, tau=a.tau, **spin)
    print(f"depth      delta  = {1e3 * float(out.depth):.4f} mm")
    print(f"           delta~ = {float(out.depth_tilde):.6g}  (L = {1e3 * float(out.L):.4f} mm)")
    print(f"spin ratio nu     = {float(out.nu):.6g}  (Kz(nu) = {float(out.Kz):.6g})")
    if np.isfinite(out.t_stop):
        print(f"stop time         = {1e3 * float(out.t_stop):.4f} ms")


def _predict(res, data, unit_warnings=True):
    """res.predict(data) with its extrapolation warning returned (Prediction.warnings)
    rather than shown twice; any other warning (a unit warning, unless not
    `unit_warnings`) is shown."""
    from .._data.drops import UnitWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pred = res.predict(data)
    shown = set(pred.warnings)
    for w in caught:  # each once (predict may validate a mapping's columns more than once)
        if str(w.message) not in shown and (unit_warnings or not issubclass(w.category, UnitWarning)):
            shown.add(str(w.message))
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return pred


def _pick_group(a, res):
    """The fit's group a one-drop prediction is for: --group, needed where it has several."""
    if a.group is None:
        if len(res.groups) > 1:
            raise ValueError(f"{a.params} has groups {', '.join(res.groups)}: choose one with --group")
        return res.groups[0]
    if a.group not in res.groups:
        raise ValueError(f"--group {a.group!r}: {a.params} has no such group (groups: {', '.join(res.groups)})")
    return a.group


def _predict_fit(a):
    """`jaxpen predict --params fit.json` with one drop given by flags: the depth and
    its stderr under that fit."""
    import numpy as np

    import jaxpen

    given = [f"--{k.replace('_', '-')}" for k in ("Kv", "Kz0", "C", "chi_max", "tau", "spin_law", "method")
             if getattr(a, k) is not None]
    if given:
        raise ValueError(f"{', '.join(given)}: --params {a.params} gives the model and its parameters; "
                         "leave these out (or leave out --params)")
    res = jaxpen.FitResult.from_json(a.params)
    group = _pick_group(a, res)
    _warn_implausible_flags(a)  # naming the flags, not the columns predict makes of them
    drop = {"d": a.d, "rho": a.rho, "rho_g": a.rho_g, "phi": a.phi, "h": a.h, "omega": a.omega, "g": a.g}
    pred = _predict(res, {**drop, "group": group} if len(res.groups) > 1 or a.group is not None else drop,
                    unit_warnings=False)
    depth, se = float(pred.depth), float(pred.stderr)
    err = (f"+- {1e3 * se:.4f} mm  (stderr from the fit's covariance)" if np.isfinite(se)
           else "(stderr undetermined: the fit does not determine every parameter it depends on)")
    nu = float(jaxpen.model.spin_ratio(a.omega, a.d, a.h, a.g))
    print(f"predicted with {a.params} ({res.spin_law} spin law, group {group!r})")
    print(f"depth      delta  = {1e3 * depth:.4f} mm {err}")
    print(f"spin ratio nu     = {nu:.6g}")
    for w in pred.warnings:
        print(f"warning: {w}")


def _predict_csv(a):
    import numpy as np

    import jaxpen

    from .._data.csvfile import write_predictions

    given = [f"--{k.replace('_', '-')}" for k in ("d", "rho", "rho_g", "phi", "h", "Kv", "Kz0", "C", "chi_max",
                                                  "tau", "spin_law", "method", "group") if getattr(a, k) is not None]
    if a.omega != 0:
        given.append("--omega")
    if given:
        raise ValueError(f"{', '.join(given)}: predict {a.csv} takes the drops from the CSV and the model from "
                         f"--params {a.params}; leave these out")
    res = jaxpen.FitResult.from_json(a.params)
    ds = jaxpen.load_csv(a.csv, spin_law=res.spin_law, measured=False)
    pred = _predict(res, ds)
    c = ds.columns
    resid = c["delta"] - pred.depth if c["delta"] is not None else None  # no measured depth: no residual column
    target = a.out or str(Path(a.csv).with_suffix("")) + "_predictions.csv"
    write_predictions(target, ds, pred.depth, resid, {"delta_stderr": pred.stderr})
    print(f"predicted {ds.n} drops with {a.params} ({res.spin_law} spin law); wrote {target}")
    depth, se = 1e3 * np.asarray(pred.depth), 1e3 * np.asarray(pred.stderr)
    line = f"  delta_pred {depth.min():.4g} to {depth.max():.4g} mm"
    if np.isfinite(se).any():
        line += f", delta_stderr {np.nanmin(se):.3g} to {np.nanmax(se):.3g} mm"
    if resid is None:
        line += "; no delta column, so no residual column"
    else:
        line += f"; residual delta - delta_pred: RMS {1e3 * float(np.sqrt(np.mean(resid ** 2))):.4g} mm"
    print(line)
    for w in pred.warnings:
        print(f"warning: {w}")
    rows = [ds.row_label(i) for i in np.flatnonzero(np.asarray(pred.extrapolated))]
    if rows:
        more = f" and {len(rows) - 5} more" if len(rows) > 5 else ""
        print(f"  extrapolated: {ds.path}, {', '.join(rows[:5])}{more}")


def predict_main(a):
    """`jaxpen predict` after its arguments were parsed and checked (`check_predict_args`)."""
    if a.csv is not None:
        _predict_csv(a)
    elif a.params is not None:
        _predict_fit(a)
    else:
        _predict_one(a)


def add_predict_parser(sub):
    """Register `jaxpen predict` on an argparse subparsers object; returns the parser."""
    pr = sub.add_parser(
        "predict", help="depth of one drop given by flags (SI units), or of every row of a CSV",
        description="One drop given by --d --rho --rho-g --phi --h [--omega]: with --params fit.json, its depth and "
                    "stderr under that fit (and a warning where it lies outside the fitted data); without, its "
                    "depth under --Kv --Kz0 and the spin law's --C (--chi-max), needed when the drop spins. "
                    "Or every row of a CSV, with --params. SI units.")
    pr.add_argument("csv", nargs="?", help="CSV of drops to predict (needs --params)")
    pr.add_argument("--params", help="fit.json from `jaxpen fit`")
    pr.add_argument("--out", help="output CSV (default: <csv>_predictions.csv)")
    for name, unit in [("d", "sphere diameter, m"), ("rho", "sphere density, kg/m^3"),
                       ("rho-g", "grain density, kg/m^3"), ("phi", "packing fraction"),
                       ("h", "drop height, m"), ("omega", "spin, rad/s (default 0)")]:
        pr.add_argument(f"--{name}", type=float, default=0.0 if name == "omega" else None, help=unit)
    pr.add_argument("--group", help="with --params: the fit's group (bed) of the drop, needed where it has several")
    pr.add_argument("--Kv", type=float, help="without --params: drag coefficient Kv")
    pr.add_argument("--Kz0", type=float, help="without --params: friction coefficient Kz(0)")
    pr.add_argument("--spin-law", help="without --params: spin law (default linear: chi = C nu)")
    pr.add_argument("--C", type=float, help="without --params: spin-law slope C; no default: needed when --omega "
                    "is not 0 (at omega = 0 the spin law has no effect and it may be left out)")
    pr.add_argument("--chi-max", type=float, help="without --params: saturation chi_max of the saturating and "
                    "rational laws (needed as --C is)")
    pr.add_argument("--tau", type=float, help="without --params: dimensionless torque stress of spin decay "
                    "(default: no decay)")
    pr.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2")
    pr.add_argument("--method", choices=["ode", "exact"], help="without --params: solver (default ode)")
    return pr


def check_predict_args(pr, a):
    """The flag combinations argparse cannot check: a usage error (SystemExit) on `pr`."""
    if a.csv is not None and a.params is None:
        pr.error("predict CSV needs --params fit.json")
    drop = ["d", "rho", "rho_g", "phi", "h"]
    needed = drop if a.params is not None else drop + ["Kv", "Kz0"]
    missing = [f"--{k.replace('_', '-')}" for k in needed if getattr(a, k) is None]
    if a.csv is None and missing:
        pr.error(f"predict needs a CSV with --params, or the drop's flags --d --rho --rho-g --phi --h with "
                 f"--params fit.json or with --Kv --Kz0 (missing: {' '.join(missing)})")
    if a.csv is None and a.params is None and a.group is not None:
        pr.error("--group needs --params fit.json")
