"""Input checks, errors under transformations, devices, the command line."""

import os
import subprocess
import sys

import jax
import numpy as np
import pytest
from conftest import Job, scipy_depth_tilde

import jaxpen
from jaxpen._runtime import batching as _runtime
from jaxpen._runtime.xla import FAST_COMPILE

GOOD = dict(d=0.02, rho=14920.0, rho_g=2500.0, phi=0.6, h=0.1, omega=5.0)
KW = dict(Kv=0.39, Kz0=7.2, C=0.08)

BAD = [
    (dict(d=0.0), {}, r"d \(sphere diameter, m\) must be finite and > 0"),
    (dict(rho=-1.0), {}, r"rho \(sphere density"),
    (dict(rho_g=0.0), {}, r"rho_g \(grain density"),
    (dict(phi=1.0), {}, r"phi \(packing fraction\) must be in \(0, 1\)"),
    (dict(phi=0.0), {}, r"phi \(packing fraction\)"),
    (dict(h=-0.01), {}, r"h \(drop height, m\) must be finite and >= 0"),
    (dict(h=0.0, omega=1.0), {}, r"0 when h = 0"),
    ({}, dict(Kv=0.0), r"Kv must be finite and > 0"),
    ({}, dict(Kz0=-1.0), r"Kz0 must be finite and > 0"),
    ({}, dict(C=-0.05), r"C \(spin law slope\) must be finite and >= 0"),  # not taken as |C|
    ({}, dict(C=float("nan")), r"C \(spin law slope\) must be finite"),
    (dict(omega=1000.0), {}, r"C \|nu\| < 1"),
    (dict(h=2.0), dict(max_steps=2), r"no stop \(v = 0\) found within the solver's step budget"),
]


@pytest.mark.parametrize("drop,extra,msg", BAD)
def test_bad_input_raises_value_error(drop, extra, msg):
    args = {**GOOD, **drop}
    with pytest.raises(ValueError, match=msg):
        jaxpen.penetration_depth(**args, **{**KW, **extra})


def test_bad_member_of_a_batch_is_located():
    h = np.array([0.1, 0.2, -1.0, 0.3])
    with pytest.raises(ValueError, match=r"index \(2,\).*1 of 4 drops"):
        jaxpen.penetration_depth(0.02, 14920.0, 2500.0, 0.6, h, 0.0, **KW)


def test_bad_member_of_a_broadcast_batch_names_its_own_values():
    # d broadcasts along the rows of h: the message quotes the bad drop's d
    h = np.array([[0.1, 0.2, 0.3], [0.1, 0.2, -1.0]])
    d = np.array([0.02, 0.025, 0.03])
    with pytest.raises(ValueError, match=r"at index \(1, 2\): d=0.03, .*h=-1, .*\(1 of 6 drops are invalid\)"):
        jaxpen.penetration_depth(d, 14920.0, 2500.0, 0.6, h, 0.0, **KW)


def test_laid_sphere_is_valid():
    """A sphere laid on the bed (h = 0): the depth of scipy's DOP853 with a terminal
    event (both solves at rtol ~1e-12, so agreement to 1e-9)."""
    depth = jaxpen.penetration_depth(0.02, 14920.0, 2500.0, 0.6, 0.0, 0.0, **KW)
    L = np.pi * 14920.0 * 0.02 / (6 * 2500.0 * 0.6)
    np.testing.assert_allclose(float(depth), L * scipy_depth_tilde(0.0, KW["Kv"], KW["Kz0"])[0], rtol=1e-9)


@pytest.mark.parametrize("method", ["ode", "exact"])
def test_bad_input_under_jit_and_vmap_raises(method):
    f = jax.jit(lambda phi: jaxpen.penetration_depth(0.02, 14920.0, 2500.0, phi, 0.1, 5.0, method=method, **KW))
    with pytest.raises(Exception, match=r"phi \(packing fraction\)"):
        jax.block_until_ready(f(1.5))
    g = jax.vmap(lambda w: jaxpen.penetration_depth(0.02, 14920.0, 2500.0, 0.6, 0.1, w, method=method, **KW))
    with pytest.raises(Exception, match=r"C \|nu\| < 1"):
        jax.block_until_ready(g(np.array([1.0, 1000.0])))


def test_bad_input_under_grad_raises_naming_the_problem():
    f = lambda phi: jaxpen.penetration_depth(0.02, 14920.0, 2500.0, phi, 0.1, 5.0, **KW)
    with pytest.raises(Exception, match=r"phi \(packing fraction\) must be in \(0, 1\)"):
        jax.grad(f)(1.5)
    # jit of grad: the depth is not returned, so its guard alone would be dropped
    # and the gradient silently 0; the inputs are guarded too
    jit_grad = jax.jit(jax.grad(f))  # one program for both calls
    with pytest.raises(Exception, match=r"phi \(packing fraction\)"):
        jax.block_until_ready(jit_grad(1.5))
    assert np.isfinite(jit_grad(0.6))


def test_unchecked_status_masks_bad_drops():
    out = jaxpen.penetration(0.02, 14920.0, 2500.0, 0.6, np.array([0.1, -1.0]), 0.0, check=False, **KW)
    assert list(np.asarray(out.status)) == [0, 5] and np.isnan(out.depth[1]) and np.isfinite(out.depth[0])
    assert jaxpen.model.MESSAGES[4].startswith("h (drop height")


def test_spin_law_parameters_are_checked():
    with pytest.raises(TypeError, match="takes parameters"):
        jaxpen.penetration_depth(**GOOD, Kv=0.39, Kz0=7.2)
    with pytest.raises(ValueError, match="unknown spin_law"):
        jaxpen.penetration_depth(**GOOD, **KW, spin_law="cubic")
    with pytest.raises(ValueError, match="method must be"):
        jaxpen.penetration_depth(**GOOD, **KW, method="euler")


_SHARDED = r"""
import jax, numpy as np, jaxpen
assert jax.device_count() == 4
h = np.geomspace(0.002, 2.0, 10)            # 10 drops: not a multiple of 4 devices
w = np.linspace(0.0, 10.0, 10)
ode = jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, h, w, Kv=0.39, Kz0=7.2, C=0.08)
exact = jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, h, w, Kv=0.39, Kz0=7.2, C=0.08, method="exact")
g = jax.grad(lambda C: jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, h, w, Kv=0.39, Kz0=7.2, C=C).sum())(0.08)
np.testing.assert_allclose(ode, exact, rtol=1e-8)
H = np.geomspace(0.002, 2.0, 2100)          # 3 blocks, dealt to the devices in turn
kw = dict(Kv=0.39, Kz0=7.2, C=0.08)
np.testing.assert_allclose(jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, H, 5.0, **kw),
                           jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, H, 5.0, method="exact", **kw), rtol=1e-8)
from jaxpen._si import api as _api
from jaxpen._physics.solve import Tolerances
flat = {k: np.full(10, 0.5) for k in ("d", "rho", "rho_g", "phi", "h", "omega", "g", "Kv", "Kz0", "C")}
compiled = _api._evaluate.lower(flat, jaxpen.model.get_spin_law("linear"), "ode", Tolerances()).compile()
assert all(len(s.device_set) == 4 for s in compiled.input_shardings[0][0].values())
from jaxpen._runtime import xla as _xla
assert _api.block_program()[1] == ({"xla_cpu_use_fusion_emitters": False} if _xla._applies("") else None)
print(repr(np.asarray(ode).tolist()), float(g))
"""


_FOUR_DEVICES = Job(
    subprocess.run, [sys.executable, "-c", _SHARDED], capture_output=True, text=True, timeout=300,
    # without the suite's process-wide emitters flag (conftest), so that the blocks'
    # own compiler option (_xla.elemental) is what this process runs
    env=dict(os.environ, XLA_FLAGS=os.environ.get("XLA_FLAGS", "").replace(FAST_COMPILE, "")
             + " --xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu"))


@pytest.mark.slow
def test_batches_split_across_four_host_devices():
    res = _FOUR_DEVICES.result()
    assert res.returncode == 0, res.stderr[-3000:]
    values, grad = res.stdout.strip().rsplit(" ", 1)
    h = np.geomspace(0.002, 2.0, 10)
    w = np.linspace(0.0, 10.0, 10)
    local = jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, h, w, **KW)
    np.testing.assert_allclose(eval(values), local, rtol=1e-12)
    depth_sum = lambda C: jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, h, w, Kv=0.39, Kz0=7.2, C=C).sum()
    g1 = jax.grad(depth_sum)(0.08)
    assert abs(float(grad) / float(g1) - 1) < 1e-10


def test_blocks_on_threads_give_the_numbers_of_single_blocks(monkeypatch):
    # Blocks of SMALL drops instead of CHUNK: the block program that other tests
    # compile serves (a CHUNK one would compile for this test alone, 2.5 s), and
    # 150 drops are three blocks, run on the block threads at once; shuffled, so
    # that sorting them by h~ into blocks and back is tested too.
    monkeypatch.setattr(_runtime, "CHUNK", _runtime.SMALL)
    h = np.random.default_rng(0).permutation(np.geomspace(0.002, 2.0, 150))
    depth = lambda h, **kw: jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, h, 5.0, **KW, **kw)
    together = depth(h)
    one_at_a_time = np.concatenate([depth(h[i:i + _runtime.SMALL]) for i in range(0, h.size, _runtime.SMALL)])
    np.testing.assert_array_equal(together, one_at_a_time)
    np.testing.assert_allclose(together, depth(h, method="exact"), rtol=1e-8)


def test_fast_compile_flag_is_added_only_where_measured(monkeypatch):
    from jaxpen._runtime import xla as _xla

    monkeypatch.setattr(_xla.importlib.metadata, "version", lambda dist: "0.10.2")
    assert _xla.with_fast_compile("") == _xla.FAST_COMPILE
    assert _xla.with_fast_compile("--a=1") == f"--a=1 {_xla.FAST_COMPILE}"
    assert _xla.with_fast_compile("--xla_cpu_use_fusion_emitters=true") == "--xla_cpu_use_fusion_emitters=true"
    # the blocks' per-program option, read from XLA_FLAGS when first needed
    monkeypatch.setenv("XLA_FLAGS", "")
    assert _xla.elemental() == {"xla_cpu_use_fusion_emitters": False}
    monkeypatch.setenv("XLA_FLAGS", _xla.with_fast_compile(""))  # as the command line sets it: already decided
    assert _xla.elemental() is None
    for other in ("0.9.0", "0.11.0", "1.0.0", "unparsable"):
        monkeypatch.setattr(_xla.importlib.metadata, "version", lambda dist, v=other: v)
        assert _xla.with_fast_compile("--a=1") == "--a=1", other


def test_cli_predict(capsys):
    from jaxpen._cli.main import main

    rc = main(["predict", "--d", "0.02", "--rho", "14920", "--rho-g", "2500", "--phi", "0.6", "--h", "0.1",
               "--omega", "5", "--Kv", "0.39", "--Kz0", "7.2", "--C", "0.08"])
    out = capsys.readouterr().out
    expect = 1e3 * float(jaxpen.penetration_depth(**GOOD, **KW))
    assert rc == 0 and f"{expect:.4f} mm" in out and "nu" in out and "delta~" in out
    rc = main(["predict", "--d", "0.02", "--rho", "14920", "--rho-g", "2500", "--phi", "1.6", "--h", "0.1",
               "--Kv", "0.39", "--Kz0", "7.2"])
    assert rc == 2 and "phi (packing fraction)" in capsys.readouterr().err
    rc = main(["predict", "--d", "0.02", "--rho", "14920", "--rho-g", "2500", "--phi", "0.6", "--h", "0.1",
               "--omega", "5", "--Kv", "0.39", "--Kz0", "7.2", "--C", "-0.08"])
    assert rc == 2 and "C (spin law slope) must be finite and >= 0" in capsys.readouterr().err
