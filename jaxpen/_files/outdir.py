"""Output folders whose files all come from one run.

A command (`jaxpen fit`, `jaxpen compare`) writes into a staging folder inside its
output folder and publishes it at the end: the previous run's files (those its
manifest lists) are removed, the new ones moved in, and `manifest.json` lists them
with their SHA-256, the run's id and its command. A run that fails or is
interrupted before publishing leaves the folder as the last complete run left it;
one killed while publishing leaves `"complete": false`, which readers report. Runs
into one folder are serialised by a lock (POSIX flock; none on Windows): a second
one is refused at once, before any work. Staging folders and `.part` files of
killed runs are removed by the next run.
"""

import hashlib
import json
import os
import shutil
import tempfile
import time
import uuid
from contextlib import contextmanager, suppress
from pathlib import Path

from .io import atomic_open

MANIFEST = "manifest.json"
FORMAT, VERSION = "jaxpen-run", 1
_LOCK = ".jaxpen.lock"
_STAGING = ".run-"


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(folder):
    """The manifest of an output folder (a dict), or None where it has none or an
    unreadable one."""
    try:
        with open(Path(folder) / MANIFEST) as f:
            m = json.load(f)
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) and m.get("format") == FORMAT else None


def _write_manifest(folder, run, command, files, complete):
    m = {"format": FORMAT, "version": VERSION, "run": run, "command": command, "complete": complete,
         "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "files": files}
    with atomic_open(Path(folder) / MANIFEST) as f:
        json.dump(m, f, indent=1)


def _clean(out):
    """Remove what killed runs left: staging folders and .part files."""
    for p in out.iterdir():
        if p.name.startswith(_STAGING) and p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        elif p.name.startswith(".") and p.name.endswith(".part") and p.is_file():
            with suppress(FileNotFoundError):
                p.unlink()


def _publish(out, staging, run, command):
    names = sorted(p.name for p in staging.iterdir() if p.is_file())
    files = {n: _sha256(staging / n) for n in names}
    old = read_manifest(out) or {}
    _write_manifest(out, run, command, {}, complete=False)
    for n in old.get("files", {}):
        if n not in files and Path(n).name == n and n != MANIFEST:  # a plain name of this folder
            with suppress(FileNotFoundError):
                (out / n).unlink()
    for n in names:
        os.replace(staging / n, out / n)
    _write_manifest(out, run, command, files, complete=True)


def _lock(f):
    """An exclusive lock on the open file f, or BlockingIOError where another
    process (or file object) holds one; none where the OS has no fcntl (Windows)."""
    try:
        import fcntl
    except ImportError:
        return
    fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)


@contextmanager
def output_folder(path, command):
    """The staging folder (a Path) of a run into the output folder `path`,
    published when the block ends normally (module docstring). Checked before the
    block runs: ValueError when `path` is a file, cannot be made or written, or
    another run holds it."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder; name a folder (it is created if missing)")
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = open(out / _LOCK, "a")
    except OSError as e:
        raise ValueError(f"--out {out}: cannot write into this folder ({e.strerror or e})") from None
    with lock:
        try:
            _lock(lock)
        except BlockingIOError:
            raise ValueError(f"--out {out}: another jaxpen run is writing into this folder; wait for it to finish, "
                             "or choose another --out") from None
        _clean(out)
        staging = Path(tempfile.mkdtemp(dir=out, prefix=_STAGING))
        try:
            yield staging
            _publish(out, staging, uuid.uuid4().hex, command)
        finally:
            shutil.rmtree(staging, ignore_errors=True)


def run_note(path):
    """What a reader of the output file `path` must know about the run that wrote
    it: None where its folder's manifest lists it with its checksum (or the
    folder has no manifest), else a sentence."""
    path = Path(path)
    m = read_manifest(path.parent)
    if m is None:
        return None
    if not m.get("complete"):
        return (f"{path}: the run that writes its folder did not finish publishing (manifest.json: "
                "\"complete\": false); the folder may mix two runs: run the command again")
    digest = m.get("files", {}).get(path.name)
    if digest is None:
        return f"{path}: not written by the run that manifest.json describes ({m.get('command')!r})"
    if digest != _sha256(path):
        return f"{path}: changed since the run that wrote it (its SHA-256 differs from manifest.json's)"
    return None
