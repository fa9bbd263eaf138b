"""A fit in Katsuragi and Durian's terms: the drag length d1 [m] and the friction
stiffness k [N/m] of each sphere in each bed.

The model's force law, m a = m g - (m / d1) v^2 - k z (Katsuragi and Durian 2007,
Nature Physics 3, 420), has

    d1 = (pi / 6) (rho / (rho_g phi)) d / Kv,    k = Kz rho_g phi g d^2,

so d1 belongs to a sphere (d, rho) in a bed (rho_g phi) and k also to its gravity g.
k is the stiffness without spin (Kz = Kz0); a spin nu lowers it by the spin law,
k(nu) = k (1 - chi(nu)). Each is one parameter times known constants, so its relative
standard error is that parameter's (delta method, exact for the linear map of Kz0 and
to first order for 1 / Kv).
"""

import math
from typing import NamedTuple

import numpy as np

from .._physics.scaling import length_scale


class ForceLaw(NamedTuple):
    """One sphere in one bed, in Katsuragi and Durian's terms (`FitResult.force_law`).

    Attributes:
        group: the bed (the data's group).
        d: the sphere's diameter [m].
        rho: the sphere's density [kg/m^3].
        rho_g: the grains' density [kg/m^3].
        phi: the bed's packing fraction [1].
        g: gravity [m/s^2].
        d1: the drag length (pi/6) (rho / (rho_g phi)) d / Kv [m].
        d1_stderr: its standard error [m] (NaN where Kv was fixed or is undetermined).
        k: the friction stiffness without spin, Kz0 rho_g phi g d^2 [N/m].
        k_stderr: its standard error [N/m] (NaN where Kz0 was fixed or is undetermined).
    """

    group: str
    d: float
    rho: float
    rho_g: float
    phi: float
    g: float
    d1: float
    d1_stderr: float
    k: float
    k_stderr: float


def force_law(fit):
    """[`ForceLaw`] of each distinct sphere, bed and gravity of the fit's drops, in
    the order they first appear."""
    c = fit.data.columns
    labels, group = np.unique(fit.data.group, return_inverse=True)
    table = np.column_stack([group.ravel(), *(c[k] for k in ("d", "rho", "rho_g", "phi", "g"))])
    first = np.sort(np.unique(table, axis=0, return_index=True)[1])  # whole columns: 10^6 drops in a blink
    params = fit.params
    rel = lambda name, K: math.nan if (se := params[name].stderr) is None else se / K
    out = []
    for i in first:
        g_label = str(labels[group.ravel()[i]])
        d, rho, rho_g, phi, g = (float(c[k][i]) for k in ("d", "rho", "rho_g", "phi", "g"))
        Kv, Kz0 = fit.layout.group_values(fit.values, g_label)
        d1 = float(length_scale(d, rho, rho_g, phi)) / Kv
        k = Kz0 * rho_g * phi * g * d**2
        out.append(ForceLaw(g_label, d, rho, rho_g, phi, g, d1, d1 * rel(f"Kv[{g_label}]", Kv), k,
                            k * rel(f"Kz0[{g_label}]", Kz0)))
    return out


SHOWN = 12  # rows of the report's table; `FitResult.force_law` has them all


def force_law_lines(fit):
    """The report's section (lines): the first SHOWN spheres and beds."""
    rows = force_law(fit)
    w = max(len(r.group) for r in rows) + 2
    lines = ["Katsuragi-Durian force law, m a = m g - (m / d1) v^2 - k z (k without spin), per sphere and bed:",
             f"  {'group':<{w}}{'d [mm]':>8}{'rho':>8}{'rho_g phi':>11}{'d1 [mm]':>11}{'stderr':>10}"
             f"{'k [N/m]':>11}{'stderr':>10}"]
    num = lambda x, f: "-" if not math.isfinite(x) else f.format(x)
    for r in rows[:SHOWN]:
        lines.append(f"  {r.group:<{w}}{1e3 * r.d:>8.4g}{r.rho:>8.5g}{r.rho_g * r.phi:>11.5g}"
                     f"{num(1e3 * r.d1, '{:.5g}'):>11}{num(1e3 * r.d1_stderr, '{:.2g}'):>10}"
                     f"{num(r.k, '{:.5g}'):>11}{num(r.k_stderr, '{:.2g}'):>10}")
    if len(rows) > SHOWN:
        lines.append(f"  ... and {len(rows) - SHOWN} more (FitResult.force_law() lists them all)")
    lines.append("  (rho, rho_g phi in kg/m^3; d1 = (pi/6) (rho / (rho_g phi)) d / Kv, k = Kz0 rho_g phi g d^2)")
    return lines
