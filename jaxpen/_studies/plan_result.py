"""The result of `jaxpen.plan`: the drops to run, what they will teach, and their
report, figure and files."""

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._files.io import write_csv, write_text
from .._inference.params import Layout
from .._physics.scaling import spin_ratio
from .._si.api import penetration
from .criteria import AOptimal, COptimal, DOptimal, TOptimal
from .fisher import COLUMNS
from .limits import Limits

if TYPE_CHECKING:
    import matplotlib.figure


@dataclass(frozen=True)
class Plan:
    """The result of `jaxpen.plan`: the drops to run and what they will teach.

    Attributes:
        criterion: the criterion the drops were chosen by (`DOptimal`,
            `AOptimal`, `COptimal` with the parameter's full name, or `TOptimal`).
        spin_law: the name of the spin law planned for; decay: with spin decay.
        group: the group (bed) planned for.
        names: the P parameters planned for; values: their assumed values (P,)
            [natural units]; fixed: {name: value} of the fit's parameters held
            fixed (not planned for).
        noise: relative depth noise s [1] assumed for a new drop.
        drops: columns (n,) "group", "d" [m], "rho" [kg/m^3], "rho_g" [kg/m^3],
            "phi" [1], "h" [m], "omega" [rad/s], "g" [m/s^2], the model's depth
            "delta_pred" [m], "nu" [1], "chi" [1] and "extrapolated" (outside the
            fitted data's range, with extrapolate=True); a repeated drop is
            repeated.
        stderr_before, stderr_after: (P,) predicted standard errors [natural
            units] from the existing data alone (NaN without existing data, or
            where undetermined) and with the planned drops added.
        discrimination: for `TOptimal`, the expected likelihood-ratio statistic
            [1] between `spin_law` (true) and the rival law on existing + planned
            drops; NaN otherwise.
        existing: the fit's `Dataset` (None when planning from values).
        limits: the `Limits` given, with the bed used.
        n_candidates, n_valid: the grid's size and how many of its drops are
            valid; candidates: columns of the valid ones.
    """

    criterion: DOptimal | AOptimal | COptimal | TOptimal
    spin_law: str
    decay: bool
    group: str
    names: tuple
    values: np.ndarray
    fixed: dict
    noise: float
    drops: dict
    stderr_before: np.ndarray
    stderr_after: np.ndarray
    discrimination: float
    existing: object
    limits: Limits
    n_candidates: int
    n_valid: int
    candidates: dict

    @property
    def n(self) -> int:
        """The number of planned drops (a repeated drop counts each time)."""
        return int(self.drops["h"].shape[0])

    @property
    def columns(self) -> dict:
        """The planned drops as data-format columns without delta: "group", "d" [m],
        "rho" [kg/m^3], "rho_g" [kg/m^3], "phi" [1], "h" [m], "omega" [rad/s],
        "g" [m/s^2], each (n,). Add a "delta" column of measured depths [m] and
        pass them to `jaxpen.fit`, or pass them to `jaxpen.predicted_stderr`."""
        return {k: self.drops[k] for k in COLUMNS}

    def to_csv(self, path: "str | os.PathLike") -> None:
        """Write the drops in the data format without delta, plus the model's depth
        delta_pred [m] and nu [1] as information; fill in a delta column and fit it.

        Args:
            path: the CSV file to write (str or path), written atomically.

        Raises:
            OSError: the file cannot be written.
        """
        cols = list(COLUMNS) + ["delta_pred", "nu"]
        write_csv(path, cols + ["source"], ([str(self.drops["group"][i])]
                                            + [f"{float(self.drops[k][i]):.10g}" for k in cols[1:]] + ["plan"]
                                            for i in range(self.n)))

    def report(self) -> str:
        """The readable plan: the criterion, each parameter's stderr now and after
        the drops, and the drops (d [mm], rho [kg/m^3], h [mm], omega [rad/s], nu,
        chi, predicted depth [mm], how many times).

        Returns:
            The report, lines joined by newlines (also `str(plan)`).
        """
        crit = self.criterion._describe(self.spin_law)
        out = [f"jaxpen plan: {self.n} drops in group {self.group!r}, criterion {crit}",
               f"spin law {self.spin_law}{' with spin decay' if self.decay else ''}; relative noise of a new "
               f"depth {100 * self.noise:.3g} %; {self.n_valid} of {self.n_candidates} candidates valid", ""]
        out.append(f"{'parameter':<14}{'value':>12}{'stderr now':>14}{'stderr after':>14}{'ratio':>8}")
        for nm, v, b, a in zip(self.names, self.values, self.stderr_before, self.stderr_after):
            r = a / b if np.isfinite(a) and np.isfinite(b) and b > 0 else math.nan
            out.append(f"{nm:<14}{v:>12.5g}{_num(b):>14}{_num(a):>14}{_num(r, '.3f'):>8}")
        if isinstance(self.criterion, TOptimal):
            out.append(f"\nexpected likelihood-ratio statistic {self.spin_law} vs {self.criterion._rival}: "
                       f"{self.discrimination:.4g}")
        out += ["", f"{'d [mm]':>8}{'rho':>8}{'h [mm]':>10}{'omega':>9}{'nu':>8}{'chi':>8}{'delta [mm]':>12}{'n':>4}"]
        keys = [tuple(float(self.drops[k][i]) for k in ("d", "rho", "h", "omega")) for i in range(self.n)]
        for k in sorted(set(keys)):
            i = keys.index(k)
            out.append(f"{1e3 * k[0]:>8.4g}{k[1]:>8.5g}{1e3 * k[2]:>10.4g}{k[3]:>9.4g}{self.drops['nu'][i]:>8.3g}"
                       f"{self.drops['chi'][i]:>8.3g}{1e3 * self.drops['delta_pred'][i]:>12.4g}{keys.count(k):>4}"
                       + ("  extrapolated" if self.drops["extrapolated"][i] else ""))
        if self.drops["extrapolated"].any():
            out.append("\nextrapolated: outside the fitted data's range in (H~0, nu), where the model is untested")
        return "\n".join(out)

    def __str__(self):
        return self.report()

    def __repr__(self):
        return (f"<Plan of {len(self.drops['d'])} drops for group {self.group} ({type(self.criterion).__name__}, "
                f"spin law {self.spin_law}{' + decay' if self.decay else ''})>")

    def _repr_html_(self):
        """A notebook's view: each parameter's assumed value and its standard error
        now and with the planned drops, and the full report (the drops) folded."""
        from .._files.html import block, number

        rows = [[n, number(v), number(b), number(a)]
                for n, v, b, a in zip(self.names, self.values, self.stderr_before, self.stderr_after)]
        n = len(self.drops["d"])
        return block(f"Plan: {n} drops for group {self.group}, spin law {self.spin_law}",
                     ["parameter", "assumed value", "stderr now", f"stderr with the {n} drops"], rows,
                     text=self.report())

    def figure(self, titles: bool = False) -> "matplotlib.figure.Figure":
        """The chosen drops in the (H~0, nu) plane over the valid candidates and the
        data already taken in the same group.

        Args:
            titles: give the axes a title (the legend names the criterion either
                way).

        Returns:
            A matplotlib `Figure`, made without pyplot.
        """
        import matplotlib

        from .._files.style import STYLE, color, legend, marker, new_figure, plain_log_ticks

        with matplotlib.rc_context(STYLE):
            fig, ax = new_figure(figsize=(5.2, 3.8))
            values = {**self.fixed, **dict(zip(self.names, self.values))}
            K = values[Layout.name("Kv", self.group)], values[Layout.name("Kz0", self.group)]
            if self.existing is not None and (mine := self.existing.group == self.group).any():
                c = {k: v[mine] for k, v in self.existing.columns.items() if v is not None}
                H0, nu = _H0_nu(c, *K)
                ax.scatter(H0, nu, s=10, c="0.6", marker="x", lw=0.8,
                           label=f"existing data, group {self.group} ({int(mine.sum())})")
            dr, cand = self.drops, self.candidates
            H0, nu = _H0_nu(cand, *K)
            ax.scatter(H0, nu, s=7, c="0.55", marker="o", lw=0, alpha=0.6, label=f"valid candidates ({H0.size})",
                       zorder=1)
            H0, nu = _H0_nu(dr, *K)
            spheres = sorted(set(zip(dr["d"].tolist(), dr["rho"].tolist())))
            for i, (d, rho) in enumerate(spheres):
                sel = (dr["d"] == d) & (dr["rho"] == rho)
                pts = sorted(set(zip(H0[sel].tolist(), nu[sel].tolist())))
                count = np.array([sum(1 for p in zip(H0[sel], nu[sel]) if p == q) for q in pts])
                P = np.array(pts)
                ax.scatter(P[:, 0], P[:, 1], s=18 + 14 * (count - 1), color=color(i), marker=marker(i),
                           edgecolor="k", lw=0.5, zorder=3,
                           label=rf"planned, $d$ = {1e3 * d:.3g} mm, $\rho$ = {rho:.0f} kg/m$^3$ ({int(sel.sum())})")
                for (x, y), k in zip(pts, count):
                    if k > 1:
                        ax.annotate(f"\u00d7{k}", (x, y), xytext=(5, 4), textcoords="offset points", fontsize=7)
            ax.set_xscale("log")
            plain_log_ticks(ax.xaxis)
            ax.set_xlabel(r"total distance $\tilde H_0 = \tilde h + \tilde\delta_0$")
            ax.set_ylabel(r"spin parameter $\nu = \omega d / v_i$")
            if titles:
                ax.set_title(f"{self.n} planned drops, criterion {self.criterion._label}")
            legend(ax, ax.get_legend_handles_labels()[0], title=f"criterion {self.criterion._label}", title_fontsize=8)
        return fig

    def save(self, outdir: "str | os.PathLike", *, dpi: int = 200, figure: bool = True) -> "list[Path]":
        """Write plan.csv (`to_csv`), plan.txt (`report`) and plan.png (`figure`).

        Args:
            outdir: the folder (str or path), made if missing.
            dpi: the figure's resolution [dots per inch].
            figure: write plan.png as well.

        Returns:
            The paths written (a list of `pathlib.Path`).

        Raises:
            OSError: a file cannot be written.
        """
        from .._files.style import save

        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        self.to_csv(out / "plan.csv")
        write_text(out / "plan.txt", self.report() + "\n")
        return [out / "plan.csv", out / "plan.txt"] + ([Path(p) for p in save({"plan.png": self.figure()}, out,
                                                                              dpi=dpi)] if figure else [])


def _num(x, fmt=".4g"):
    return format(x, fmt) if np.isfinite(x) else "-"


def _H0_nu(c, Kv, Kz0):
    """(H~0, nu) of drops given by columns c: H~0 = (h + delta0) / L with the
    closed-form delta0 (omega = 0, the ODE's model to ~1e-11)."""
    h = np.asarray(c["h"], float)
    out = penetration(c["d"], c["rho"], c["rho_g"], c["phi"], h, 0.0 * h, g=c["g"], Kv=Kv, Kz0=Kz0,
                      spin_law="linear", C=0.0, method="exact", check=False)
    nu = np.abs(spin_ratio(np.asarray(c["omega"], float), np.asarray(c["d"], float), h, np.asarray(c["g"], float)))
    return (h + np.asarray(out.depth)) / np.asarray(out.L), nu

