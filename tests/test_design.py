"""Inverse design (jaxpen._si.design): round trips through penetration_depth, one
return type against the closed-form inverse, implicit gradients against finite
differences, unreachable targets, and the CLI.

Compiles dominate the run time (~5 s per new shape, law or transformation), so the
tests share a few shapes: scalars, (2, 3) for the height round trip, (3,) for the spin.
"""

import argparse
import re

import jax
import numpy as np
import pytest

import jaxpen
from jaxpen._cli.main import add_design_parser, design_main
from jaxpen._si.design import design_height, design_spin

MESSAGES = jaxpen.model.DESIGN_MESSAGES

# The paper's 25 mm steel sphere on 1 mm glass beads, with its Kv, Kz0 and C.
SPHERE = (0.025, 8160.0, 2500.0, 0.6)
KW = dict(Kv=0.39, Kz0=7.2, C=0.08)
SAT = dict(Kv=0.39, Kz0=7.2, C=0.08, chi_max=0.7, spin_law="saturating")


def depth(h, omega, **kw):
    return np.asarray(jaxpen.penetration_depth(*SPHERE, h, omega, **(kw or KW)))


def reach(message):
    """The reachable range (lo, hi) [m] quoted by an error message."""
    m = re.search(r"reachable range ([0-9.e+-]+) mm .* to ([0-9.e+-]+) mm", message)
    assert m, message
    return 1e-3 * float(m.group(1)), 1e-3 * float(m.group(2))


@pytest.mark.slow  # its own batch shapes; the fast tier keeps the height's closed-form oracle below
def test_design_height_round_trip():
    targets = np.array([0.03, 0.05, 0.12])
    omega = np.array([[0.0], [10.0]])
    r = design_height(targets, *SPHERE, omega, check=False, **KW)  # one vmapped call, shape (2, 3)
    assert r.value.shape == (2, 3) and np.all(np.asarray(r.status) == 0)
    h = np.asarray(r.value)
    np.testing.assert_allclose(depth(h, omega), np.broadcast_to(targets, (2, 3)), rtol=1e-9, atol=0)
    # Without spin the depth rises with h: one root. At 10 rad/s the depth falls from
    # C nu ~ 1 at tiny h, has a minimum, then rises: two roots; by default the
    # largest (the ordinary drop, beyond the minimum) is returned.
    assert np.all(np.diff(h[0]) > 0)
    np.testing.assert_array_equal(np.asarray(r.n_roots), [[1, 1, 1], [2, 2, 2]])
    assert np.all(np.diff(h[1]) > 0) and np.all(h[1] > np.asarray(r.lo_at)[1])
    small = design_height(targets, *SPHERE, 10.0, check=False, root="smallest", **KW)
    hs = np.asarray(small.value)
    assert np.all(np.diff(hs) < 0) and np.all(hs < np.asarray(small.lo_at))
    np.testing.assert_allclose(depth(hs, 10.0), targets, rtol=1e-9, atol=0)
    nu = 10.0 * SPHERE[0] / np.sqrt(2 * 9.81 * h[1])
    np.testing.assert_allclose(np.asarray(r.nu)[1], nu, rtol=1e-12)
    assert np.all(0.08 * nu < 1)


@pytest.mark.parametrize("law,targets", [
    ("linear", [0.05, 0.08, 0.2]),
    # a second law of the same round trip: slow tier
    pytest.param("saturating", [0.05, 0.07, 0.09], marks=pytest.mark.slow),
])
def test_design_spin_round_trip(law, targets):
    kw = KW if law == "linear" else SAT
    omega = np.asarray(design_spin(np.array(targets), *SPHERE, 0.1, **kw).value)
    assert np.all(omega > 0) and np.all(np.diff(omega) > 0)
    np.testing.assert_allclose(depth(0.1, omega, **kw), targets, rtol=1e-9, atol=0)


def closed_form_height(target, Kv=0.39, Kz0=7.2):
    """The drop height [m] of a depth target [m] without spin, inverting the
    constant-coefficient law: u = v~^2 obeys du/dz~ = 2 (1 - Kv u - Kz z~), so
    u(z~) = a + b z~ + (u0 - a) exp(-2 Kv z~) with a = 1/Kv + Kz/(2 Kv^2), b = -Kz/Kv,
    and u(delta~) = 0 gives u0 = 2 h / L."""
    L = float(jaxpen.model.length_scale(*SPHERE))
    dt = np.asarray(target) / L
    a, b = 1 / Kv + Kz0 / (2 * Kv**2), -Kz0 / Kv
    return L * (a - (a + b * dt) * np.exp(2 * Kv * dt)) / 2


def closed_form_spin(target, h, Kv=0.39, Kz0=7.2, C=0.08, g=9.81):
    """The spin [rad/s] of a depth target [m] at height h [m], linear law: u(delta~) = 0
    (see closed_form_height) is linear in Kz; then Kz = Kz0 (1 - C nu), nu = omega d / v_i."""
    L = float(jaxpen.model.length_scale(*SPHERE))
    dt, u0 = np.asarray(target) / L, 2 * h / L
    E = np.exp(-2 * Kv * dt)
    Kz = (u0 * E + (1 - E) / Kv) / (dt / Kv - (1 - E) / (2 * Kv**2))
    return (1 - Kz / Kz0) / C * np.sqrt(2 * g * h) / SPHERE[0]


# the spin design compiles programs of its own: the slow tier (the fast tier keeps the height's)
@pytest.mark.parametrize("kind", ["height", pytest.param("spin", marks=pytest.mark.slow)])
def test_one_return_type_for_every_check_and_under_jit(kind):
    """A `Design` for check=True, check=False and under jax.jit, with the same
    numbers, and its value the closed-form inverse of the law."""
    if kind == "height":
        design, fixed, targets = design_height, 0.0, np.array([0.03, 0.05, 0.12])
        expected = closed_form_height(targets)
    else:
        design, fixed, targets = design_spin, 0.1, np.array([0.05, 0.08, 0.2])
        expected = closed_form_spin(targets, fixed)
    results = {
        "check=True": design(targets, *SPHERE, fixed, **KW),
        "check=False": design(targets, *SPHERE, fixed, check=False, **KW),
        "jit": jax.jit(lambda t: design(t, *SPHERE, fixed, **KW))(targets),
    }
    first = results["check=True"]
    for name, r in results.items():
        assert type(r) is jaxpen.Design, name
        assert jax.tree.structure(r._replace(warnings=())) == jax.tree.structure(first._replace(warnings=())), name
        np.testing.assert_array_equal(np.asarray(r.status), 0, err_msg=name)
        np.testing.assert_array_equal(np.asarray(r.n_roots), 1, err_msg=name)
        np.testing.assert_allclose(np.asarray(r.value), expected, rtol=1e-8, atol=0, err_msg=name)
        for field in ("value", "nu", "reach_lo", "reach_hi", "lo_at", "hi_at"):
            np.testing.assert_allclose(np.asarray(getattr(r, field)), np.asarray(getattr(first, field)),
                                       rtol=1e-12, atol=0, err_msg=f"{name}: {field}")
    # check=False: a bad input is flagged, without value or range; its neighbours are designed
    bad = design(np.array([targets[0], -1.0, targets[2]]), *SPHERE, fixed, check=False, **KW)
    assert type(bad) is jaxpen.Design
    assert MESSAGES[int(bad.status[1]) - 1].startswith("target (depth, m) must be finite and > 0")
    for field in ("value", "nu", "reach_lo", "reach_hi", "lo_at", "hi_at"):
        assert np.isnan(np.asarray(getattr(bad, field))[1]), field
    np.testing.assert_array_equal(np.asarray(bad.value)[[0, 2]], np.asarray(first.value)[[0, 2]])


# compiles the design's derivative on its own: slow tier (the fast tier's differentiation of the
# design is tests/test_contract.py's, which compiles its Jacobian once for the contract)
@pytest.mark.slow
def test_design_height_gradients():
    def h_of(target, Kz0, omega):
        return design_height(target, *SPHERE, omega, Kv=0.39, Kz0=Kz0, C=0.08).value

    grad = jax.jit(jax.grad(h_of, argnums=(0, 1)))
    for omega, target in [(0.0, 0.04), (10.0, 0.04)]:
        g = grad(target, 7.2, omega)
        # The bisection stops at ~1e-11 relative in h: a step of 1e-4 keeps that noise
        # (and the O(step^2) truncation) below 1e-7.
        e = 1e-4
        fd_t = (h_of(target * (1 + e), 7.2, omega) - h_of(target * (1 - e), 7.2, omega)) / (2 * e * target)
        fd_k = (h_of(target, 7.2 * (1 + e), omega) - h_of(target, 7.2 * (1 - e), omega)) / (2 * e * 7.2)
        np.testing.assert_allclose(g[0], fd_t, rtol=1e-5)
        np.testing.assert_allclose(g[1], fd_k, rtol=1e-5)
    # Under a transformation an unreachable target raises at run time (equinox).
    with pytest.raises(Exception, match="shallower than the depth of the sphere laid on the surface"):
        jax.block_until_ready(grad(0.001, 7.2, 0.0))


def test_design_height_unreachable():
    d0 = float(depth(0.0, 0.0))  # the sphere laid on the surface
    d100 = float(depth(100.0, 0.0))
    with pytest.raises(ValueError, match="laid on the surface") as e:
        design_height(0.001, *SPHERE, 0.0, **KW)
    np.testing.assert_allclose(reach(str(e.value)), (d0, d100), rtol=1e-5)
    with pytest.raises(ValueError, match="up to h = 100 m") as e:
        design_height(1.0, *SPHERE, 0.0, **KW)
    np.testing.assert_allclose(reach(str(e.value)), (d0, d100), rtol=1e-5)
    # With spin: the minimum over h of the depth (about 22.7 mm at 10 rad/s).
    with pytest.raises(ValueError, match="shallower than any drop height reaches at this spin") as e:
        design_height(0.01, *SPHERE, 10.0, **KW)
    lo, hi = reach(str(e.value))
    hs = np.geomspace(1.2e-3, 2.4e-3, 6).reshape(2, 3)  # around the minimum
    assert float(depth(hs, 10.0).min()) * (1 + 1e-5) >= lo > 0.0226 and hi > 1.0
    with pytest.raises(ValueError, match="omega is too large for the linear spin law"):
        design_height(0.04, *SPHERE, 1e5, **KW)
    with pytest.raises(ValueError, match="target .* must be finite and > 0"):
        design_height(-0.04, *SPHERE, 0.0, **KW)


def test_bad_member_of_a_broadcast_batch_names_its_own_values():
    d = np.array([0.02, 0.025, 0.03])
    with pytest.raises(ValueError, match=r"design_height: target \(depth, m\) must be finite and > 0 at index "
                                         r"\(1, 0\) \(target=-1, d=0.02, .*\(3 of 6 drops cannot be designed\)"):
        design_height(np.array([[0.05], [-1.0]]), d, *SPHERE[1:], 0.0, **KW)


@pytest.mark.slow  # its own programs; the fast tier keeps the height's unreachable targets
def test_design_spin_unreachable():
    d0 = float(depth(0.1, 0.0))
    with pytest.raises(ValueError, match="spin only deepens") as e:
        design_spin(0.045, *SPHERE, 0.1, **KW)
    assert reach(str(e.value))[0] == pytest.approx(d0, rel=1e-5)
    with pytest.raises(ValueError, match=r"invalid beyond nu = 1/C") as e:
        design_spin(20.0, *SPHERE, 0.1, **KW)
    omega_top = (1 - 1e-3) / 0.08 * np.sqrt(2 * 9.81 * 0.1) / SPHERE[0]  # C nu = 1 - 1e-3
    assert reach(str(e.value))[1] == pytest.approx(float(depth(0.1, omega_top)), rel=1e-5)
    # Saturating: the deepest is the depth with Kz = Kz0 (1 - chi_max), as nu -> infinity.
    with pytest.raises(ValueError, match=r"Kz -> Kz0 \(1 - chi_max\)") as e:
        design_spin(np.array([0.05, 0.2, 0.07]), *SPHERE, 0.1, **SAT)
    deepest = float(jaxpen.penetration_depth(*SPHERE, 0.1, 0.0, Kv=0.39, Kz0=7.2 * 0.3, C=0.0))
    assert reach(str(e.value))[1] == pytest.approx(deepest, rel=1e-6)
    assert "at index (1,)" in str(e.value)
    r = design_spin(np.array([0.05, 0.2, 0.04]), *SPHERE, 0.1, check=False, **SAT)
    assert [MESSAGES[s - 1][:12] if s else "" for s in np.asarray(r.status)] == ["", "target is de", "spin only de"]
    assert np.isnan(np.asarray(r.value)[1:]).all() and np.isfinite(np.asarray(r.value)[0])


def _cli(argv):
    p = argparse.ArgumentParser(prog="jaxpen")
    add_design_parser(p.add_subparsers(dest="cmd", required=True))
    return design_main(p.parse_args(["design", *argv]))


SPHERE_FLAGS = ["--d", "0.025", "--rho", "8160", "--rho-g", "2500", "--phi", "0.6"]


def fit_result(groups, shared, spin_law="linear"):
    """A `jaxpen.FitResult` holding the given values (groups: {group: (Kv, Kz0)},
    shared: the spin law's parameters), as `jaxpen fit` would write it."""
    rows = [dict(group=g, d=0.025, rho=8160.0, rho_g=2500.0, phi=0.6, h=0.1, omega=0.0, delta=0.05) for g in groups]
    ds = jaxpen.Dataset.from_columns({k: [r[k] for r in rows] for k in rows[0]})
    law = jaxpen.model.get_spin_law(spin_law)
    layout = jaxpen.model.Layout.for_law(sorted(groups), law, "tau" in shared, 1.0, spin_free=False)  # no spin
    assert layout.shared == tuple(shared)
    values = np.array([groups[g][0] for g in layout.groups] + [groups[g][1] for g in layout.groups]
                      + list(shared.values()))
    P, N = layout.size, ds.n
    m = jaxpen.model
    return jaxpen.JointFit(
        objective="depths", layout=layout, data=ds,
        estimates=m.Estimates(values, np.full(P, 0.01), 1e-4 * np.eye(P), np.eye(P)),
        statistics=m.Statistics(loss=0.0, n_points=N, n_params=P, reduced_chi2=np.nan, aic=np.nan, bic=np.nan,
                                identified=False),
        convergence=m.Convergence(converged=True, iterations={"lm": 0}, grad_norm=0.0),
        per_drop=m.PerDrop(np.zeros(N), np.full(N, 0.05), np.zeros(N)))


def test_cli_design(capsys, tmp_path):
    assert _cli(["--target-depth", "0.04", *SPHERE_FLAGS, "--omega", "10", "--Kv", "0.39", "--Kz0", "7.2",
                 "--C", "0.08"]) == 0
    out = capsys.readouterr().out
    h = 1e-3 * float(re.search(r"h     = ([0-9.e-]+) mm", out).group(1))
    assert h == pytest.approx(float(design_height(0.04, *SPHERE, 10.0, **KW).value), rel=1e-6)
    assert "relative error" in out and "not monotone" in out and "nu" in out
    # The same from a fit.json.
    fit = tmp_path / "fit.json"
    fit_result({"exp": (0.39, 7.2), "other": (0.5, 9.0)}, {"C": 0.08}).to_json(fit)
    assert _cli(["--target-depth", "0.04", *SPHERE_FLAGS, "--omega", "10", "--params", str(fit),
                 "--group", "exp"]) == 0
    assert capsys.readouterr().out == out
    assert _cli(["--target-depth", "0.04", *SPHERE_FLAGS, "--omega", "10", "--params", str(fit)]) == 2
    assert "has groups exp, other: choose one with --group" in capsys.readouterr().err
    assert _cli(["--target-depth", "0.04", *SPHERE_FLAGS, "--omega", "10", "--params", str(fit),
                 "--group", "nope"]) == 2
    assert "has no group 'nope'" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("{}")
    assert _cli(["--target-depth", "0.04", *SPHERE_FLAGS, "--params", str(tmp_path / "bad.json")]) == 2
    assert "not a complete jaxpen fit.json" in capsys.readouterr().err
    # The spin at a given height.
    assert _cli(["--target-depth", "0.05", *SPHERE_FLAGS, "--h", "0.1", "--Kv", "0.39", "--Kz0", "7.2",
                 "--C", "0.08"]) == 0
    out = capsys.readouterr().out
    omega = float(re.search(r"omega = ([0-9.e+-]+) rad/s", out).group(1))
    assert depth(0.1, omega) == pytest.approx(0.05, rel=1e-6)
    # Unreachable: exit status 2, the range on stderr.
    assert _cli(["--target-depth", "0.045", *SPHERE_FLAGS, "--h", "0.1", "--Kv", "0.39", "--Kz0", "7.2",
                 "--C", "0.08"]) == 2
    err = capsys.readouterr().err
    assert "spin only deepens" in err and "reachable range 47.46" in err
    with pytest.raises(SystemExit):
        _cli(["--target-depth", "0.04", *SPHERE_FLAGS, "--h", "0.1", "--omega", "1", "--Kv", "1", "--Kz0", "7"])
