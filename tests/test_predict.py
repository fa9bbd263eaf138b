"""Prediction under a fit: differentiable in every input column (against central
differences of the concrete prediction), the fitted model as a pure function, and
the extrapolation flags."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

COLS = ("d", "rho", "rho_g", "phi", "h", "omega")
X0 = np.array([0.025, 8160.0, 2500.0, 0.6, 0.1, 5.0])  # a drop inside the fitted data of group A


def _concrete(res, x, field):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # shifted drops may leave the data's range
        return getattr(res.predict({**dict(zip(COLS, x.T)), "group": "A"}), field)


def _central(res, field, rel=1e-5):
    steps = rel * np.abs(X0)
    pts = np.concatenate([X0 + np.diag(steps), X0 - np.diag(steps)])
    v = np.asarray(_concrete(res, pts, field))
    return (v[:6] - v[6:]) / (2 * steps)


@pytest.mark.parametrize("field", ["depth", "stderr"])
def test_predict_is_differentiable_in_every_column(noisy_fit, field):
    res = noisy_fit
    f = lambda x: getattr(res.predict({**dict(zip(COLS, x)), "group": "A"}), field)
    want = _central(res, field)
    x = jnp.asarray(X0)
    for how in (jax.jacfwd, jax.grad):  # forward and reverse mode (grad is jacrev for a scalar output)
        got = np.asarray(jax.jit(how(f))(x))
        np.testing.assert_allclose(got, want, rtol=2e-5, err_msg=f"{how.__name__} of {field}")


def test_the_fitted_model_is_a_pure_function(noisy_fit):
    res = noisy_fit
    depth = res.model(*X0, group="A")
    assert float(depth) == pytest.approx(float(_concrete(res, X0[None], "depth")[0]), rel=1e-12)
    g = jax.grad(lambda h: res.model(0.025, 8160.0, 2500.0, 0.6, h, 5.0, group="A"))(0.1)
    np.testing.assert_allclose(g, _central(res, "depth")[4], rtol=2e-5)
    with pytest.raises(ValueError, match="say which bed with group="):
        res.model(*X0)


def test_extrapolated_drops_are_flagged_and_warned(noisy_fit):
    res = noisy_fit
    assert not res.predict().extrapolated.any() and res.predict().warnings == ()
    with pytest.warns(UserWarning, match="1 of 3 drops lie outside"):
        pred = res.predict({"d": 0.025, "rho": 8160.0, "rho_g": 2500.0, "phi": 0.6, "h": 0.1,
                            "omega": [0.0, 5.0, 40.0], "group": "A"})  # nu = 0.71 > the data's 0.36
    assert pred.extrapolated.tolist() == [False, False, True] and "outside" in pred.warnings[0]
    with pytest.warns(UserWarning, match="outside"):
        assert res.predict({"d": 0.025, "rho": 8160.0, "rho_g": 2500.0, "phi": 0.6, "h": 5.0, "omega": 0.0,
                            "group": "A"}).extrapolated.all()  # above the highest drop
    flags = jax.jit(lambda w: res.predict({"d": 0.025, "rho": 8160.0, "rho_g": 2500.0, "phi": 0.6, "h": 0.1,
                                           "omega": w, "group": "A"}).extrapolated)(jnp.array([5.0, 40.0]))
    assert np.asarray(flags).tolist() == [False, True]
