"""The differentiation contract and the float64 precondition, field by field.

Every floating-point field of `Penetration`, `Prediction` and `Design`, and the
fitted model, is either differentiable (jacfwd and jacrev against central
differences in float64, under jit and vmap too) or documented as not, and then
gives NaN under differentiation, never a silent 0. Integer and boolean fields
(status, n_roots, extrapolated) carry no tangent at all.

The tolerance: the solves run at rtol 1e-12, so a central difference with a
relative step e has a rounding error ~1e-12 / e and a truncation error ~e^2
(relative, for elasticities of order one); e = 1e-4 keeps both near 1e-8, well
inside the 1e-6 the contract promises.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpen

REL_STEP = 1e-4
TOL = 1e-6  # the contract: derivatives within 1e-6 (relative, as elasticities) of central differences

NAMES = ("d", "rho", "rho_g", "phi", "h", "omega", "g", "Kv", "Kz0", "C")
POINT = np.array([0.02, 7800.0, 2500.0, 0.6, 0.2, 30.0, 9.81, 0.4, 7.0, 0.05])
FIELDS = ("depth", "depth_tilde", "t_stop", "nu", "Kz", "L")


def _pen(q, **kw):
    d, rho, rho_g, phi, h, omega, g, Kv, Kz0, C = (q[..., i] for i in range(10))
    return jaxpen.penetration(d, rho, rho_g, phi, h, omega, g=g, Kv=Kv, Kz0=Kz0, C=C, **kw)


def _fields(q, **kw):
    out = _pen(q, **kw)
    return jnp.stack([getattr(out, f) for f in FIELDS], axis=-1)


def central(f, x, rel=REL_STEP):
    """Central differences of f (a batch of points (n, k) -> (n, m), concrete) at x
    (k,), all 2 k shifted points in one batch: (m, k)."""
    steps = rel * np.abs(x)
    shifted = x + np.concatenate([np.diag(steps), -np.diag(steps)])
    y = np.asarray(f(shifted))
    k = x.size
    return ((y[:k] - y[k:]) / (2 * steps[:, None])).T


def assert_elasticities(J, fd, x, y):
    """J and fd (m, k) agree as elasticities (d log y / d log x) within TOL."""
    scale = np.abs(x)[None, :] / np.abs(y)[:, None]
    np.testing.assert_allclose(np.asarray(J) * scale, fd * scale, rtol=TOL, atol=TOL)


@pytest.fixture(scope="module")
def penetration_fd():
    fd = central(lambda q: _fields(q), POINT)
    return fd, np.asarray(_fields(POINT))


def test_every_penetration_field_matches_central_differences(penetration_fd):
    fd, y = penetration_fd
    fwd = jax.jit(jax.jacfwd(_fields))(jnp.asarray(POINT))
    rev = jax.jacrev(_fields)(jnp.asarray(POINT))
    for J in (fwd, rev):
        assert_elasticities(J, fd, POINT, y)
    # the stop time's derivative is not silently 0: it is the -(dv/dq)/(dv/dt) of the sensitivities
    j = FIELDS.index("t_stop")
    assert np.all(np.abs(fwd[j, [NAMES.index(n) for n in ("h", "Kv", "Kz0", "rho")]]) > 0)


@pytest.mark.slow  # compiles its own derivative programs; the fast tier keeps one of each kind
def test_t_stop_under_vmap_and_grad_of_an_array_input(penetration_fd):
    fd, _ = penetration_fd
    hs = jnp.array([0.05, 0.2, 0.6])
    q = jnp.broadcast_to(jnp.asarray(POINT), (3, 10)).at[:, 4].set(hs)
    by_vmap = jax.vmap(jax.grad(lambda qq: _pen(qq).t_stop))(q)
    summed = jax.grad(lambda hh: _pen(q.at[:, 4].set(hh)).t_stop.sum())(hs)
    np.testing.assert_allclose(by_vmap[:, 4], summed, rtol=1e-12)
    # the middle row is POINT: the same as the differences
    np.testing.assert_allclose(by_vmap[1], fd[FIELDS.index("t_stop")], rtol=TOL, atol=TOL * 1e-3)


@pytest.mark.slow  # compiles its own derivative programs; the fast tier keeps one of each kind
def test_spin_decay_stop_time_and_depth_derivatives():
    x = np.append(POINT, 0.3)  # tau

    def f(q):
        return _fields(q[..., :10], tau=q[..., 10])[..., :3]

    fd = central(f, x)
    J = jax.jacfwd(f)(jnp.asarray(x))
    assert_elasticities(J, fd, x, np.asarray(f(x)))


def test_laid_sphere_depth_is_differentiable_and_its_stop_time_is_not():
    """At h = 0 the depth's slope in h is finite (its limit at rest); the stop
    time's is infinite (t_stop has a finite slope in v_i = sqrt(2 g h)), so NaN."""
    q = jnp.asarray(POINT).at[4].set(0.0).at[5].set(0.0)
    g = jax.grad(lambda qq: _pen(qq).depth)(q)
    assert np.all(np.isfinite(g))
    # one-sided difference from h = 0 (the depth is smooth in h >= 0)
    e = 1e-7
    hs = np.array([e, 2 * e])
    dep = np.asarray(_pen(np.broadcast_to(np.asarray(q), (2, 10)).copy() + np.outer(hs, np.eye(10)[4])).depth)
    d0 = float(_pen(np.asarray(q)).depth)
    one_sided = (4 * dep[0] - dep[1] - 3 * d0) / (2 * e)  # second order
    np.testing.assert_allclose(g[4], one_sided, rtol=1e-5)
    assert np.isnan(jax.grad(lambda qq: _pen(qq).t_stop)(q)[4])


def test_closed_form_has_no_stop_time_and_says_so():
    q = jnp.asarray(POINT)
    out = _pen(q, method="exact")
    assert np.isnan(out.t_stop)
    assert np.isnan(jax.grad(lambda qq: _pen(qq, method="exact").t_stop)(q)).all()


# ---- under a fit: the prediction and the fitted model -----------------------------

DROP = dict(d=0.025, rho=8160.0, rho_g=2500.0, phi=0.6, h=0.1, omega=5.0)
COLS = tuple(DROP)


def _predict(res, q):
    cols = {k: q[..., i] for i, k in enumerate(COLS)} | {"group": "A"}
    return res.predict(cols)


@pytest.mark.slow  # compiles its own derivative programs; the fast tier keeps one of each kind
def test_every_prediction_field_matches_central_differences(noisy_fit):
    x = np.array(list(DROP.values()))

    def f(q):
        p = _predict(noisy_fit, q)
        return jnp.stack([p.depth, p.stderr], axis=-1)

    def concrete(q):
        p = _predict(noisy_fit, q)
        return np.stack([p.depth, p.stderr], axis=-1)

    fd = central(concrete, x)
    y = concrete(x)
    for J in (jax.jacfwd(f)(jnp.asarray(x)), jax.jacrev(f)(jnp.asarray(x))):
        assert_elasticities(J, fd, x, y)


# a scalar h: the case that broke. A second check of predict's derivative (tests/test_predict.py keeps
# grad, jacfwd and jacrev of its depth and stderr against central differences, for a drop of scalars): slow tier
@pytest.mark.slow
@pytest.mark.parametrize("shape", [(), (3,)])
def test_grad_of_predict_for_scalar_and_array_h(noisy_fit, shape):
    hs = jnp.full(shape, 0.1) * (1 + jnp.arange(int(np.prod(shape))).reshape(shape))

    def depth(h):
        return res_depth(noisy_fit, h).sum()

    g = jax.grad(depth)(hs)
    assert np.shape(g) == shape
    e = REL_STEP * np.asarray(hs)
    h = np.asarray(hs)
    fd = (np.asarray(res_depth(noisy_fit, h + e)) - np.asarray(res_depth(noisy_fit, h - e))) / (2 * e)
    np.testing.assert_allclose(g, fd, rtol=TOL)
    # the fitted model as a pure function: the same slope
    slope = jax.grad(lambda h: noisy_fit.model(*list(DROP.values())[:4], h, DROP["omega"], group="A").sum())(hs)
    np.testing.assert_allclose(slope, g, rtol=1e-12)


def res_depth(res, h):
    return res.predict(DROP | {"h": h, "group": "A"}).depth


# ---- designs ---------------------------------------------------------------------

# target, d, rho, rho_g, phi, omega, Kv, Kz0, C
DESIGN_ARGS = np.array([0.04, 0.02, 7800.0, 2500.0, 0.6, 30.0, 0.4, 7.0, 0.05])


def _design(q, **kw):
    t, d, rho, rho_g, phi, omega, Kv, Kz0, C = (q[..., i] for i in range(9))
    return jaxpen.design_height(t, d, rho, rho_g, phi, omega, Kv=Kv, Kz0=Kz0, C=C, **kw)


@pytest.mark.slow  # compiles its own derivative programs; the fast tier keeps one of each kind
def test_designed_height_and_nu_match_central_differences():
    def f(q):
        out = _design(q, check=False)
        return jnp.stack([out.value, out.nu], axis=-1)

    fd = central(f, DESIGN_ARGS)
    y = np.asarray(f(DESIGN_ARGS))
    assert_elasticities(jax.jacfwd(f)(jnp.asarray(DESIGN_ARGS)), fd, DESIGN_ARGS, y)


def test_design_search_fields_have_no_derivative_and_say_so():
    """The reachable range and where it is found come from the search's grid: not
    differentiable, so NaN under differentiation rather than a silent 0."""
    fields = ("reach_lo", "reach_hi", "lo_at", "hi_at")
    g = jax.jit(jax.jacrev(lambda q: {f: getattr(_design(q, check=False), f) for f in fields}))(
        jnp.asarray(DESIGN_ARGS))
    for field in fields:
        assert np.all(np.isnan(g[field])), field


# ---- float64 as a precondition ------------------------------------------------------

def _entry_points(res):
    drop = dict(d=0.02, rho=7800.0, rho_g=2500.0, phi=0.6)
    kw = dict(Kv=0.4, Kz0=7.0, C=0.05)
    return {
        "penetration": lambda: jaxpen.penetration(**drop, h=0.1, omega=0.0, **kw),
        "penetration_depth": lambda: jaxpen.penetration_depth(**drop, h=0.1, omega=0.0, **kw),
        "design_height": lambda: jaxpen.design_height(0.04, **drop, omega=0.0, **kw),
        "design_spin": lambda: jaxpen.design_spin(0.04, **drop, h=0.1, **kw),
        "fit": lambda: jaxpen.fit(res.data),
        "fit_stepwise": lambda: jaxpen.fit_stepwise(res.data),
        "compare": lambda: jaxpen.compare(res.data),
        "plan": lambda: jaxpen.plan(res, 2, jaxpen.Limits(spheres=[(0.02, 7800.0)], h=(0.05, 0.5), omega=(0.0, 50.0)),
                                    group="A"),
        "predicted_stderr": lambda: jaxpen.predicted_stderr(res, drop | dict(h=0.1, omega=0.0, group="A")),
        "FitResult.predict": lambda: res.predict(),
        "FitResult.model": lambda: res.model(**drop, h=0.1, omega=0.0, group="A"),
        "JointFit.profile": lambda: res.profile("C"),
        "JointFit.bootstrap": lambda: res.bootstrap(8),
        "JointFit.sample": lambda: res.sample(draws=4, warmup=4, chains=1),
        "model.ode_depth_tilde": lambda: jaxpen.model.ode_depth_tilde(0.5, 0.4, 7.0),
        "model.exact_depth_tilde": lambda: jaxpen.model.exact_depth_tilde(0.5, 0.4, 7.0),
    }


def test_every_entry_point_refuses_without_float64(noisy_fit):
    calls = _entry_points(noisy_fit)
    jax.config.update("jax_enable_x64", False)
    try:
        for name, call in calls.items():
            with pytest.raises(jaxpen.PrecisionError, match=r"jax_enable_x64.*jax\.config\.update"):
                call()
                pytest.fail(f"{name} ran without float64")
    finally:
        jax.config.update("jax_enable_x64", True)
    assert jnp.zeros(1).dtype == jnp.float64
