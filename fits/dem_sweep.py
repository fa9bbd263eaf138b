"""A DEM sweep: drops of a spinning steel sphere into two LAMMPS beds, fitted by jaxpen.

Close to the paper's DEM (a 15 mm sphere of density 7865 kg/m^3 into grains of
density 2600 kg/m^3 at phi = 0.554): two beds of about 10^4 Hertz-Mindlin grains,
each settled once, a loose one (rolling resistance 0.6, phi near 0.55) and a dense
one (none, phi near 0.6), and 30 drops into each over 5 heights and 6 spin ratios
nu = omega d / v_i from 0 to 10. The sphere spins freely about the vertical after
the contact. Then:

- each bed's 30 final depths are fitted by `jaxpen.compare` (every spin law, with
  and without spin decay), whose best converged fit is kept, and refitted with two
  other depth laws of `jaxpen.penetration` (the immersed cross-section, and a
  Janssen-like friction that saturates with depth);
- the report (``report.txt``), each bed's fit and comparison (``<bed>/fit.json``,
  ``<bed>/compare.json``), every drop's frames (``trajectories.csv``) and a figure
  (``dem_sweep.png``: per bed, the depth against h per nu with the fitted model,
  the residuals, and three drops' z(t) against `jaxpen.trajectory` under the fit)
  are written to --out.

Each drop runs in a LAMMPS process of its own (--workers at a time); a drop whose
folder already holds its trajectory is not run again, so that an interrupted sweep
goes on where it stopped. About 20 minutes on two cores.

Run:  pip install -e '.[dem]' && python fits/dem_sweep.py [--out DIR] [--workers 2] [--ship data/dem_sweep]
"""

import argparse
import math
import shutil
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

import jaxpen
import jaxpen.dem as dem

GRAINS = dict(d=3e-3, spread=0.1, rho=2600.0, friction=0.9, restitution=0.5)
BEDS = {"loose": dem.Grains(**GRAINS, rolling=0.6), "dense": dem.Grains(**GRAINS)}
BED = dict(container_d=0.08, depth=0.05, seed=1, settle_time=0.4)
SPHERE = dict(d=0.015, rho=7865.0)
HEIGHTS = (0.02, 0.05, 0.1, 0.2, 0.4)  # [m]
NUS = (0.0, 2.0, 4.0, 6.0, 8.0, 10.0)  # omega d / v_i


def run_sweep(out, workers):
    """({label: bed}, each drop's folder): the beds made once, each drop run where
    its folder has no trajectory yet."""
    beds = {}
    for label, grains in BEDS.items():
        folder = out / label / "bed"
        beds[label] = dem.Bed.load(folder) if (folder / "bed.json").exists() else dem.make_bed(folder, grains=grains,
                                                                                                **BED)
        b = beds[label]
        print(f"bed {label}: {b.n_grains} grains, surface {b.surface * 1e3:.1f} mm, phi = {b.phi:.3f}", flush=True)
    jobs = [(label, f"{label}_h{h * 1e3:03.0f}mm_nu{nu:04.1f}", h, nu * math.sqrt(2 * 9.81 * h) / SPHERE["d"])
            for label in BEDS for h in HEIGHTS for nu in NUS]

    def one(job):
        label, name, h, omega = job
        folder = out / label / "drops" / name
        if not (folder / "trajectory.csv").exists():
            dem.drop(beds[label], folder, h=h, omega=omega, name=name, group=label, **SPHERE)
            print(f"  {name}: done", flush=True)
        return folder

    with ThreadPoolExecutor(workers) as pool:
        return beds, list(pool.map(one, jobs))


def join(folders, path):
    """The drops' trajectory files, one after the other, as one trajectory file."""
    lines = []
    for f in folders:
        text = (f / "trajectory.csv").read_text().splitlines()
        lines += text if not lines else text[1:]
    path.write_text("\n".join(lines) + "\n")
    return path


def refit(res, ds, steps=200, immersion=False, lam=None):
    """`res`'s model with another depth law of `jaxpen.penetration`: the immersed
    cross-section (``immersion=True``) or a Janssen-like friction that saturates
    over a length lam [m] (``lam``: its starting value; fitted, one for all beds).
    Kv and Kz0 of each bed (and lam) are fitted to the same log depths by optax's
    L-BFGS from `res`'s values, the spin law held at `res`'s (a rational law's
    chi_max may sit at its bound, 1, where an unconstrained search cannot start):
    (values {name: value}, the sum of squared log residuals). Without a depth law it
    must find `res`'s own minimum."""
    import jax
    import jax.numpy as jnp
    import optax

    c = {k: jnp.asarray(v) for k, v in ds.columns.items() if k in ("d", "rho", "rho_g", "phi", "h", "omega", "g")}
    groups = res.groups
    gi = jnp.asarray([groups.index(g) for g in ds.group])
    shared = list(res.problem.layout.shared)
    p = res.params
    theta0 = jnp.asarray([np.log(p[f"{k}[{g}]"].value) for k in ("Kv", "Kz0") for g in groups]
                         + ([np.log(lam)] if lam is not None else []))
    law = {q: p[q].value for q in shared}
    n = len(groups)
    log_delta = jnp.log(jnp.asarray(ds.columns["delta"]))

    def loss(theta):
        Kv, Kz0 = jnp.exp(theta[:n])[gi], jnp.exp(theta[n:2 * n])[gi]
        depth_law = {"lam": jnp.exp(theta[-1])} if lam is not None else {"immersion": immersion}
        depth = jaxpen.penetration(**c, Kv=Kv, Kz0=Kz0, spin_law=res.spin_law, check=False, **law,
                                   **depth_law).depth
        return jnp.sum((jnp.log(depth) - log_delta) ** 2)

    opt = optax.lbfgs()
    value_and_grad = optax.value_and_grad_from_state(loss)

    @jax.jit
    def step(theta, state):
        value, grad = value_and_grad(theta, state=state)
        updates, state = opt.update(grad, state, theta, value=value, grad=grad, value_fn=loss)
        return optax.apply_updates(theta, updates), state

    theta, state = theta0, opt.init(theta0)
    for _ in range(steps):
        theta, state = step(theta, state)
    names = [f"{q}[{g}]" for q in ("Kv", "Kz0") for g in groups] + (["lam"] if lam is not None else [])
    return dict(zip(names, np.exp(np.asarray(theta)).tolist())), float(loss(theta))


def figure(fits, dsets, trajs, path):
    """Per bed (a row, its own fit): depth against h per nu (data and the fitted
    model), the weighted residuals, and three drops' z(t) against jaxpen.trajectory."""
    import matplotlib

    matplotlib.use("agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(BEDS), 3, figsize=(13.5, 4.0 * len(BEDS)), layout="constrained", squeeze=False)
    hh = np.geomspace(min(HEIGHTS) * 0.8, max(HEIGHTS) * 1.2, 60)
    for (a, b, t), label in zip(axes, BEDS):
        res, c = fits[label], dsets[label].columns
        nu = c["omega"] * c["d"] / np.sqrt(2 * c["g"] * c["h"])
        p = res.params
        law = {q: p[q].value for q in res.problem.layout.shared}
        phi = float(c["phi"][0])
        for i, n in enumerate(NUS):
            rows = np.isclose(nu, n)
            a.plot(c["h"][rows] * 1e3, c["delta"][rows] * 1e3, "o", color=f"C{i}", mfc="none",
                   label=f"DEM, $\\nu$ = {n:g}")
            model = res.predict({"d": SPHERE["d"], "rho": SPHERE["rho"], "rho_g": BEDS[label].rho, "phi": phi,
                                 "h": hh, "omega": n * np.sqrt(2 * 9.81 * hh) / SPHERE["d"], "group": label})
            a.plot(hh * 1e3, np.asarray(model.depth) * 1e3, "-", color=f"C{i}", lw=1.2)
            b.plot(c["h"][rows] * 1e3, res.residuals[rows], "o", color=f"C{i}", mfc="none")
        a.set(xscale="log", xlabel="drop height $h$ (mm)", ylabel="final depth $\\delta$ (mm)",
              title=f"bed {label}: $\\phi$ = {phi:.3f}; lines: its {res.spin_law} fit")
        a.legend(fontsize=7)
        b.axhline(0, color="k", lw=0.8)
        b.set(xscale="log", xlabel="drop height $h$ (mm)", ylabel="weighted residual $r/s$ (dimensionless)",
              title=f"residual scatter {res.residual_scatter:.1%} RMS")
        for ax in (a, b):
            ax.set_xticks([h * 1e3 for h in HEIGHTS], [f"{h * 1e3:g}" for h in HEIGHTS])
            ax.minorticks_off()
        traj = trajs[label]
        for k, i in enumerate((0, traj.n_drops // 2, traj.n_drops - 1)):
            cond = {q: float(traj.conditions[q][i]) for q in ("d", "rho", "rho_g", "phi", "h", "omega")}
            f = traj.frames(i)
            ts = np.linspace(0, float(traj.t[f].max()), 200)
            model = jaxpen.trajectory(**cond, t=ts, Kv=p[f"Kv[{label}]"].value, Kz0=p[f"Kz0[{label}]"].value,
                                      spin_law=res.spin_law, **law)
            t.plot(traj.t[f] * 1e3, traj.z[f] * 1e3, ".", ms=2, color=f"C{k}", label=f"DEM {traj.drops[i]}")
            t.plot(ts * 1e3, np.asarray(model.z) * 1e3, "-", color=f"C{k}", lw=1)
        t.invert_yaxis()
        t.set(xlabel="time after contact $t$ (ms)", ylabel="depth $z$ (mm)", title="lines: jaxpen.trajectory")
        t.legend(fontsize=7)
    fig.savefig(path, dpi=150)


def describe(bed):
    """A line of the bed and its drops."""
    g = bed.grains
    return (f"{bed.n_grains} grains (d = {g.d * 1e3:g} mm +- {g.spread:.0%}, rho_g = {g.rho:g} kg/m^3, friction "
            f"{g.friction:g}, rolling resistance {g.rolling:g}, restitution {g.restitution:g}, E = {g.youngs:g} Pa) "
            f"in a {bed.container_d * 1e3:g} mm cylinder, {bed.surface * 1e3:.1f} mm deep, phi = {bed.phi:.3f}; "
            f"{len(HEIGHTS) * len(NUS)} drops of a {SPHERE['d'] * 1e3:g} mm sphere (rho = {SPHERE['rho']:g} kg/m^3)")


def depth_laws(converged, ds, depth):
    """The paper's point projectile against the immersed cross-section of a sphere
    still shallower than its radius (every drop here stops within about two
    diameters) and against a friction that saturates with depth (Janssen-like, its
    length fitted from ten times the bed's `depth` [m]), each refitted with the best converged
    spin law without decay (neither goes with spin decay), its spin parameters held."""
    base = min((f for f in converged if not f.decay), key=lambda f: f.aic)
    _, rss_point = refit(base, ds)
    rss_base = float(np.sum(np.log(base.predicted / ds.columns["delta"]) ** 2))
    assert abs(rss_point - rss_base) <= 1e-6 * rss_base, (rss_point, rss_base)  # the refit finds the fit's minimum
    lines = [f"Depth laws, Kv and Kz0 refitted under the {base.spin_law} spin law as fitted (optax L-BFGS on the "
             "same log depths; dAIC = n ln(RSS / RSS_point) + 2 (its extra parameters)):",
             f"  point projectile (the paper's): RSS = {rss_point:.5g}"]
    for label, kw, extra in (("immersed cross-section:", {"immersion": True}, 0),
                             ("Janssen, lam fitted:", {"lam": 10 * depth}, 1)):
        values, rss = refit(base, ds, **kw)
        assert extra == 0 or rss <= rss_point * (1 + 1e-6), (label, rss, rss_point)  # nested: lam -> inf, the point
        lines.append(f"  {label:<31} RSS = {rss:.5g}, dAIC = {ds.n * np.log(rss / rss_point) + 2 * extra:+.1f}"
                     + "".join(f", {k} = {v:.4g}" for k, v in values.items()))
    return "\n".join(lines)


def settling(res, traj):
    """Per drop: the time the DEM sphere takes to come within 1 % of its final depth
    [s], and the model's stop time (`jaxpen.penetration`'s t_stop) under the fit."""
    dem_t = []
    p = res.params
    law = {q: p[q].value for q in res.problem.layout.shared}
    cond = {q: traj.conditions[q] for q in ("d", "rho", "rho_g", "phi", "h", "omega", "g")}
    group = np.asarray(traj.group)
    Kv = np.array([p[f"Kv[{g}]"].value for g in group])
    Kz0 = np.array([p[f"Kz0[{g}]"].value for g in group])
    model_t = np.asarray(jaxpen.penetration(**cond, Kv=Kv, Kz0=Kz0, spin_law=res.spin_law, tau=law.pop("tau", None),
                                            **law).t_stop)
    for i in range(traj.n_drops):
        f = traj.frames(i)
        z, t = traj.z[f], traj.t[f] - traj.t[f][0]
        dem_t.append(float(t[np.argmax(z >= 0.99 * z[-1])]))
    return np.asarray(dem_t), model_t


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="fits/out/dem_sweep", help="output folder (default: fits/out/dem_sweep)")
    ap.add_argument("--workers", type=int, default=2, help="LAMMPS runs at a time (default: 2)")
    ap.add_argument("--ship", metavar="DIR", help="also copy the data that ship (every drop's frames, the beds' "
                    "records and every deck) into DIR, e.g. data/dem_sweep")
    a = ap.parse_args()
    out = Path(a.out)
    beds, folders = run_sweep(out, a.workers)
    join(folders, out / "trajectories.csv")
    fits, dsets, trajs, sections = {}, {}, {}, []
    for label in BEDS:  # each bed its own fit: the spin's effect differs between them (the DEM page)
        traj = jaxpen.load_trajectories(join([f for f in folders if f.parent.parent.name == label],
                                             out / label / "trajectories.csv"))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ds = traj.depths()
        assert not caught, [str(w.message) for w in caught]  # every drop stopped before its run ended
        comp = jaxpen.compare(ds, folds=5)
        comp.to_json(out / label / "compare.json")
        converged = [comp.fits[r["model"]] for r in comp.rows if r["converged"]]
        res = min(converged, key=lambda f: f.aic)  # an unconverged fit's AIC is not its minimum
        res.to_json(out / label / "fit.json")
        fits[label], dsets[label], trajs[label] = res, ds, traj
        dem_t, model_t = settling(res, traj)
        ratio = dem_t / model_t
        timing = (f"Settling: the DEM's sphere comes within 1 % of its final depth {np.median(ratio):.2f} times as "
                  f"late as the fitted model stops (median over the {traj.n_drops} drops; {ratio.min():.2f} to "
                  f"{ratio.max():.2f}); the model's stop times run from {model_t.min() * 1e3:.1f} to "
                  f"{model_t.max() * 1e3:.1f} ms, the DEM's from {dem_t.min() * 1e3:.1f} to {dem_t.max() * 1e3:.1f} ms")
        sections += [f"==== bed {label}: {describe(beds[label])}", str(comp),
                     depth_laws(converged, ds, beds[label].surface), timing,
                     res.report()]
    text = "\n\n".join(sections)
    (out / "report.txt").write_text(text + "\n")
    figure(fits, dsets, trajs, out / "dem_sweep.png")
    print(text)
    print(f"\nwrote {out / 'report.txt'}, {out / 'dem_sweep.png'}, and each bed's fit.json and compare.json")
    if a.ship:
        ship(out, folders, Path(a.ship))


def ship(out, folders, dest):
    """The sweep's data as they ship: trajectories.csv, each bed's bed.in and
    bed.json, each drop's drop.in, in the folders they have in `out`, so that the
    drops' decks find their beds (the dumps and the beds' grains stay behind:
    LAMMPS remakes them from the decks)."""
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(out / "trajectories.csv", dest / "trajectories.csv")
    for label in BEDS:
        (dest / label / "bed").mkdir(parents=True, exist_ok=True)
        for name in ("bed.in", "bed.json"):
            shutil.copy(out / label / "bed" / name, dest / label / "bed" / name)
    for f in folders:
        target = dest / f.relative_to(out)
        target.mkdir(parents=True, exist_ok=True)
        shutil.copy(f / "drop.in", target / "drop.in")
    print(f"shipped into {dest}")


if __name__ == "__main__":
    main()
