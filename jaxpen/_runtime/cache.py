"""Traced kernels kept on disk with `jax.export`, so that a warm process neither
traces nor (with JAX's persistent compilation cache) compiles them again.

Off by default: a library should not write to disk on its own. The command line
turns it on (`use`) beside the compilation cache. A kernel is keyed by its name,
its static arguments (each by its `cache_key` where it has one, else its repr), the
shapes and dtypes of its arguments, and a version key: the
versions of jax, jaxlib, diffrax, equinox and optimistix, the platform, and a hash of
jaxpen's own source files (so an edited kernel never meets a stale entry). An entry is
a header (magic, key, sha256 of the payload) and the serialized `Exported`; one that
is missing, truncated, corrupt or of another key is ignored and written again, and a
kernel that cannot be exported runs traced as usual. Nothing here can change a number:
the exported program is the one `jax.jit` would compile.

Beside each exported kernel the compiled program itself is kept (on one device),
so that a warm process does not lower the exported module again nor look it up in
XLA's cache, which cost a warm command more than running its programs. A compiled
program is specific to the
machine, so its key adds XLA's flags and the CPU's model and instruction-set flags
to the kernel's; an entry that does not load falls back to the exported kernel, and
one is written only after a copy loaded from its bytes ran and gave the same bits.
"""

import contextlib
import contextvars
import hashlib
import importlib.metadata
import os
import platform
import threading
from dataclasses import dataclass, field
from pathlib import Path

import jax
import numpy as np

from .._files.io import atomic_open

_MAGIC = b"jaxpen-export-1\n"


def _version_key():
    versions = []
    for dist in ("jax", "jaxlib", "diffrax", "equinox", "optimistix"):
        try:
            versions.append(f"{dist}={importlib.metadata.version(dist)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{dist}=?")
    src = hashlib.sha256()
    package = Path(__file__).resolve().parents[1]
    for path in sorted(package.rglob("*.py")):
        src.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes())
    return (f"{';'.join(versions)};{jax.default_backend()};devices={jax.local_device_count()};"
            f"x64={jax.config.jax_enable_x64};src={src.hexdigest()}")


def _machine_key():
    cpu = platform.processor()
    try:  # Linux: the model and the instruction sets the compiler may have used
        with open("/proc/cpuinfo") as f:
            cpu = "".join(sorted({line for line in f if line.startswith(("model name", "flags"))}))
    except OSError:
        pass
    return f"{platform.machine()};{cpu};XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}"


@dataclass
class Store:
    """An export cache: its folder (created when first written), the version key
    of its kernels, the machine key of its compiled programs (None: none kept, as
    with several devices) and what this process has loaded from it (key ->
    callable on flat leaves)."""

    directory: Path
    version: str
    machine: str | None
    memory: dict = field(default_factory=dict)

    @classmethod
    def open(cls, directory):
        return cls(Path(directory), _version_key(), _machine_key() if jax.local_device_count() == 1 else None)


# The active store, or None (off). A context variable, so that a `use` in one
# thread or task leaves the others alone; `_runtime.batching.run_parallel` hands it to its
# threads.
_active = contextvars.ContextVar("jaxpen_export_cache", default=None)


def active():
    """The active `Store`, or None."""
    return _active.get()


@contextlib.contextmanager
def use(directory):
    """Keep exported kernels in `directory` within the block; the store active
    before comes back after it. Reentrant: inside a block of the same folder, the
    same store (and what it has loaded) serves."""
    store = _active.get()
    if store is None or store.directory != Path(directory):
        store = Store.open(directory)
    token = _active.set(store)
    try:
        yield store
    finally:
        _active.reset(token)


def call(name, fn, static, args, rebuild, options=None, keep_compiled=True):
    """fn(*args, **static) for a jitted fn, through the export cache when one is
    active and no argument is traced; rebuild: flat output leaves -> fn's output;
    options: the compiler_options fn was jitted with (a loaded kernel needs them);
    keep_compiled: also keep the compiled program (else only the exported one,
    which XLA's own persistent cache then compiles).

    A static argument is keyed by its `cache_key` attribute where it has one (a
    str; None: it cannot be keyed, and fn runs traced as without the cache), else
    by its repr."""
    store = _active.get()
    leaves, treedef = jax.tree.flatten(args)
    if store is None or any(isinstance(a, jax.core.Tracer) for a in leaves):
        return fn(*args, **static)
    signature = [(tuple(getattr(a, "shape", ())), str(getattr(a, "dtype", type(a).__name__))) for a in leaves]
    statics = sorted((k, _static_key(v)) for k, v in static.items())
    if any(v is None for _, v in statics):
        return fn(*args, **static)
    text = repr((store.version, name, statics, str(treedef), signature))
    key = hashlib.sha256(text.encode()).hexdigest()[:40]
    run = store.memory.get(key)
    if run is None:
        exe = None if store.machine is None or not keep_compiled else hashlib.sha256(
            repr((key, store.machine, sorted((options or {}).items()))).encode()).hexdigest()[:40]
        run = exe and _load_compiled(store, exe, len(leaves))
        if not run:
            run = _load(store, key, options) or _export(store, key, fn, static, treedef, leaves, options)
            if exe:
                run = _compile(store, exe, run, leaves)
        store.memory[key] = run
    return rebuild(run(*leaves))


def _static_key(v):
    # An object whose repr does not fix its behaviour (a spin law is a name and
    # functions) says what does, or None where nothing does.
    return v.cache_key if hasattr(v, "cache_key") else repr(v)


def _path(store, key, suffix=".jaxexport"):
    return store.directory / f"{key}{suffix}"


def _read(path, key):
    """An entry's payload, or None if it is missing, unreadable, damaged or another key's."""
    try:
        raw = path.read_bytes()
    except OSError:
        return None
    magic, stored_key, digest, payload = raw.split(b"\n", 3) if raw.startswith(_MAGIC) else (None,) * 4
    if stored_key is None or stored_key != key.encode() or hashlib.sha256(payload).hexdigest().encode() != digest:
        return None
    return payload


def _write(store, path, key, payload):
    try:
        store.directory.mkdir(parents=True, exist_ok=True)
        with atomic_open(path, "wb") as f:
            f.write(_MAGIC + key.encode() + b"\n" + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)
    except OSError:  # a read-only or full cache: this run works, the next traces again
        pass


def _load(store, key, options):
    payload = _read(_path(store, key), key)
    try:
        exported = jax.export.deserialize(bytearray(payload))
    except Exception:  # a missing or damaged entry: trace again
        return None
    return jax.jit(exported.call, compiler_options=options)


def _load_compiled(store, key, n_args):
    payload = _read(_path(store, key, ".xla"), key)
    try:
        n_out, exe = payload.split(b"\n", 1)
        return _load_compiled_bytes(exe, n_args, int(n_out))
    except Exception:  # missing, damaged, or not loadable here: the exported kernel
        return None


def _load_compiled_bytes(exe, n_args, n_out):
    from jax.experimental import serialize_executable

    return serialize_executable.deserialize_and_load(
        exe, jax.tree.structure(((0,) * n_args, {})), jax.tree.structure([0] * n_out))


def _compile(store, key, jitted, leaves):
    """jitted's program for leaves, compiled (as its first call would) and kept.

    A program that XLA's persistent cache returned serializes without its code
    (jaxlib 0.10: loading it gives "Function ... not found" when run), so these
    programs are compiled without writing that cache (they are kept here), and an
    entry is written only once its loaded copy has run and returned the same bits."""
    from jax.experimental import serialize_executable

    with _no_xla_cache_write():
        compiled = jitted.lower(*leaves).compile()
    try:
        exe, _, out_tree = serialize_executable.serialize(compiled)
        loaded = _load_compiled_bytes(exe, len(leaves), out_tree.num_leaves)
        same = all(np.asarray(a).tobytes() == np.asarray(b).tobytes()
                   for a, b in zip(loaded(*leaves), compiled(*leaves), strict=True))
    except Exception:  # a program XLA cannot serialize, or whose copy does not run
        return compiled
    if same:
        _write(store, _path(store, key, ".xla"), key, str(out_tree.num_leaves).encode() + b"\n" + exe)
    return compiled


_no_write_lock = threading.Lock()


@contextlib.contextmanager
def _no_xla_cache_write():
    """XLA's persistent cache takes no program compiled within (a minimum compile
    time of infinity), through the public, process-wide setting. That is safe with
    other threads: one that compiles meanwhile only misses writing its program to
    XLA's cache, and a program of XLA's cache is never kept compiled unless its
    loaded copy ran and gave the same bits (`_compile`). The lock keeps two of
    these blocks from restoring each other's value."""
    name = "jax_persistent_cache_min_compile_time_secs"
    with _no_write_lock:
        before = getattr(jax.config, name)
        jax.config.update(name, float("inf"))
        try:
            yield
        finally:
            jax.config.update(name, before)


def _export(store, key, fn, static, treedef, leaves, options):
    inner = getattr(fn, "__wrapped__", fn)  # a jit's own function: compiler_options are for top-level jits

    def flat(*xs):
        return jax.tree.leaves(inner(*jax.tree.unflatten(treedef, xs), **static))

    try:
        exported = jax.export.export(jax.jit(flat))(*leaves)
        payload = bytes(exported.serialize())
    except Exception:  # not exportable (or no flatbuffers): run traced, as without the cache
        return jax.jit(flat, compiler_options=options)
    _write(store, _path(store, key), key, payload)
    return jax.jit(exported.call, compiler_options=options)
