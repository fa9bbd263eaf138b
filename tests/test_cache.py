"""The export cache (jaxpen/_runtime/cache.py): a warm entry is used, and a deleted,
truncated, corrupted or foreign entry, or a new version key, falls back to tracing
with the same numbers; a damaged compiled entry, or one of another machine, falls
back to the exported kernel. A cheap kernel stands in for the solver here; the fit
kernel's own round trip through the cache is checked against the plain jit, and
tests/test_install.py runs the installed command twice around a corrupted entry."""

import contextlib
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpen
from jaxpen._inference.objective import Evaluator, prepare
from jaxpen._runtime import cache as _cache

traces = []


@partial(jax.jit, static_argnames=("power",))
def kernel(x, data, power):
    traces.append(1)  # runs only while tracing
    return jnp.sum(data["a"] * x**power), data["b"] * x


@pytest.fixture
def cache(tmp_path):
    with _cache.use(tmp_path / "export"):
        yield tmp_path / "export"
    assert _cache.active() is None


def run(x=2.0):
    data = {"a": jnp.arange(3.0), "b": jnp.ones(3)}
    return _cache.call("test kernel", kernel, {"power": 3}, (jnp.asarray(x), data), tuple)


def fresh_process():
    _cache.active().memory.clear()  # what a new process has in memory: nothing
    kernel.clear_cache()
    traces.clear()


def loads(monkeypatch):
    """The kinds of entry the next calls load: "compiled" or "exported"."""
    loaded = []
    for kind, name in (("compiled", "_load_compiled"), ("exported", "_load")):
        def spy(*args, _f=getattr(_cache, name), _kind=kind):
            out = _f(*args)
            loaded.extend([_kind] if out else [])
            return out
        monkeypatch.setattr(_cache, name, spy)
    return loaded


def test_a_warm_entry_is_used_without_tracing(cache, monkeypatch):
    first = run()
    assert len(list(cache.glob("*.jaxexport"))) == len(list(cache.glob("*.xla"))) == 1 and traces
    fresh_process()
    loaded = loads(monkeypatch)
    again = run()
    assert not traces and loaded == ["compiled"]  # loaded, not traced
    np.testing.assert_array_equal(again[0], first[0])
    np.testing.assert_array_equal(again[1], first[1])
    assert float(first[0]) == 24.0  # sum(a * x^3) with a = 0, 1, 2 and x = 2


@pytest.mark.parametrize("damage", ["delete", "truncate", "flip", "garbage", "foreign"])
def test_a_damaged_compiled_entry_falls_back_to_the_exported_kernel(cache, damage, monkeypatch):
    reference = run()
    damage_entry(cache, ".xla", damage)
    fresh_process()
    loaded = loads(monkeypatch)
    got = run()
    assert not traces and loaded == ["exported"]
    np.testing.assert_array_equal(got[0], reference[0])
    np.testing.assert_array_equal(got[1], reference[1])
    fresh_process()
    run()
    assert loaded == ["exported", "compiled"]  # and the rewritten entry is good


def test_another_machines_compiled_entry_is_never_read(cache, monkeypatch):
    run()
    monkeypatch.setattr(_cache.active(), "machine", _cache.active().machine + ";another CPU")
    fresh_process()
    loaded = loads(monkeypatch)
    np.testing.assert_array_equal(run(3.0)[1], 3.0 * np.ones(3))
    assert loaded == ["exported"] and len(list(cache.glob("*.xla"))) == 2


def damage_entry(cache, suffix, damage):
    (entry,) = cache.glob("*" + suffix)
    raw = entry.read_bytes()
    if damage == "delete":
        entry.unlink()
    elif damage == "truncate":
        entry.write_bytes(raw[: len(raw) // 2])
    elif damage == "flip":
        entry.write_bytes(raw[:-100] + bytes([raw[-100] ^ 0xFF]) + raw[-99:])
    elif damage == "garbage":
        entry.write_bytes(b"\x00" * 64)
    else:  # a valid entry of another kernel under this name
        other = _cache._MAGIC + b"0" * 40 + raw[len(_cache._MAGIC) + 40:]
        entry.write_bytes(other)


@pytest.mark.parametrize("damage", ["delete", "truncate", "flip", "garbage", "foreign"])
def test_a_damaged_entry_falls_back_to_tracing(cache, damage):
    reference = run()
    next(cache.glob("*.xla")).unlink()  # (else the compiled kernel is loaded first)
    damage_entry(cache, ".jaxexport", damage)
    fresh_process()
    got = run()
    assert traces  # traced again
    np.testing.assert_array_equal(got[0], reference[0])
    np.testing.assert_array_equal(got[1], reference[1])
    fresh_process()
    run()
    assert not traces  # and the rewritten entry is good


def test_a_new_version_key_never_reads_an_old_entry(cache, monkeypatch):
    run()
    monkeypatch.setattr(_cache.active(), "version", _cache.active().version + ";jaxpen=next")
    fresh_process()
    np.testing.assert_array_equal(run(3.0)[1], 3.0 * np.ones(3))
    assert traces and len(list(cache.glob("*.jaxexport"))) == 2


def test_a_kernel_jitted_with_compiler_options_goes_through_the_cache(cache):
    # (penetration's blocks ask for XLA's elemental emitters: a jit with options
    # cannot be nested, so the export traces the function it wraps)
    options = {"xla_cpu_use_fusion_emitters": False}
    with_options = jax.jit(kernel.__wrapped__, static_argnames=("power",), compiler_options=options)
    data = {"a": jnp.arange(3.0), "b": jnp.ones(3)}
    call = lambda: _cache.call("options kernel", with_options, {"power": 3}, (jnp.asarray(2.0), data), tuple,
                               options=options)
    first = call()
    fresh_process()
    again = call()
    assert not traces and len(list(cache.glob("*.jaxexport"))) == 1  # written, then loaded
    assert float(first[0]) == float(again[0]) == 24.0


def test_new_shapes_and_unwritable_folders(tmp_path):
    (tmp_path / "ro").write_text("a file where the folder should be")
    with _cache.use(tmp_path / "ro" / "export"):
        np.testing.assert_array_equal(run(1.5)[1], 1.5 * np.ones(3))  # cannot write: still works


@pytest.mark.slow  # exports and compiles the fit kernel once more; the cheap kernel above checks the same paths
def test_the_fit_kernel_through_the_cache_is_the_plain_jit(noisy_csv, tmp_path):
    problem = prepare(jaxpen.load_csv(noisy_csv))
    theta = np.linspace(-1, 1, problem.layout.size)
    free = np.ones(problem.layout.size, bool)
    plain = Evaluator(problem, np.ones(problem.ds.n), free)(theta)
    with _cache.use(tmp_path):
        cached = Evaluator(problem, np.ones(problem.ds.n), free)(theta)
    assert len(list(tmp_path.glob("*.jaxexport"))) == 1
    np.testing.assert_array_equal(cached.r, plain.r)
    np.testing.assert_array_equal(cached.J, plain.J)


@pytest.fixture
def xla_cache(tmp_path):
    """JAX's persistent compilation cache in a folder of this test (off after it)."""
    from jax.experimental.compilation_cache import compilation_cache as cc

    names = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")
    before = {name: getattr(jax.config, name) for name in names}
    cc.reset_cache()
    jax.config.update(names[0], str(tmp_path / "xla"))
    jax.config.update(names[1], 0.0)
    yield
    for name, value in before.items():
        jax.config.update(name, value)
    cc.reset_cache()


def test_a_program_from_xlas_cache_is_not_kept_compiled(cache, xla_cache, monkeypatch):
    # A program that XLA's persistent cache returns serializes without its code:
    # jaxpen compiles its kernels without writing that cache, but an older jaxpen
    # (or JAXPEN_EXPORT_CACHE=0) may have written one. Then no compiled entry is
    # kept (its copy fails to run), and the exported kernel serves.
    reference = run()
    (entry,) = cache.glob("*.xla")
    assert not list((cache.parent / "xla").glob("jit_call-*"))  # the exported kernel's program
    monkeypatch.setattr(_cache, "_no_xla_cache_write", contextlib.nullcontext)
    entry.unlink()
    fresh_process()
    run()  # compiled again, and written to XLA's cache
    assert list((cache.parent / "xla").glob("jit_call-*"))
    entry.unlink()
    fresh_process()
    got = run()  # from XLA's cache: not kept
    assert not list(cache.glob("*.xla"))
    fresh_process()
    loaded = loads(monkeypatch)
    again = run()
    assert loaded == ["exported"] and not traces
    for a in (got, again):
        np.testing.assert_array_equal(a[0], reference[0])
        np.testing.assert_array_equal(a[1], reference[1])


class Keyed:
    """A static argument whose repr does not say what it does (as a spin law)."""

    def __init__(self, cache_key):
        self.cache_key = cache_key

    def __hash__(self):
        return hash(self.cache_key)

    def __eq__(self, other):
        return isinstance(other, Keyed) and other.cache_key == self.cache_key


@partial(jax.jit, static_argnames=("how",))
def keyed_kernel(x, how):
    traces.append(1)
    return (x * 2.0,)


def test_a_static_argument_is_keyed_by_its_cache_key(cache):
    def call(key, x=1.0):
        return _cache.call("keyed kernel", keyed_kernel, {"how": Keyed(key)}, (jnp.asarray(x),), tuple)

    np.testing.assert_array_equal(call(None)[0], 2.0)
    assert not list(cache.glob("*.jaxexport"))  # None: not cacheable, run as without the cache
    call("k:one")
    call("k:two")
    assert len(list(cache.glob("*.jaxexport"))) == 2  # one entry per key
    fresh_process()
    keyed_kernel.clear_cache()
    np.testing.assert_array_equal(call("k:one", 3.0)[0], 6.0)
    assert not traces


def test_spin_laws_cache_keys():
    assert {name: law.cache_key for name, law in jaxpen.SPIN_LAWS.items()} == {
        "linear": "law:linear", "saturating": "law:saturating", "rational": "law:rational"}
    # a law of the user's, even of a built-in law's name, is never keyed as one
    law = jaxpen.SpinLaw("linear", ("C",), lambda nu, p: 0.5 * p["C"] * nu, jaxpen.SPIN_LAWS["linear"].bounds)
    assert law.cache_key is None and _cache._static_key(law) is None
    assert _cache._static_key(jaxpen.SPIN_LAWS["linear"]) == "law:linear"


def test_use_is_reentrant_and_restores_the_store_before(tmp_path):
    assert _cache.active() is None
    with _cache.use(tmp_path / "a") as a:
        assert _cache.active() is a and a.directory == tmp_path / "a"
        with _cache.use(tmp_path / "a") as again:
            assert again is a  # the same folder: the same store, and what it has loaded
        with _cache.use(tmp_path / "b") as b:
            assert _cache.active() is b and b is not a
        assert _cache.active() is a
    assert _cache.active() is None


def test_the_active_store_reaches_the_compute_threads(cache):
    import threading

    from jaxpen._runtime import batching as _runtime

    seen = []

    def fn(i):
        seen.append((threading.current_thread().name, _cache.active()))
        return i

    assert _runtime.run_parallel(fn, range(8), ("test the active store", cache)) == list(range(8))
    assert all(store is _cache.active() for _, store in seen)
    if _runtime.threads() > 1:
        assert any(name.startswith("jaxpen") for name, _ in seen)  # (some ran on the pool)
