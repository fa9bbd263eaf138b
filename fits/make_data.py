"""Write data/spinning_sphere_reconstructed.csv: a RECONSTRUCTED data set, not measurements.

The paper (Carvalho et al., arXiv 2405.05394) publishes its points only as figures.
This script rebuilds a data set of the same shape from the conditions the paper
states (Figs. 2 and 4 captions, Sec. IV) and its fitted laws, plus seeded noise:

- depth without spin: Eq. 3 solved by jaxpen (method="ode") with the paper's
  coefficients (experiments: Kv = 0.39, Kz0 = 7.2; DEM: Kv = 0.68, Kz0 = 26.84);
- spin: delta = delta0 (1 + B nu), B = 0.08, the measured trend of Fig. 4. The
  linear law chi = C nu is not used because it has no stopping point at the DEM's
  top nu (about 14, C nu about 1.13);
- noise: Gaussian, sigma = 1 mm (experiments, the probe's stated accuracy) or
  0.2 mm (DEM), recorded in the sigma column.

Run:  python fits/make_data.py [--out PATH]   (default: data/spinning_sphere_reconstructed.csv)
"""

import argparse
import csv
import os

import numpy as np

import jaxpen

SEED = 20240509
B = 0.08  # delta / delta0 = 1 + B nu (paper, Fig. 4)
G = 9.81  # m/s^2
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "spinning_sphere_reconstructed.csv")

EXPERIMENT = dict(rho_g=2500.0, phi=0.6, Kv=0.39, Kz0=7.2, sigma=1e-3)
DEM = dict(rho_g=2600.0, phi=0.554, Kv=0.68, Kz0=26.84, sigma=0.2e-3)

# Fig. 2 caption: (d [m], rho [kg/m^3], h_min [m], h_max [m]); 10 heights each, log-spaced
FIG2 = [(0.020, 14920.0, 0.055, 0.412), (0.025, 8160.0, 0.0545, 0.400),
        (0.030, 7710.0, 0.002, 0.391), (0.080, 1150.0, 0.003, 2.170)]
FIG2_N = 10
# Fig. 4 caption: (d [m], rho [kg/m^3], h [m]), each at every omega of FIG4_OMEGA
FIG4 = [(0.020, 14920.0, 0.057), (0.020, 14920.0, 0.412),
        (0.030, 7710.0, 0.002), (0.030, 7710.0, 0.045), (0.030, 7710.0, 0.391),
        (0.080, 1150.0, 0.003), (0.080, 1150.0, 0.008)]
FIG4_OMEGA = [0.0, 2.0, 4.0, 6.0, 8.0, 10.0]  # rad/s
# Sec. IV (DEM of Carvalho 2023): one sphere, one height, spin 0 to 418 rad/s
DEM_SPHERE = (0.015, 7865.0, 0.010)
DEM_OMEGA = [0.0, 25.0, 50.0, 100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 418.0]


def conditions():
    """One dict per drop (group, source, d, rho, rho_g, phi, h, omega, Kv, Kz0, sigma)."""
    rows = []
    exp = {k: EXPERIMENT[k] for k in ("rho_g", "phi", "Kv", "Kz0", "sigma")}
    for d, rho, h0, h1 in FIG2:
        # round to 0.1 mm, as heights are set in a lab; endpoints stay exact
        for h in np.round(np.geomspace(h0, h1, FIG2_N), 4):
            rows.append(dict(group="experiment", source="fig2", d=d, rho=rho, h=float(h), omega=0.0, **exp))
    for d, rho, h in FIG4:
        for w in FIG4_OMEGA:
            rows.append(dict(group="experiment", source="fig4", d=d, rho=rho, h=h, omega=w, **exp))
    d, rho, h = DEM_SPHERE
    dem = {k: DEM[k] for k in ("rho_g", "phi", "Kv", "Kz0", "sigma")}
    for w in DEM_OMEGA:
        rows.append(dict(group="dem", source="dem", d=d, rho=rho, h=h, omega=w, **dem))
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=OUT, help="CSV to write")
    out = p.parse_args(argv).out
    rng = np.random.default_rng(SEED)
    rows = conditions()
    col = lambda k: np.array([r[k] for r in rows])
    d, h, omega = col("d"), col("h"), col("omega")
    # Spinless model depth; spin enters only through the 1 + B nu factor.
    delta0 = np.asarray(jaxpen.penetration_depth(
        d, col("rho"), col("rho_g"), col("phi"), h, 0.0, Kv=col("Kv"), Kz0=col("Kz0"), g=G, method="ode", C=0.0,
    ))
    nu = omega * d / np.sqrt(2.0 * G * h)  # every h > 0 here
    model = delta0 * (1.0 + B * nu)
    sigma = col("sigma")
    delta = np.empty_like(model)
    for i in range(len(rows)):
        delta[i] = model[i] + rng.normal(0.0, sigma[i])
        while delta[i] <= 0:  # a depth must be positive; redraw rather than clip
            delta[i] = model[i] + rng.normal(0.0, sigma[i])

    names = ["group", "d", "rho", "rho_g", "phi", "h", "omega", "delta", "sigma", "source"]
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for r, x in zip(rows, delta):
            vals = {**r, "delta": x}
            w.writerow([v if isinstance(v, str) else f"{v:.10g}" for v in (vals[k] for k in names)])
    counts = {s: sum(r["source"] == s for r in rows) for s in ("fig2", "fig4", "dem")}
    print(f"wrote {len(rows)} rows to {os.path.normpath(out)}: {counts}")


if __name__ == "__main__":
    main()
