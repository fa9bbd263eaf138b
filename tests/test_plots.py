"""A fit's figures: matplotlib Figures, saved as the five PNGs at >= 150 dpi, for a
small synthetic fit."""

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.special import lambertw

from matplotlib.figure import Figure

import jaxpen
from jaxpen._plots import FILES

# (group, d, rho, rho_g, phi, Kv, Kz0), drops (h [m], omega [rad/s])
_GROUPS = {
    "lab": ((0.02, 8000.0, 2500.0, 0.6, 0.39, 7.2), [(0.01, 0), (0.05, 0), (0.2, 0), (0.8, 0), (0.05, 5), (0.05, 10),
                                                   (0.2, 0), (0.2, 8)]),
    "dem": ((0.015, 7865.0, 2600.0, 0.554, 0.68, 26.8), [(0.01, 0), (0.03, 0), (0.01, 150), (0.01, 300)]),
}
C_TRUE = 0.05


def _exact_depth(d, rho, rho_g, phi, h, omega, Kv, Kz0, g=9.81):
    """Closed-form depth [m] (Lambert W, ../shared/PHYSICS.md) with Kz = Kz0 (1 - C nu)."""
    L = np.pi * rho * d / (6 * rho_g * phi)
    nu = omega * d / np.sqrt(2 * g * h)
    Kz = Kz0 * (1 - C_TRUE * nu)
    r = 2 * Kv / Kz
    xi = -(1 + r - r * Kv * 2 * h / L) * np.exp(-(1 + r))
    return L * (1 / Kz + (1 + lambertw(xi, 0).real) / (2 * Kv))


def tiny_fit(path):
    """Write a 12-row, two-group CSV at `path`; return (joint fit, stepwise fit)."""
    rng = np.random.default_rng(0)
    lines = ["group,d,rho,rho_g,phi,h,omega,delta,sigma"]
    for g, ((d, rho, rho_g, phi, Kv, Kz0), drops) in _GROUPS.items():
        for h, omega in drops:
            delta = _exact_depth(d, rho, rho_g, phi, h, omega, Kv, Kz0) * (1 + 0.01 * rng.standard_normal())
            lines.append(f"{g},{d},{rho},{rho_g},{phi},{h},{omega},{delta:.6g},{0.01 * delta:.3g}")
    path.write_text("\n".join(lines) + "\n")
    return jaxpen.fit(path), jaxpen.fit_stepwise(path)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    return tiny_fit(tmp_path_factory.mktemp("data") / "tiny.csv")


def test_figures_are_figures_and_save_as_five_pngs(fitted, tmp_path):
    joint, stepwise = fitted
    figs = joint.figures(baseline=stepwise)
    assert list(figs) == list(FILES) and all(isinstance(f, Figure) for f in figs.values())
    paths = joint.save_figures(tmp_path / "figs", baseline=stepwise)
    assert sorted(p.split("/")[-1] for p in paths) == sorted(FILES)
    for p in paths:
        with Image.open(p) as im:
            assert im.format == "PNG"
            assert min(im.info["dpi"]) >= 150, (p, im.info.get("dpi"))
            assert im.size[0] >= 600 and im.size[1] >= 400, (p, im.size)
            # not a blank canvas: a real figure has many distinct colours
            assert len(im.convert("RGB").getcolors(maxcolors=1 << 20) or ()) > 50, p
        assert (tmp_path / "figs" / p.split("/")[-1]).stat().st_size > 20_000, p
    # without a stepwise fit, Fig. 5 shows the joint law only and nothing breaks
    again = joint.save_figures(tmp_path / "figs2")
    assert len(again) == 5


def test_figures_drawn_by_child_processes_are_the_same_bytes(fitted, tmp_path, monkeypatch):
    """save draws on every core, in forked children; a child that fails leaves its
    figure to this process. Every way gives the same PNG bytes."""
    from jaxpen import _plots

    joint, stepwise = fitted
    figs = {k: v for k, v in joint.figures(baseline=stepwise).items() if k in (FILES[2], FILES[4])}
    children = _plots.save(figs, tmp_path / "children")
    parent, write = os.getpid(), _plots._write

    def fails_in_children(fig, path, dpi):
        if os.getpid() != parent:
            (tmp_path / f"child-{os.getpid()}").touch()
            raise OSError("a child fails")
        write(fig, path, dpi)

    monkeypatch.setattr(_plots, "_write", fails_in_children)
    fallback = _plots.save(figs, tmp_path / "fallback")
    assert len(list(tmp_path.glob("child-*"))) == (_plots.threads() > 1)  # one child drew beside this process
    monkeypatch.setattr(_plots, "threads", lambda: 1)  # one core: no child
    here = _plots.save(figs, tmp_path / "here")
    for a, b, c in zip(children, fallback, here):
        assert Path(a).read_bytes() == Path(b).read_bytes() == Path(c).read_bytes()
