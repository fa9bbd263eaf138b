"""The warnings a careful physicist gives, and errors that explain themselves.

Each warning fires on a data set made for it, stays with the result
(`Dataset.warnings`, carried first into `FitResult.warnings`; `Comparison.warnings`;
`Design.warnings`) and is silent on the shipped example and on well-posed data:

- spins given in rpm (round rad/s values written in rpm: nu too small to tell);
- phi and delta swapped (the reported case: phi = 0.032, delta = 0.6 m for d = 20 mm);
- two laws tied in `compare` (dAIC < 2);
- designs, and reachable depths, far outside the model's validity.

A bad drop under jax.jit raises with the check (and, for a design, the drop) in
the last line of the error, not equinox's advice.
"""

import functools
import math
import warnings

import jax
import numpy as np
import pytest

import jaxpen
from jaxpen._data.drops import Dataset
from jaxpen._studies.compare import tied

RPM = 60 / (2 * math.pi)  # rpm in 1 rad/s
# A new user's 20 drops: a 20 mm steel sphere on glass beads, four heights, spins of
# 0 to 8 rad/s (nu <= 0.5: in rpm still far below the nu of any implausible drop).
H, OMEGA = np.repeat([0.02, 0.05, 0.1, 0.2], 5), np.tile([0.0, 2.0, 4.0, 6.0, 8.0], 4)
SPHERE = dict(d=0.02, rho=7800.0, rho_g=2500.0, phi=0.6)


@functools.cache
def _depths():
    s = SPHERE
    delta = np.asarray(jaxpen.penetration_depth(s["d"], s["rho"], s["rho_g"], s["phi"], H, OMEGA,
                                                Kv=0.4, Kz0=7.0, C=0.05))
    return delta * np.exp(0.01 * np.random.default_rng(5).standard_normal(H.size))


def drops(**columns):
    """The 20 drops as columns (1 % noise, stated), with `columns` replaced."""
    n = H.size
    delta = _depths()
    cols = {k: np.full(n, v) for k, v in SPHERE.items()} | dict(h=H, omega=OMEGA, delta=delta, sigma=0.01 * delta)
    return cols | columns


def quiet(fn, *args, **kw):
    """(fn's result, the messages of the warnings it gave)."""
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = fn(*args, **kw)
    return out, [str(w.message) for w in rec]


def fit(cols):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the fit's own warnings of misread data are not the point here
        return jaxpen.fit(cols)


# ---- data: rpm, swapped columns ----------------------------------------------------

def test_the_made_up_drops_and_the_example_are_silent():
    assert quiet(Dataset.from_columns, drops())[1] == []
    assert quiet(jaxpen.load_example)[0].warnings == ()


def rpm_data():
    return quiet(Dataset.from_columns, drops(omega=OMEGA * RPM), name="rpm.csv")


def test_spins_in_rpm_warn():
    ds, msgs = rpm_data()
    nu_max = float(np.max(OMEGA * RPM * SPHERE["d"] / np.sqrt(2 * 9.81 * H)))
    assert nu_max < 5  # no range of PLAUSIBLE sees it: the round values do
    (msg,) = msgs
    assert msg.startswith("rpm.csv, index 1, column 'omega': 19.098593171027442 (16 of 20 rows spin; every spin "
                          "is a round number of rad/s written in rpm: 2, 4, 6, 8 rad/s x 60 / (2 pi)"), msg
    assert msg.endswith("the column reads as rpm: give omega in rad/s (rad/s = rpm x 2 pi / 60)"), msg
    assert ds.warnings == (msg,)


@pytest.mark.slow  # a fit of its own shape; tests/test_plausibility.py checks that a fit keeps a column's warning
def test_a_fit_of_spins_in_rpm_says_so_first():
    ds, (msg,) = rpm_data()
    assert fit(ds).warnings[0] == msg


def test_swapped_phi_and_delta_are_named_before_anything_else():
    cols = drops()
    cols["phi"], cols["delta"] = cols["delta"], np.full(H.size, 0.6)  # delta / d = 30
    ds, (msg,) = quiet(Dataset.from_columns, cols, name="swap.csv")
    assert msg.startswith(f"swap.csv, index 0, column 'phi': {float(cols['phi'][0])!r} (20 of 20 rows below 0.3; "
                          "plausible: phi from 0.3 to 0.74); columns 'phi' and 'delta' look swapped"), msg
    assert sum("column '" in m for m in ds.warnings) == 1  # one warning for the two columns


@pytest.mark.slow  # a fit of misread data; the fast tier checks that a fit carries the data's warnings first
def test_the_swap_is_the_fits_first_warning():
    cols = drops()
    cols["phi"], cols["delta"] = cols["delta"], np.full(H.size, 0.6)
    ds, (msg,) = quiet(Dataset.from_columns, cols, name="swap.csv")
    assert fit(ds).warnings[0] == msg  # before whatever the fit of misread data says of the spin law


# ---- compare: ties -------------------------------------------------------------------

def rows(**aic):
    """Comparison rows with these AICs ("__" for " + " in a model's name; k from its law)."""
    k = {"linear": 4, "saturating": 5, "rational": 5}
    out = [dict(model=m.replace("__", " + "), k=k[m.split("__")[0]] + ("__" in m), aic=a) for m, a in aic.items()]
    best = min(r["aic"] for r in out)
    return [r | dict(delta_aic=r["aic"] - best) for r in out]


def test_ties_name_the_laws_within_2_aic_and_not_a_nested_variant():
    # the shipped example (docs/studies.md): the decay variant scores exactly 2 more
    shipped = rows(linear=190.54, linear__decay=192.54, saturating=94.86, saturating__decay=96.86,
                   rational=120.57, rational__decay=118.26)
    assert [r["model"] for r in tied(shipped)] == ["saturating"]
    # linear best, the bounded laws that contain it within 2: their freedom is not supported
    assert [r["model"] for r in tied(rows(linear=100.0, saturating=101.99, rational=101.0))] == ["linear"]
    # linear within 2 of a bounded law: the saturation is not resolved
    assert [r["model"] for r in tied(rows(linear=101.5, saturating=100.0, saturating__decay=101.9))] == \
        ["saturating", "linear"]
    assert [r["model"] for r in tied(rows(saturating=100.0, rational__decay=100.5, rational=104.0))] == \
        ["saturating", "rational + decay"]
    assert len(tied(rows(saturating=100.0, rational=102.0))) == 1  # 2 is not a tie


@pytest.mark.slow  # a compare of its own; tests/test_fit.py keeps one in the fast tier
def test_compare_says_tied_when_two_laws_fit_alike():
    # Spins at two spin ratios only (nu = 1 and 4, one height): the saturating and
    # the rational law, two parameters each, both match both depth ratios.
    d, rho = 0.025, 8160.0
    h = np.array([0.02, 0.05, 0.1, 0.2] + [0.1] * 8)
    nu = np.array([0.0] * 4 + [1.0, 4.0] * 4)
    omega = nu * np.sqrt(2 * 9.81 * h) / d
    delta = np.asarray(jaxpen.penetration_depth(d, rho, 2500.0, 0.6, h, omega, Kv=0.39, Kz0=7.2,
                                                spin_law="saturating", C=0.3, chi_max=0.5))
    delta = delta * np.exp(0.01 * np.random.default_rng(1).standard_normal(h.size))
    n = h.size
    cols = dict(d=np.full(n, d), rho=np.full(n, rho), rho_g=np.full(n, 2500.0), phi=np.full(n, 0.6), h=h,
                omega=omega, delta=delta, sigma=0.01 * delta)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        comp = jaxpen.compare(cols, folds=2)
    (msg,) = comp.warnings
    assert msg.startswith("tied: saturating (4 parameters) and rational (4 parameters) lie within 2 AIC units") \
        or msg.startswith("tied: rational (4 parameters) and saturating (4 parameters) lie within 2 AIC units"), msg
    text = str(comp)
    assert "Tied at the lowest AIC: " in text and "no single winner" in text and "Lowest AIC:" not in text, text


# ---- designs outside the model's validity -------------------------------------------

STEEL = (0.025, 8160.0, 2500.0, 0.6)  # the paper's 25 mm sphere, its Kv, Kz0, C
KW = dict(Kv=0.39, Kz0=7.2, C=0.08)


def test_a_design_far_outside_the_models_validity_says_so():
    # The reported case: a 50 mm depth by spin at h = 0.1 m is fine, but the linear
    # law's reachable range runs to C nu = 1 - 1e-3, metres deep.
    r, msgs = quiet(jaxpen.design_spin, 0.05, *STEEL, 0.1, check=False, **KW)
    assert int(r.status) == 0 and float(r.reach_hi) > 9.9
    (msg,) = r.warnings
    assert msg.startswith("design_spin: the reachable range runs to 9981") and "(399 d), far outside the model's " \
        "validity: depths beyond 500 mm (20 d, twice the ~10 d where published impact experiments stop) are not " \
        "predictions" in msg, msg
    assert msgs == [msg]
    # a depth of 40 diameters, and a drop from 50 m: the designed drops themselves
    r = quiet(jaxpen.design_spin, 1.0, *STEEL, 0.1, check=False, **KW)[0]
    assert r.warnings[0].startswith("design_spin: the designed depth 1000 mm is 40 sphere diameters (d = 25 mm), "
                                    "beyond 20 d"), r.warnings
    r, msgs = quiet(jaxpen.design_height, np.array([0.05, 0.3]), *STEEL, 0.0, **KW)  # check=True: the designs only
    assert r.value[1] > 8.6 and r.warnings == tuple(msgs)  # sqrt(2 g h) > 13 m/s
    (msg,) = msgs
    assert msg.startswith("design_height at index (1,): the designed drop hits at sqrt(2 g h) = ") and \
        "beyond 13 m/s, twice the top of the impact speeds the drag law was calibrated at (6.5 m/s) (1 of 2 " \
        "designs); outside the model's validity the design is not a prediction" in msg, msg


def test_a_design_inside_the_models_validity_is_silent():
    r, msgs = quiet(jaxpen.design_height, np.array([0.03, 0.05, 0.12]), *STEEL, 0.0, check=False, **KW)
    assert np.all(np.asarray(r.status) == 0) and float(np.max(r.reach_hi)) > 0.3  # up to 14 d at h = 100 m
    assert r.warnings == () and msgs == []
    assert quiet(jaxpen.design_spin, 0.05, *STEEL, 0.1, **KW)[1] == []  # check=True judges the design, not the range


# ---- errors under jax.jit ---------------------------------------------------------------

def last_line(fn, *args):
    with pytest.raises(Exception) as e:
        jax.block_until_ready(fn(*args))
    text = str(e.value)
    assert "equinox" not in text, text[-2000:]
    return text.strip().splitlines()[-1]


@pytest.mark.slow  # the fast tier checks bad input under jit and vmap in tests/test_api.py
def test_a_bad_drop_under_jit_ends_with_the_check():
    line = last_line(jax.jit(lambda h: jaxpen.penetration(0.02, 7800.0, 2500.0, 0.6, h, 0.0, Kv=0.4, Kz0=7.0,
                                                          C=0.05).depth), -1.0)
    assert line.startswith("ValueError: ") and "h (drop height, m) must be finite and >= 0" in line, line
    # a design names the check and the drop's inputs
    line = last_line(jax.jit(lambda t: jaxpen.design_height(t, *STEEL, 0.0, **KW).value), 0.001)
    assert line.startswith("ValueError: design_height: target is shallower than the depth of the sphere laid on "
                           "the surface"), line
    assert line.endswith("C=0.08, Kv=0.39, Kz0=7.2, d=0.025, g=9.81, omega=0, phi=0.6, rho=8160, rho_g=2500, "
                         "target=0.001"), line
